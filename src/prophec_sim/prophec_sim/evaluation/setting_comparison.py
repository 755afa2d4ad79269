"""Compare runs of one problem set that differ in one planner setting (e.g. ``floor_hallucination``).

Each run is an evaluation output folder (``episodes.csv`` + ``run.json``) over the *same* problems.
Per cell (building preset or house source, method) the mean A* metres is taken over the problems
that the method found in *every* run, so the runs' means are comparable (one run's failures do not
drop hard problems from its mean only); the score of a run is the sum of its cell means. Paired
differences against a reference run use the same common problems, per cell and pooled over cells
(a pooled resample draws (cell, problem) pairs). The greedy baselines do not hallucinate; any
difference between runs in their rows is reported as a broken comparison.

``python -m prophec_sim.evaluation.setting_comparison --reference all DIR...`` prints the tables
(the rule that picks a winner is the caller's; this module computes the figures).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, Estimate, bootstrap_mean
from prophec_sim.evaluation.building_set import preset_of
from prophec_sim.evaluation.paired import DISTANCE_FIELD, GREEDY_PREFIX
from prophec_sim.evaluation.problems import BUILDING_PREFIX, EvaluationError

#: Outcome of an episode stopped at the step cap (``max_decisions``) in ``episodes.csv``.
CAPPED_OUTCOME = "failed"

Row = Mapping[str, str]


@dataclass(frozen=True)
class Run:
    name: str
    rows: tuple[Row, ...]
    max_decisions: int


@dataclass(frozen=True)
class Comparison:
    cells: tuple[tuple[str, str], ...]  # (group, method)
    means: Mapping[str, Mapping[tuple[str, str], float]]  # run -> cell -> mean metres over common problems
    common: Mapping[tuple[str, str], int]  # cell -> problems found in every run
    capped: Mapping[str, int]  # run -> step-capped episodes of the compared methods
    paired: Mapping[str, Mapping[tuple[str, str], Estimate]]  # run -> cell -> mean (run - reference)
    pooled: Mapping[str, Estimate]  # run -> pooled mean (run - reference) over (cell, problem) pairs
    greedy_mismatches: tuple[str, ...]

    def score(self, run: str) -> float:
        """Sum of the run's cell means (metres)."""
        return float(sum(self.means[run].values()))


def group_of(row: Row) -> str:
    ref = str(row["house_ref"])
    return preset_of(ref) if ref.startswith(BUILDING_PREFIX) else "houses"


def load_run(folder: Path, name: str | None = None) -> Run:
    """A run's rows and step cap; a clear error if the folder is not an evaluation output."""
    csv_path, manifest = folder / "episodes.csv", folder / "run.json"
    if not csv_path.is_file() or not manifest.is_file():
        raise EvaluationError(f"{folder}: expected episodes.csv and run.json (an evaluation output folder)")
    with csv_path.open(newline="", encoding="utf-8") as handle:
        rows = tuple(csv.DictReader(handle))
    cap = int(json.loads(manifest.read_text(encoding="utf-8"))["planner"]["max_decisions"])
    return Run(name or folder.name, rows, cap)


def _metres(rows: Sequence[Row], scenario: str) -> dict[tuple[str, str], dict[str, float]]:
    """(group, method) -> problem -> metres (inf when not found)."""
    out: dict[tuple[str, str], dict[str, float]] = {}
    for r in rows:
        if r["scenario"] == scenario:
            value = float(r[DISTANCE_FIELD]) if r["found"] == "1" else math.inf
            out.setdefault((group_of(r), r["method"]), {})[r["problem_id"]] = value
    return out


