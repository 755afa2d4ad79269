"""Comparing runs that differ in one planner setting: means over the problems every run found, the
sum, step-capped counts, paired differences and the greedy check, on hand-made rows."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from prophec_sim.evaluation import setting_comparison as sc
from prophec_sim.evaluation.problems import EvaluationError, building_ref

CAP = 200
PO = "partially_observed"


def row(problem: str, preset: str, method: str, metres: float | None, decisions: int = 5) -> dict[str, str]:
    found = metres is not None
    return {"problem_id": problem, "house_ref": building_ref(preset, 0), "scenario": PO, "method": method,
            "found": "1" if found else "0", "outcome": "found" if found else "failed",
            "astar_m": str(metres if found else 0.0), "decisions": str(decisions if found else CAP)}


def runs() -> list[sc.Run]:
    a = [row("home-0", "home", "prophec_sm", 10.0), row("home-1", "home", "prophec_sm", 30.0),
         row("office36-0", "office36", "prophec_domain", 50.0), row("home-0", "home", "greedy_domain", 7.0)]
    b = [row("home-0", "home", "prophec_sm", 14.0), row("home-1", "home", "prophec_sm", None),
         row("office36-0", "office36", "prophec_domain", 40.0), row("home-0", "home", "greedy_domain", 7.0)]
    return [sc.Run("all", tuple(a), CAP), sc.Run("off", tuple(b), CAP)]


def test_means_over_common_problems_sum_capped_and_pairs() -> None:
    comparison = sc.compare_runs(runs(), "all", PO, np.random.default_rng(0), resamples=200)
    # home-1 was not found by "off": only home-0 counts in the home cell, for both runs
    assert comparison.common == {("home", "prophec_sm"): 1, ("office36", "prophec_domain"): 1}
    assert comparison.means["all"] == {("home", "prophec_sm"): 10.0, ("office36", "prophec_domain"): 50.0}
    assert comparison.means["off"] == {("home", "prophec_sm"): 14.0, ("office36", "prophec_domain"): 40.0}
    assert comparison.score("all") == 60.0 and comparison.score("off") == 54.0
    assert comparison.capped == {"all": 0, "off": 1}
    assert comparison.paired["off"][("home", "prophec_sm")].mean == 4.0
    assert comparison.pooled["off"].mean == pytest.approx(-3.0) and comparison.pooled["off"].n == 2
    assert comparison.greedy_mismatches == ()
    text = sc.markdown(comparison, ["all", "off"], "all")
    assert "**60.0**" in text and "**54.0**" in text and "identical in every run: yes" in text


def test_greedy_differences_and_bad_input_are_named(tmp_path: Path) -> None:
    a, b = runs()
    changed = sc.Run("off", tuple(r if r["method"] != "greedy_domain" else {**r, "astar_m": "8.0"} for r in b.rows), CAP)
    comparison = sc.compare_runs([a, changed], "all", PO, np.random.default_rng(0), resamples=50)
    assert comparison.greedy_mismatches == ("off: ('home', 'greedy_domain') differs from all",)
    with pytest.raises(EvaluationError, match="reference 'none'"):
        sc.compare_runs([a, b], "none", PO, np.random.default_rng(0))
    with pytest.raises(EvaluationError, match="episodes.csv and run.json"):
        sc.load_run(tmp_path)


def test_cli_reads_run_folders(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for run in runs():
        folder = tmp_path / run.name
        folder.mkdir()
        with (folder / "episodes.csv").open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(run.rows[0]))
            writer.writeheader()
            writer.writerows(run.rows)
        (folder / "run.json").write_text(json.dumps({"planner": {"max_decisions": CAP}}), encoding="utf-8")
    assert sc.main([str(tmp_path / "all"), str(tmp_path / "off"), "--reference", "all",
                    "--bootstrap-resamples", "50"]) == 0
    assert "**54.0**" in capsys.readouterr().out
