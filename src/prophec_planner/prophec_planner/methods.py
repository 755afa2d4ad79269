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
    """``prior``: the base prior; ``experience``: wrapped in an ``experience.prior.ExperiencePrior``
    (its pseudo-counts), updated by the factory's experience store."""

    planner: PlannerFamily
    prior: PriorKind
    experience: bool = False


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
    Method.PROPHEC_EXP_SM: MethodSpec(PlannerFamily.PROPHEC, PriorKind.SPACY_SM, experience=True),
    Method.PROPHEC_EXP_GLOVE: MethodSpec(PlannerFamily.PROPHEC, PriorKind.GLOVE, experience=True),
    Method.PROPHEC_EXP_MINILM: MethodSpec(PlannerFamily.PROPHEC, PriorKind.MINILM, experience=True),
    Method.PROPHEC_EXP_UNIFORM: MethodSpec(PlannerFamily.PROPHEC, PriorKind.UNIFORM, experience=True),
    Method.PROPHEC_PLUS_EXP_SM: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.SPACY_SM, experience=True),
    Method.PROPHEC_PLUS_EXP_GLOVE: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.GLOVE, experience=True),
    Method.PROPHEC_PLUS_EXP_MINILM: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.MINILM, experience=True),
    Method.PROPHEC_PLUS_EXP_UNIFORM: MethodSpec(PlannerFamily.PROPHEC_PLUS, PriorKind.UNIFORM, experience=True),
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


def methods_with_prior(
    kind: PriorKind | str, planner: PlannerFamily | None = None, experience: bool = False
) -> tuple[Method, ...]:
    """The methods using prior ``kind`` (and planner family ``planner`` when given), zero-shot ones
    unless ``experience``, in table order."""
    kind = PriorKind(kind)
    return tuple(
        m for m, s in METHODS.items()
        if s.prior is kind and s.experience is experience and (planner is None or s.planner is planner)
    )


def experience_methods() -> tuple[Method, ...]:
    """The methods whose prior learns from an experience store, in table order."""
    return tuple(m for m, s in METHODS.items() if s.experience)


def zero_shot_methods() -> tuple[Method, ...]:
    """The methods whose prior is fixed, in table order (the evaluation's default set)."""
    return tuple(m for m, s in METHODS.items() if not s.experience)


def zero_shot_twin(method: Method | str) -> Method | None:
    """The zero-shot method with the same planner and base prior (None: uniform, which has no
    zero-shot PROPHE-C method; its twin is the planner with ``priors.UniformPrior``)."""
    spec = method_spec(method)
    if not spec.experience:
        return Method(method)
    for m, s in METHODS.items():
        if not s.experience and s.planner is spec.planner and s.prior is spec.prior:
            return m
    return None
