"""The planner benchmark runs with every prior and prints what it measured (figures not asserted:
speed is the benchmark's business, not a test's)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from prophec_planner.priors import PriorKind

from prophec_sim.episode import planner_benchmark


@pytest.mark.parametrize("prior", [k.value for k in PriorKind])
def test_benchmark_prints_load_and_decision_times(prior: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # An empty folder: no data-set houses, so the synthetic 36-room building only.
    assert planner_benchmark.main(["--prior", prior, "--decisions", "3", "--skip-large", "--dataset", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(rf"prior {prior}: loaded in \d+\.\d\d s, resident memory \+-?\d+ MiB", out)
    assert len(re.findall(r"n=3 +median +\d+\.\d+ ms", out)) == 2  # both scenarios of the 36-room building


@pytest.mark.dataset
def test_benchmark_gives_decisions_the_house_map(private_dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--decisions", "3", "--skip-large", "--dataset", str(private_dataset), "--hallucination-model", "fitted",
            "--link-model", "dataset", "--maps"]
    assert planner_benchmark.main(argv) == 0
    out = capsys.readouterr().out
    assert "hallucination fitted, link model dataset, maps" in out
    assert re.search(r"data set, partially_observed +n=\d+ +median +\d+\.\d+ ms", out)
