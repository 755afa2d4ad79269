"""Per-scenario, per-method summaries of the episode rows with seeded percentile-bootstrap
confidence intervals, as Markdown and JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, CONFIDENCE_LEVEL, Estimate, bootstrap_mean
from prophec_sim.evaluation.paired import (
    PairedDifference,
    greedy_reference,
    markdown_paired,
    win_shares,
)
from prophec_sim.evaluation.results import LIST_SEPARATOR
from prophec_sim.evaluation.tasks import BOUND_CHECK_TOLERANCE_M, BOUND_GAP_TOLERANCE

SUMMARY_MD = "summary.md"


SUMMARY_JSON = "summary.json"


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
    wins: float  # share of the scenario's problems this method travelled the least (ties split)
    win_problems: int  # problems every method of the scenario has a row for
    bound_problems: int  # problems whose bound exists for every method (the ratio-to-bound set)


def bound_problem_ids(rows: Sequence[Mapping[str, Any]], scenario: str, methods: Sequence[str]) -> set[str]:
    """Problems of ``scenario`` with a usable bound for EVERY method: the only fair set to compare
    ratios to the bound on (each method's bound is under its own prior, usable on different problems)."""
    usable: dict[str, set[str]] = {m: set() for m in methods}
    for r in rows:
        if r["scenario"] == scenario and r["method"] in usable and r["bound_usable"]:
            usable[r["method"]].add(str(r["problem_id"]))
    return set.intersection(*usable.values()) if usable else set()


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
        present = [m for m in methods if any(r["scenario"] == scenario and r["method"] == m for r in rows)]
        wins, win_problems = win_shares(rows, scenario, present)
        common = bound_problem_ids(rows, scenario, present)
        for mi, method in enumerate(methods):
            cell = [r for r in rows if r["scenario"] == scenario and r["method"] == method]
            if not cell:
                continue
            rng = np.random.default_rng(np.random.SeedSequence([seed, si, mi]))
            found = [r for r in cell if r["found"]]
            on_bound = [r for r in cell if str(r["problem_id"]) in common]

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
                    ratio_bound=bootstrap_mean(col("ratio_bound", [r for r in on_bound if r["found"]]), rng, resamples),
                    ratio_order_bound=bootstrap_mean(col("ratio_order_bound", on_bound), rng, resamples),
                    decision_median_ms=float(np.median(times)) if times.size else math.nan,
                    decision_p95_ms=float(np.percentile(times, 95)) if times.size else math.nan,
                    bound_violations=violations,
                    bound_checked=len(checked),
                    wins=wins[method],
                    win_problems=win_problems,
                    bound_problems=len(common),
                )
            )
    return out


def markdown_summary(
    summaries: Sequence[MethodSummary],
    header: Mapping[str, Any],
    resamples: int,
    differences: Sequence[PairedDifference] = (),
    floor: Sequence[MethodSummary] = (),
) -> str:
    """The summary tables (one per scenario, then its paired differences and its floor-object rows)
    with the notes to read them."""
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
        f"{100 * BOUND_GAP_TOLERANCE:g}%), over the problems whose bound exists for EVERY method (how many: "
        "the heading of the scenario); a single realised episode can beat "
        "an expectation, so values < 1 occur. E-order / bound = expected cost under the same belief of the "
        "method's realised visiting order (completed by nearest neighbour) / bound: >= 1 by construction. "
        "Decision time: median / p95 over all decisions. "
        "Wins = share of the problems on which the method travelled the least (ties split). "
        "vs greedy = mean paired difference in metres against greedy with the same prior "
        "[95% paired bootstrap CI over problems both found; negative = shorter].",
        "",
    ]
    houses = header.get("houses", "")
    for scenario in dict.fromkeys(s.scenario for s in summaries):
        cells = [s for s in summaries if s.scenario == scenario]
        methods = [s.method for s in cells]
        against = {(d.method, d.reference): d for d in differences if d.scenario == scenario}
        lines += [
            f"## {scenario}: {houses}" if houses else f"## {scenario}",
            "",
            f"Ratios to the bound over the {cells[0].bound_problems} problems whose bound exists for every "
            f"method; wins over {cells[0].win_problems} problems.",
            "",
            "| method | episodes | success % | leaf steps | median steps | distance m | vs greedy m | wins % "
            "| ratio to oracle | ratio to bound | E-order / bound | decision ms median / p95 |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for s in cells:
            greedy = greedy_reference(s.method, methods)
            versus = against[(s.method, greedy)].difference_m.text() if (s.method, greedy) in against else "-"
            lines.append(
                f"| {s.method} | {s.episodes} | {s.success.text(1, 100.0)} | {s.leaf_steps.text()} "
                f"| {s.median_leaf_steps:g} | {s.distance_m.text()} | {versus} | {100 * s.wins:.1f} "
                f"| {s.ratio_oracle.text()} | {s.ratio_bound.text()} | {s.ratio_order_bound.text()} "
                f"| {s.decision_median_ms:.2f} / {s.decision_p95_ms:.2f} |"
            )
        checked = sum(s.bound_checked for s in summaries if s.scenario == scenario)
        bad = sum(s.bound_violations for s in summaries if s.scenario == scenario)
        lines += ["", f"DP check: bound <= expected cost of the realised order in {checked - bad} of {checked} episodes.", ""]
        if differences:
            lines += markdown_paired(differences, scenario, houses)
        floor_cells = [s for s in floor if s.scenario == scenario]
        if floor_cells:
            lines += [
                f"### {scenario}: targets lying on a room's floor (separate rows, not in the table above); {houses}",
                "",
                "| method | episodes | success % | leaf steps | distance m | wins % | ratio to oracle |",
                "|---|---|---|---|---|---|---|",
            ]
            lines += [
                f"| {s.method} | {s.episodes} | {s.success.text(1, 100.0)} | {s.leaf_steps.text()} | {s.distance_m.text()} "
                f"| {100 * s.wins:.1f} | {s.ratio_oracle.text()} |"
                for s in floor_cells
            ]
            lines.append("")
    return "\n".join(lines)


def _summary_dict(summary: MethodSummary | PairedDifference) -> dict[str, Any]:
    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        return value

    return clean(asdict(summary))
