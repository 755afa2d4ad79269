"""Statistics that use the pairing of the evaluation: every method solves the same problems, so a
method is compared with another problem by problem, not mean against mean.

* **Paired difference.** For two methods of one scenario, ``d_p = metres(A, p) - metres(B, p)`` over
  the problems ``p`` both solved (found the target); the estimate is the mean of ``d_p`` with a
  percentile-bootstrap interval that resamples *problems* (both methods' values of a problem move
  together). Negative = A travels less. Problem-to-problem variation (a far target is far for
  everyone) cancels, so the interval is far narrower than the two per-method intervals suggest.
* **Which pairs.** Each method with a prior against greedy with the same prior (what online inference
  adds to that prior), and each PROPHE-C method against every other method of the run.
* **Wins.** Over the problems every method of the scenario has a row for, the share each method
  travelled the least (a method that did not find the target travelled infinitely far); a tie
  between k methods gives each 1/k, so the shares of a scenario sum to 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from prophec_msgs_py.search import Method
from prophec_planner.methods import hallucinating_methods, prior_for_method

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, Estimate, bootstrap_mean

#: The column the paired statistics compare (A* path length in metres).
DISTANCE_FIELD = "astar_m"


#: Method name prefix of the greedy max-likelihood baselines (``greedy_<prior>``).
GREEDY_PREFIX = "greedy_"


@dataclass(frozen=True)
class PairedDifference:
    """Mean of (method - reference) metres over the problems both solved, with its paired interval."""

    scenario: str
    method: str
    reference: str
    difference_m: Estimate
    share_shorter: float  # problems where method travelled strictly less than reference, over n


def _prior_of(method: str) -> str | None:
    if method == Method.RANDOM.value:
        return None
    return prior_for_method(method).value


def _is_prophec(method: str) -> bool:
    return method in {m.value for m in hallucinating_methods()}


def greedy_reference(method: str, methods: Sequence[str]) -> str | None:
    """The greedy method of ``methods`` with the same prior as ``method`` (None: none, or it is greedy)."""
    if method.startswith(GREEDY_PREFIX) or _prior_of(method) is None:
        return None
    return next((m for m in methods if m.startswith(GREEDY_PREFIX) and _prior_of(m) == _prior_of(method)), None)


def comparison_pairs(methods: Sequence[str]) -> list[tuple[str, str]]:
    """(method, reference) pairs of the module docstring, in table order, without repeats."""
    pairs: dict[tuple[str, str], None] = {}
    for method in methods:
        greedy = greedy_reference(method, methods)
        if greedy is not None:
            pairs[(method, greedy)] = None
    for method in methods:
        if _is_prophec(method):
            for other in methods:
                if other != method and (other, method) not in pairs:
                    pairs[(method, other)] = None
    return list(pairs)


def _distances(rows: Sequence[Mapping[str, Any]], scenario: str, method: str) -> dict[str, float]:
    """problem id -> metres travelled (inf when the target was not found)."""
    return {
        str(r["problem_id"]): float(r[DISTANCE_FIELD]) if r["found"] else math.inf
        for r in rows
        if r["scenario"] == scenario and r["method"] == method
    }


def paired_difference(
    rows: Sequence[Mapping[str, Any]],
    scenario: str,
    method: str,
    reference: str,
    rng: np.random.Generator,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> PairedDifference:
    """The paired difference of ``method`` against ``reference`` (see the module docstring)."""
    a, b = _distances(rows, scenario, method), _distances(rows, scenario, reference)
    both = [p for p in a if p in b and math.isfinite(a[p]) and math.isfinite(b[p])]
    diff = np.array([a[p] - b[p] for p in both], dtype=float)
    shorter = float(np.mean(diff < 0)) if diff.size else math.nan
    return PairedDifference(scenario, method, reference, bootstrap_mean(diff, rng, resamples), shorter)


def win_shares(rows: Sequence[Mapping[str, Any]], scenario: str, methods: Sequence[str]) -> tuple[dict[str, float], int]:
    """Share of problems each method wins (ties split), over the problems every method has a row for."""
    by_method = {m: _distances(rows, scenario, m) for m in methods}
    common = sorted(set.intersection(*(set(d) for d in by_method.values()))) if by_method else []
    wins = dict.fromkeys(methods, 0.0)
    for problem in common:
        values = {m: by_method[m][problem] for m in methods}
        best = min(values.values())
        if not math.isfinite(best):
            winners = list(methods)  # nobody found it: nobody is better
        else:
            winners = [m for m, v in values.items() if v == best]
        for m in winners:
            wins[m] += 1.0 / len(winners)
    n = len(common)
    return ({m: (w / n if n else math.nan) for m, w in wins.items()}, n)


def paired_differences(
    rows: Sequence[Mapping[str, Any]],
    seed: int,
    methods: Sequence[str],
    scenarios: Sequence[str],
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> list[PairedDifference]:
    """Every comparison pair of every scenario (bootstrap seeded per (scenario, pair))."""
    out = []
    for si, scenario in enumerate(scenarios):
        for pi, (method, reference) in enumerate(comparison_pairs(methods)):
            rng = np.random.default_rng(np.random.SeedSequence([seed, si, pi, 1]))
            out.append(paired_difference(rows, scenario, method, reference, rng, resamples))
    return out


def markdown_paired(differences: Sequence[PairedDifference], scenario: str, houses: str) -> list[str]:
    """The paired-difference table of one scenario."""
    lines = [
        f"### {scenario}: paired differences in metres travelled; {houses}",
        "",
        "| method | against | problems (both found) | mean difference m [95% paired bootstrap CI] | share shorter |",
        "|---|---|---|---|---|",
    ]
    for d in (d for d in differences if d.scenario == scenario):
        share = "n/a" if not math.isfinite(d.share_shorter) else f"{100 * d.share_shorter:.1f} %"
        lines.append(f"| {d.method} | {d.reference} | {d.difference_m.n} | {d.difference_m.text()} | {share} |")
    return lines + [""]
