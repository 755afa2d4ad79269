"""The evaluation's metric setting (``--metric grid`` against each method's own) and the rule that picks the default."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from prophec_msgs_py.search import Method, Scenario
from prophec_sim.evaluation import cli, harness, metric_choice, results
from prophec_sim.evaluation.bootstrap import Estimate
from prophec_sim.evaluation.metric_choice import decide

#: ``--metric`` values of the two runs the rule pairs (None: no option, each method's own metric).
OWN_METRIC: str | None = None
GRID_METRIC = "grid"


def _cells(means: dict[tuple[str, str], tuple[float, float]]) -> dict[tuple[str, str], Estimate]:
    return {cell: Estimate(mean, mean - 1.0, high, 100) for cell, (mean, high) in means.items()}


def _all_cells(mean: float, high: float) -> dict[tuple[str, str], tuple[float, float]]:
    return {(s.value, m.value): (mean, high) for s in metric_choice.RULE_SCENARIOS
            for family in metric_choice.FAMILIES.values() for m in family}


def test_the_rule_adopts_grid_metres_only_when_every_cell_of_the_family_passes() -> None:
    passing = _all_cells(-1.0, 0.2)
    verdicts = {v.family: v for v in decide(_cells(passing))}
    assert verdicts["prophec"].adopt_grid and verdicts["prophec_plus"].adopt_grid
    assert "become the default" in verdicts["prophec"].text()

    one_wide = dict(passing)
    wide_cell = (Scenario.FULLY_KNOWN.value, Method.PROPHEC_PLUS_MINILM.value)
    one_wide[wide_cell] = (-0.3, metric_choice.UPPER_BOUND_LIMIT_M + 0.1)  # better on average, plausibly worse
    verdicts = {v.family: v for v in decide(_cells(one_wide))}
    assert verdicts["prophec"].adopt_grid and not verdicts["prophec_plus"].adopt_grid
    assert "fully_known/prophec_plus_minilm" in verdicts["prophec_plus"].text()

    worse = dict(passing)
    worse[(Scenario.PARTIALLY_OBSERVED.value, Method.PROPHEC_DOMAIN.value)] = (0.1, 0.3)
    assert not {v.family: v for v in decide(_cells(worse))}["prophec"].adopt_grid

    missing = dict(passing)
    del missing[(Scenario.PARTIALLY_OBSERVED.value, Method.PROPHEC_MINILM.value)]
    verdict = {v.family: v for v in decide(_cells(missing))}["prophec"]
    assert not verdict.adopt_grid and "undecided" in verdict.text() and "prophec_minilm" in verdict.text()


def _run(out: Path, metric: str | None) -> int:
    return cli.main([
        "--out", str(out), "--problems", "2", "--floor-problems", "0", "--methods",
        "greedy_domain,prophec_domain,prophec_plus_domain", "--scenarios", "partially_observed", "--workers", "1",
        "--house-pool", "40", "--seed", "5", "--no-progress", "--bootstrap-resamples", "200",
        *([] if metric is None else ["--metric", metric]),
    ])


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / results.EPISODES_CSV).open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_runs_on_both_metrics_pair_on_the_same_problems_and_the_rule_reads_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    own, grid = tmp_path / "own", tmp_path / "grid"
    assert _run(own, OWN_METRIC) == 0 and _run(grid, GRID_METRIC) == 0
    assert json.loads((own / harness.MANIFEST_JSON).read_text())["planner"]["metric"] is None
    assert json.loads((grid / harness.MANIFEST_JSON).read_text())["planner"]["metric"] == "grid"
    own_rows, grid_rows = _rows(own), _rows(grid)
    key = ("problem_id", "house_ref", "start_room", "target", "seed", "method")
    assert sorted(tuple(r[k] for k in key) for r in own_rows) == sorted(tuple(r[k] for k in key) for r in grid_rows)
    greedy = [(r["problem_id"], r["leaves_visited"]) for r in own_rows if r["method"] == "greedy_domain"]
    assert greedy == [(r["problem_id"], r["leaves_visited"]) for r in grid_rows if r["method"] == "greedy_domain"]
    # a resume refuses to mix the two metrics in one folder
    with pytest.raises(SystemExit) as refused:
        _run(own, GRID_METRIC)
    assert refused.value.code == 2 and "different run" in capsys.readouterr().err
    capsys.readouterr()
    assert metric_choice.main([str(own), str(grid), "--bootstrap-resamples", "200"]) == 0
    printed = capsys.readouterr().out
    assert "## partially_observed" in printed and "Greedy baselines identical in every run: yes" in printed
    # the fully known cells were not run: the rule cannot decide and says which cells it lacks
    assert "undecided, the runs lack fully_known/prophec_minilm" in printed
    assert metric_choice.main([str(own), str(grid), "--bootstrap-resamples", "200", "--tables-only"]) == 0
    tables = capsys.readouterr().out
    assert "## partially_observed" in tables and "verdict" not in tables
