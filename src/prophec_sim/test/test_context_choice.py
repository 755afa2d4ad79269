"""The MiniLM context-choice script: it reads only the tuning split, and picks the mode with fewer
metres (checked on hand-made episodes), and a short real run prints its table."""

from __future__ import annotations

from pathlib import Path

import pytest
from prophec_msgs_py.search import Method, Scenario
from prophec_planner.embeddings import ContextMode

from prophec_sim.evaluation import context_choice
from prophec_sim.evaluation.context_choice import Episode, TuningHouses, report
from prophec_sim.evaluation.problems import EvaluationError


@pytest.mark.dataset
def test_only_tuning_houses_are_read(dataset_dir: Path) -> None:
    refs = TuningHouses(dataset_dir).refs()
    numbers = sorted(int(r.removeprefix("house_").removesuffix(".json")) for r in refs)
    assert numbers == list(range(500))  # the shared data set holds 0..699


def test_a_folder_without_tuning_houses_is_refused(tmp_path: Path) -> None:
    with pytest.raises(EvaluationError):
        TuningHouses(tmp_path).refs()


def test_report_picks_the_mode_with_fewer_metres() -> None:
    episodes = []
    for i in range(3):
        for method in context_choice.METHODS:
            for scenario in Scenario:
                episodes.append(Episode(f"p{i}", method, scenario, ContextMode.WORDS, True, 10.0 + i, 3))
                episodes.append(Episode(f"p{i}", method, scenario, ContextMode.PHRASE, True, 7.0 + i, 2))
    text, better = report(episodes)
    assert better is ContextMode.PHRASE
    assert "cells: words 11.00 m, phrase 8.00 m" in text
    assert "-3.00 [-3.00, -3.00] m (n = 12)" in text
    flipped = [Episode(e.problem, e.method, e.scenario,
                       ContextMode.PHRASE if e.mode is ContextMode.WORDS else ContextMode.WORDS,
                       e.found, e.astar_m, e.leaf_steps) for e in episodes]
    assert report(flipped)[1] is ContextMode.WORDS


@pytest.mark.dataset
def test_a_short_run_prints_the_table(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert context_choice.main(["--dataset", str(dataset_dir), "--problems", "2", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert out.count("| prophec_minilm |") == 4 and out.count("| greedy_lang_minilm |") == 4
    assert f"| {Method.PROPHEC_MINILM.value} | {Scenario.FULLY_KNOWN.value} | phrase | 2 |" in out
    assert "better context for minilm:" in out
