"""The buildings set's summary: one table per building size and scenario, with the step-capped
episodes counted (not dropped), travel in metres including the stairs/lift costs, and the paired
statistics of ``evaluation.paired`` within each size.

How a capped episode counts: a failure in the success rate; infinitely far in the wins; left out of
the paired differences (those are over the problems both methods solved: the table says how many);
its metres driven until the cap enter "m incl. capped", a lower bound of what it would have needed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from prophec_msgs_py.search import EpisodeState

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, CONFIDENCE_LEVEL, Estimate, bootstrap_mean
from prophec_sim.evaluation.building_set import preset_of
from prophec_sim.evaluation.paired import (
    PairedDifference,
    greedy_reference,
    markdown_paired,
    paired_differences,
)
from prophec_sim.evaluation.summary import MethodSummary, _summary_dict, summarise


def is_capped(row: Mapping[str, Any], max_decisions: int) -> bool:
    """An episode that hit the step cap: failed after ``max_decisions`` decisions."""
    return row["outcome"] == EpisodeState.FAILED.value and int(row["decisions"]) >= max_decisions


@dataclass(frozen=True)
class BuildingCell:
    """One (building size, scenario, method) row: the house-set statistics plus what buildings add."""

    group: str
    summary: MethodSummary
    capped: int
    exhausted: int
    graph_m: Estimate  # scene-graph metres (stairs/lift costs included), found episodes
    metres_all: Estimate  # A* metres of every episode, capped ones up to the cap (a lower bound)
    episode_median_s: float
    episode_max_s: float
    episode_total_s: float


@dataclass(frozen=True)
class BuildingGroup:
    """Everything the summary says about one building size."""

    group: str
    problems: int
    cells: tuple[BuildingCell, ...]
    differences: tuple[PairedDifference, ...]


def group_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    """Rows by building preset, in order of first appearance."""
    out: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        out.setdefault(preset_of(str(row["house_ref"])), []).append(row)
    return out


def summarise_buildings(
    rows: Sequence[Mapping[str, Any]],
    seed: int,
    max_decisions: int,
    methods: Sequence[str],
    scenarios: Sequence[str],
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> list[BuildingGroup]:
    """Per building size: the per-method cells and the paired differences (bootstraps seeded per group)."""
    groups = []
    for gi, (group, subset) in enumerate(group_rows(rows).items()):
        group_seed = int(np.random.SeedSequence([seed, gi]).generate_state(1)[0])
        summaries = summarise(subset, group_seed, resamples, methods, scenarios)
        cells = []
        for ci, s in enumerate(summaries):
            cell = [r for r in subset if r["scenario"] == s.scenario and r["method"] == s.method]
            rng = np.random.default_rng(np.random.SeedSequence([group_seed, ci, 2]))
            found = [float(r["graph_m"]) for r in cell if r["found"]]
            episode_s = np.array([float(r["episode_s"]) for r in cell], dtype=float)
            cells.append(BuildingCell(
                group=group,
                summary=s,
                capped=sum(1 for r in cell if is_capped(r, max_decisions)),
                exhausted=sum(1 for r in cell if r["outcome"] == EpisodeState.EXHAUSTED.value),
                graph_m=bootstrap_mean(found, rng, resamples),
                metres_all=bootstrap_mean([float(r["astar_m"]) for r in cell], rng, resamples),
                episode_median_s=float(np.median(episode_s)),
                episode_max_s=float(episode_s.max()),
                episode_total_s=float(episode_s.sum()),
            ))
        differences = paired_differences(subset, group_seed, methods, scenarios, resamples)
        problems = len({str(r["problem_id"]) for r in subset})
        groups.append(BuildingGroup(group, problems, tuple(cells), tuple(differences)))
    return groups


def markdown_buildings(groups: Sequence[BuildingGroup], header: Mapping[str, Any], resamples: int, max_decisions: int) -> str:
    """The buildings summary: per size and scenario a table, the capped count and the paired differences."""
    lines = ["# prophec evaluation: the buildings set", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines += [
        "",
        f"Cells: mean [{int(100 * CONFIDENCE_LEVEL)}% percentile-bootstrap CI, {resamples} resamples, seeded]. "
        f"Step cap: {max_decisions} decisions; a capped episode is a failure in success %, infinitely far in "
        "wins, outside the paired differences (over the problems both methods solved), and enters "
        "'m incl. capped' with the metres it drove until the cap (a lower bound). "
        "Leaf steps, distance and graph m over found episodes. Distance = metres driven (A* per floor) plus "
        "the stairs/lift transition costs (m-equivalent); graph m = ground-truth scene-graph distance, the "
        "same transition costs included. vs greedy = mean paired difference in metres against greedy with "
        "the same prior (negative = shorter). Wins = share of the problems on which the method travelled "
        "the least (ties split). Episode s: wall time of one episode (median / max), its decisions and "
        "routes included.",
        "",
    ]
    for group in groups:
        for scenario in dict.fromkeys(c.summary.scenario for c in group.cells):
            cells = [c for c in group.cells if c.summary.scenario == scenario]
            methods = [c.summary.method for c in cells]
            against = {(d.method, d.reference): d for d in group.differences if d.scenario == scenario}
            capped = sum(c.capped for c in cells)
            total_s = sum(c.episode_total_s for c in cells)
            lines += [
                f"## {group.group}, {scenario}: {group.problems} problems",
                "",
                f"{capped} of {sum(c.summary.episodes for c in cells)} episodes capped; episodes' wall time "
                f"{total_s:.0f} s in all.",
                "",
                "| method | episodes | success % | capped | leaf steps | distance m | graph m | m incl. capped "
                "| vs greedy m | wins % | ratio to oracle | decision ms median / p95 | episode s median / max |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for c in cells:
                s = c.summary
                greedy = greedy_reference(s.method, methods)
                versus = against[(s.method, greedy)].difference_m.text() if (s.method, greedy) in against else "-"
                lines.append(
                    f"| {s.method} | {s.episodes} | {s.success.text(1, 100.0)} | {c.capped} | {s.leaf_steps.text()} "
                    f"| {s.distance_m.text(1)} | {c.graph_m.text(1)} | {c.metres_all.text(1)} | {versus} "
                    f"| {100 * s.wins:.1f} | {s.ratio_oracle.text()} "
                    f"| {s.decision_median_ms:.2f} / {s.decision_p95_ms:.2f} "
                    f"| {c.episode_median_s:.2f} / {c.episode_max_s:.2f} |"
                )
            lines.append("")
            lines += markdown_paired(group.differences, scenario, group.group)
    return "\n".join(lines)


def buildings_json(groups: Sequence[BuildingGroup], header: Mapping[str, Any]) -> dict[str, Any]:
    """The same content as JSON (NaN and inf as null)."""

    def cell_dict(cell: BuildingCell) -> dict[str, Any]:
        data = {k: v for k, v in asdict(cell).items() if k != "summary"}
        data.update(_summary_dict(cell.summary))
        return _clean(data)

    return {
        "header": dict(header),
        "groups": [
            {"group": g.group, "problems": g.problems, "cells": [cell_dict(c) for c in g.cells],
             "paired_differences": [_summary_dict(d) for d in g.differences]}
            for g in groups
        ],
    }


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value
