"""Per-scenario, per-method summaries of the episode rows with seeded percentile-bootstrap
confidence intervals, as Markdown and JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from prophec_sim.evaluation.problems import EvaluationError
from prophec_sim.evaluation.results import LIST_SEPARATOR
from prophec_sim.evaluation.tasks import BOUND_CHECK_TOLERANCE_M, BOUND_GAP_TOLERANCE

#: Bootstrap resamples per confidence interval, and the interval's coverage.
BOOTSTRAP_RESAMPLES = 2000


CONFIDENCE_LEVEL = 0.95


SUMMARY_MD = "summary.md"


SUMMARY_JSON = "summary.json"


@dataclass(frozen=True)
class Estimate:
    """A mean with its percentile-bootstrap confidence interval (NaN when there are no values)."""

    mean: float
    low: float
    high: float
    n: int

    def text(self, digits: int = 2, scale: float = 1.0) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        m, lo, hi = (scale * v for v in (self.mean, self.low, self.high))
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def bootstrap_mean(
    values: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    resamples: int = BOOTSTRAP_RESAMPLES,
    level: float = CONFIDENCE_LEVEL,
) -> Estimate:
    """Mean and percentile-bootstrap interval of the finite values (resamples drawn from ``rng``)."""
    if not isinstance(resamples, int) or resamples < 1:
        raise EvaluationError(f"bootstrap resamples: {resamples!r} must be a whole number >= 1")
    if not 0 < level < 1:
        raise EvaluationError(f"confidence level: {level!r} must be in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return Estimate(float(x.mean()), float(low), float(high), int(x.size))


@dataclass(frozen=True)
class MethodSummary:
    scenario: str
    method: str
    episodes: int
    success: Estimate
    leaf_steps: Estimate
    median_leaf_steps: float
    distance_m: Estimate
    ratio_oracle: Estimate
    ratio_bound: Estimate
    ratio_order_bound: Estimate
    decision_median_ms: float
    decision_p95_ms: float
    bound_violations: int
    bound_checked: int


def summarise(
    rows: Sequence[Mapping[str, Any]],
    seed: int,
    resamples: int = BOOTSTRAP_RESAMPLES,
    methods: Sequence[str] | None = None,
    scenarios: Sequence[str] | None = None,
) -> list[MethodSummary]:
    """Per (scenario, method): the statistics of the summary table (bootstrap seeded per cell)."""
    scenarios = list(scenarios or dict.fromkeys(r["scenario"] for r in rows))
    methods = list(methods or dict.fromkeys(r["method"] for r in rows))
    out = []
    for si, scenario in enumerate(scenarios):
        for mi, method in enumerate(methods):
            cell = [r for r in rows if r["scenario"] == scenario and r["method"] == method]
            if not cell:
                continue
            rng = np.random.default_rng(np.random.SeedSequence([seed, si, mi]))
            found = [r for r in cell if r["found"]]

            def col(name: str, subset: Sequence[Mapping[str, Any]] = found) -> np.ndarray:
                return np.array([float(r[name]) for r in subset], dtype=float)

            times = np.array(
                [float(t) for r in cell for t in str(r["planning_ms"]).split(LIST_SEPARATOR) if t], dtype=float
            )
            checked = [r for r in cell if math.isfinite(float(r["bound_lower_m"]))]
            violations = sum(
                1 for r in checked if float(r["bound_lower_m"]) > float(r["order_expected_m"]) + BOUND_CHECK_TOLERANCE_M
            )
            out.append(
                MethodSummary(
                    scenario=scenario,
                    method=method,
                    episodes=len(cell),
                    success=bootstrap_mean(col("found", cell), rng, resamples),
                    leaf_steps=bootstrap_mean(col("leaf_steps"), rng, resamples),
                    median_leaf_steps=float(np.median(col("leaf_steps"))) if found else math.nan,
                    distance_m=bootstrap_mean(col("astar_m"), rng, resamples),
                    ratio_oracle=bootstrap_mean(col("ratio_oracle_astar"), rng, resamples),
                    ratio_bound=bootstrap_mean(col("ratio_bound"), rng, resamples),
                    ratio_order_bound=bootstrap_mean(col("ratio_order_bound", cell), rng, resamples),
                    decision_median_ms=float(np.median(times)) if times.size else math.nan,
                    decision_p95_ms=float(np.percentile(times, 95)) if times.size else math.nan,
                    bound_violations=violations,
                    bound_checked=len(checked),
                )
            )
    return out


def markdown_summary(summaries: Sequence[MethodSummary], header: Mapping[str, Any], resamples: int) -> str:
    """The summary tables (one per scenario) with the notes needed to read them."""
    lines = ["# prophec evaluation", ""]
    for key, value in header.items():
        lines.append(f"- {key}: {value}")
    lines += [
        "",
        f"Cells: mean [{int(100 * CONFIDENCE_LEVEL)}% percentile-bootstrap CI, {resamples} resamples, seeded]. "
        "Leaf steps, distance and ratios over found episodes; distance = A* path length (m). "
        "Ratio to oracle = A* distance / A* distance straight to the nearest true container. "
        "Ratio to bound = realised scene-graph distance / the prior's optimal expected scene-graph distance "
        "(robot knowing the layout, not the object; exact DP, or a certified interval with gap <= "
        f"{100 * BOUND_GAP_TOLERANCE:g}%; n = problems with a usable bound); a single realised episode can beat "
        "an expectation, so values < 1 occur. E-order / bound = expected cost under the same belief of the "
        "method's realised visiting order (completed by nearest neighbour) / bound: >= 1 by construction. "
        "Decision time: median / p95 over all decisions.",
        "",
    ]
    houses = header.get("houses", "")
    for scenario in dict.fromkeys(s.scenario for s in summaries):
        lines += [
            f"## {scenario}: {houses}" if houses else f"## {scenario}",
            "",
            "| method | episodes | success % | leaf steps | median steps | distance m | ratio to oracle "
            "| ratio to bound (n) | E-order / bound | decision ms median / p95 |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for s in (s for s in summaries if s.scenario == scenario):
            lines.append(
                f"| {s.method} | {s.episodes} | {s.success.text(1, 100.0)} | {s.leaf_steps.text()} "
                f"| {s.median_leaf_steps:g} | {s.distance_m.text()} | {s.ratio_oracle.text()} "
                f"| {s.ratio_bound.text()} ({s.ratio_bound.n}) | {s.ratio_order_bound.text()} "
                f"| {s.decision_median_ms:.2f} / {s.decision_p95_ms:.2f} |"
            )
        checked = sum(s.bound_checked for s in summaries if s.scenario == scenario)
        bad = sum(s.bound_violations for s in summaries if s.scenario == scenario)
        lines += ["", f"DP check: bound <= expected cost of the realised order in {checked - bad} of {checked} episodes.", ""]
    return "\n".join(lines)


def _summary_dict(summary: MethodSummary) -> dict[str, Any]:
    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        return value

    return clean(asdict(summary))