def compare_runs(runs: Sequence[Run], reference: str, scenario: str, rng: np.random.Generator,
                 resamples: int = BOOTSTRAP_RESAMPLES) -> Comparison:
    """The figures of the module doc for the hallucinating methods of ``scenario``."""
    names = [run.name for run in runs]
    if reference not in names or len(set(names)) != len(names):
        raise EvaluationError(f"reference {reference!r}: need it once among the runs {names}")
    metres = {run.name: _metres(run.rows, scenario) for run in runs}
    cells = sorted({c for m in metres.values() for c in m if not c[1].startswith(GREEDY_PREFIX)})
    greedy = sorted({c for m in metres.values() for c in m if c[1].startswith(GREEDY_PREFIX)})
    mismatches = tuple(f"{run}: {cell} differs from {reference}" for run in names for cell in greedy
                       if metres[run].get(cell) != metres[reference].get(cell))
    means: dict[str, dict[tuple[str, str], float]] = {name: {} for name in names}
    paired: dict[str, dict[tuple[str, str], Estimate]] = {name: {} for name in names}
    pooled_diffs: dict[str, list[float]] = {name: [] for name in names}
    common_counts: dict[tuple[str, str], int] = {}
    for cell in cells:
        problems = set.intersection(*(set(metres[n].get(cell, {})) for n in names))
        common = sorted(p for p in problems if all(math.isfinite(metres[n][cell][p]) for n in names))
        common_counts[cell] = len(common)
        for name in names:
            values = np.array([metres[name][cell][p] for p in common])
            means[name][cell] = float(values.mean()) if values.size else math.nan
            diff = values - np.array([metres[reference][cell][p] for p in common])
            paired[name][cell] = bootstrap_mean(diff, rng, resamples)
            pooled_diffs[name].extend(diff.tolist())
    pooled = {name: bootstrap_mean(np.array(pooled_diffs[name]), rng, resamples) for name in names}
    capped = {run.name: sum(1 for r in run.rows if r["scenario"] == scenario and r["outcome"] == CAPPED_OUTCOME
                            and int(r["decisions"]) >= run.max_decisions and not r["method"].startswith(GREEDY_PREFIX))
              for run in runs}
    return Comparison(tuple(cells), means, common_counts, capped, paired, pooled, mismatches)


def markdown(comparison: Comparison, names: Sequence[str], reference: str) -> str:
    lines = ["| group | method | problems found by every run | " + " | ".join(f"`{n}` m" for n in names) + " |",
             "|---|---|---|" + "---|" * len(names)]
    for cell in comparison.cells:
        figures = " | ".join(f"{comparison.means[n][cell]:.1f}" for n in names)
        lines.append(f"| {cell[0]} | {cell[1]} | {comparison.common[cell]} | {figures} |")
    lines.append("| **sum** | | | " + " | ".join(f"**{comparison.score(n):.1f}**" for n in names) + " |")
    lines.append("| step-capped episodes | | | " + " | ".join(str(comparison.capped[n]) for n in names) + " |")
    lines += ["", f"Paired difference against `{reference}` (metres, mean [95% paired bootstrap CI]):", "",
              "| group | method | " + " | ".join(f"`{n}`" for n in names if n != reference) + " |",
              "|---|---|" + "---|" * (len(names) - 1)]
    for cell in comparison.cells:
        lines.append(f"| {cell[0]} | {cell[1]} | "
                     + " | ".join(comparison.paired[n][cell].text(1) for n in names if n != reference) + " |")
    lines.append("| **pooled** | (cell, problem) pairs | "
                 + " | ".join(f"{comparison.pooled[n].text(1)} (n={comparison.pooled[n].n})"
                              for n in names if n != reference) + " |")
    lines.append("")
    lines.append("Greedy baselines identical in every run: " + ("yes" if not comparison.greedy_mismatches
                                                               else "NO: " + "; ".join(comparison.greedy_mismatches)))
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="evaluation output folders (same problems)")
    parser.add_argument("--reference", required=True, help="folder name of the run the others are paired against")
    parser.add_argument("--scenario", default="partially_observed")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--bootstrap-resamples", type=int, default=BOOTSTRAP_RESAMPLES)
    args = parser.parse_args(argv)
    try:
        runs = [load_run(folder) for folder in args.runs]
        comparison = compare_runs(runs, args.reference, args.scenario, np.random.default_rng(args.seed),
                                  args.bootstrap_resamples)
    except (EvaluationError, OSError, ValueError, KeyError) as err:
        parser.exit(2, f"setting_comparison: {err}\n")
    sys.stdout.write(markdown(comparison, [r.name for r in runs], args.reference))
    return 1 if comparison.greedy_mismatches else 0


if __name__ == "__main__":
    raise SystemExit(main())
