"""The one table of search methods: which planner and which prior each method is.

Adding a method is one ``Method`` member (``prophec_msgs_py.search``) and one row here; the
factory, the evaluation and the benchmarks read this table and nothing else.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

from prophec_msgs_py.search import Method

from prophec_planner.prior_errors import PriorInputError
from prophec_planner.priors import PriorKind


class PlannerFamily(str, Enum):
    """The planner algorithm behind a method."""

    RANDOM = "random"
    GREEDY = "greedy"  # maximum likelihood of the prior's belief
    PROPHEC = "prophec"  # hallucination + rollouts (the paper's rule)
    PROPHEC_PLUS = "prophec_plus"  # hallucination + expected-travel look-ahead (``prophec_plus``)


@dataclass(frozen=True)
class MethodSpec:
    planner: PlannerFamily
    prior: PriorKind


METHODS: Mapping[Method, MethodSpec] = {
    Method.RANDOM: MethodSpec(PlannerFamily.RANDOM, PriorKind.UNIFORM),
    Method.GREEDY_DOMAIN: MethodSpec(PlannerFamily.GREEDY, PriorKind.DOMAIN),
    Method.GREEDY_LANG_SM: MethodSpec(PlannerFamily.GREEDY, PriorKind.SPACY_SM),
    Method.GREEDY_LANG_GLOVE: MethodSpec(PlannerFamily.GREEDY, PriorKind.GLOVE),
    Method.GREEDY_LANG_MINILM: MethodSpec(PlannerFamily.GREEDY, PriorKind.MINILM),
    Method.PROPHEC_SM: MethodSpec(PlannerFamily.PROPHEC, PriorKind.SPACY_SM),
    Method.PROPHEC_GLOVE: MethodSpec(PlannerFamily.PROPHEC, PriorKind.GLOVE),
    Method.PROPHEC_MINILM: MethodSpec(PlannerFamily.PROPHEC, PriorKind.MINILM),
    Method.PROPHEC_DOMAIN: MethodSpec(PlannerFamily.PROPHEC, PriorKind.DOMAIN),
    Method.PROPHEC_PLUS_SM: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.SPACY_SM),
    Method.PROPHEC_PLUS_GLOVE: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.GLOVE),
    Method.PROPHEC_PLUS_MINILM: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.MINILM),
    Method.PROPHEC_PLUS_DOMAIN: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.DOMAIN),
}

#: The method of a default request (the demo, the search client, the episode CLI): PROPHE-C on
#: MiniLM, the genuine model that did best on the tuning split (docs/planner.md, Language priors).
#: The planner node preloads its prior by default (``preload_priors``).
DEFAULT_METHOD = Method.PROPHEC_MINILM


def method_spec(method: Method | str) -> MethodSpec:
    """The planner family and prior of a method; a clear error for an unknown one."""
    try:
        return METHODS[Method(method)]
    except (ValueError, KeyError):
        raise PriorInputError(f"unknown method {method!r}; known: {[m.value for m in METHODS]}") from None


def prior_for_method(method: Method | str) -> PriorKind:
    """The prior a search method uses."""
    return method_spec(method).prior


def hallucinating_methods() -> frozenset[Method]:
    """The methods that hallucinate completions (PROPHE-C and PROPHE-C+ on every prior)."""
    return frozenset(m for m, s in METHODS.items() if s.planner in (PlannerFamily.PROPHEC, PlannerFamily.PROPHEC_PLUS))


def methods_with_prior(kind: PriorKind | str, planner: PlannerFamily | None = None) -> tuple[Method, ...]:
    """The methods using prior ``kind`` (and planner family ``planner`` when given), in table order."""
    kind = PriorKind(kind)
    return tuple(m for m, s in METHODS.items() if s.prior is kind and (planner is None or s.planner is planner))
