"""The ``episodes.csv`` record: its fields, how a row is written and parsed back, and which fields a
resumed or repeated run must reproduce.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from prophec_sim.evaluation.problems import EvaluationError

#: Output file names.
EPISODES_CSV = "episodes.csv"


PROBLEMS_CSV = "problems.csv"


#: Joins lists inside one CSV cell.
LIST_SEPARATOR = ";"


CSV_FIELDS: tuple[str, ...] = (
    "problem_id", "house", "house_ref", "start_room", "target", "placement", "scenario", "method", "seed",
    "found", "outcome", "leaf_steps", "astar_m", "graph_m", "oracle_graph_m", "oracle_astar_m",
    "bound_leaves", "bound_solved_leaves", "bound_exact", "bound_lower_m", "bound_upper_m",
    "bound_dropped_mass", "bound_usable", "order_expected_m",
    "ratio_oracle_astar", "ratio_oracle_graph", "ratio_bound", "ratio_order_bound",
    "decisions", "planning_median_ms", "planning_p95_ms", "episode_s", "leaves_visited", "planning_ms",
)


#: Columns that legitimately differ between two runs of the same (problem, method) (timings).
TIMING_FIELDS = frozenset({"planning_median_ms", "planning_p95_ms", "episode_s", "planning_ms"})


TaskKey = tuple[str, str, str]  # (problem_id, scenario, method)


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)  # round-trips exactly; inf / nan parse back with float()
    return str(value)


INT_FIELDS = frozenset({"seed", "leaf_steps", "bound_leaves", "bound_solved_leaves", "decisions"})


BOOL_FIELDS = frozenset({"found", "bound_exact", "bound_usable"})


TEXT_FIELDS = frozenset(
    {"problem_id", "house", "house_ref", "start_room", "target", "placement", "scenario", "method", "outcome",
     "leaves_visited", "planning_ms"}
)


def parse_row(raw: Mapping[str, str]) -> dict[str, Any]:
    """A CSV row with its types back (ints, bools, floats incl. inf/nan)."""
    row: dict[str, Any] = {}
    for name in CSV_FIELDS:
        text = raw[name]
        if name in TEXT_FIELDS:
            row[name] = text
        elif name in INT_FIELDS:
            row[name] = int(text)
        elif name in BOOL_FIELDS:
            row[name] = text == "1"
        else:
            row[name] = float(text)
    return row


def read_episode_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Complete rows of an episodes CSV, and how many broken rows (an interrupted write) were dropped."""
    if not path.exists():
        return [], 0
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            return [], 0
        if tuple(reader.fieldnames) != CSV_FIELDS:
            raise EvaluationError(
                f"{path}: columns {reader.fieldnames} differ from this version's; start over with --fresh"
            )
        rows, broken = [], 0
        for raw in reader:
            if None in raw or any(raw.get(name) is None for name in CSV_FIELDS):
                broken += 1
                continue
            try:
                rows.append(parse_row(raw))
            except ValueError:
                broken += 1
    return rows, broken


def _write_rows(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_FIELDS)
        for row in rows:
            writer.writerow([_cell(row[name]) for name in CSV_FIELDS])
    tmp.replace(path)


def row_key(row: Mapping[str, Any]) -> TaskKey:
    return (str(row["problem_id"]), str(row["scenario"]), str(row["method"]))


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row without its timing columns (what two runs of the same task must agree on); NaN as "nan"
    so that equal rows compare equal."""
    return {
        k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items() if k not in TIMING_FIELDS
    }
