"""The ``room_sets`` pseudo-count chosen by held-out log-likelihood (``room_set_smoothing``)."""

from __future__ import annotations

import math

import pytest
from prophec_msgs_py.search import PlannerConfig

from prophec_sim.evaluation import room_set_smoothing
from prophec_sim.evaluation.problems import EvaluationError
from prophec_sim.evaluation.room_set_smoothing import choose, held_out, markdown
from prophec_sim.world.generator import generate_house


def test_in_sample_every_pair_is_possible_and_the_score_is_finite() -> None:
    houses = [generate_house(s) for s in range(4)]
    score = held_out(houses, houses, 0.0, PlannerConfig())
    assert score.impossible == 0 and math.isfinite(score.log_likelihood) and score.log_likelihood < 0
    assert score.houses == pytest.approx(len(houses), rel=0.5)


def _room_set(house) -> tuple[str, ...]:
    return tuple(sorted(house.graph.node(r).label for r in house.rooms()))


def test_a_set_the_fit_never_saw_is_impossible_without_smoothing_and_possible_with_it() -> None:
    """Scored houses whose room set none of the fitted houses holds, but of a size and types they
    hold (what the base measure spans)."""
    fit_on = [generate_house(s) for s in range(6)]
    seen = {_room_set(h) for h in fit_on}
    sizes = {len(h.rooms()) for h in fit_on}
    types = {label for h in fit_on for label in _room_set(h)}
    score_on = [h for h in (generate_house(s) for s in range(6, 40))
                if _room_set(h) not in seen and len(h.rooms()) in sizes and set(_room_set(h)) <= types][:3]
    assert score_on
    config = PlannerConfig(max_rooms=max(sizes))
    plain = held_out(fit_on, score_on, 0.0, config)
    smoothed = held_out(fit_on, score_on, 10.0, config)
    assert plain.impossible > 0 and plain.log_likelihood == -math.inf
    # Only sets are smoothed: a pair left impossible is an unseen count its |K| row never holds.
    assert smoothed.impossible < plain.impossible


def test_the_rule_picks_the_best_candidate_and_the_table_marks_it() -> None:
    houses = [generate_house(s) for s in range(8)]
    chosen, rows = choose(houses, PlannerConfig(), candidates=(0.0, 1.0, 10.0))
    assert [a for a, _, _ in rows] == [0.0, 1.0, 10.0]
    scores = {a: (e.log_likelihood + o.log_likelihood) / (e.houses + o.houses) for a, e, o in rows}
    assert scores[chosen] == max(scores.values())
    text = markdown(chosen, rows)
    assert text.count("\n") == 5 and f"| {chosen:g} (chosen) |" in text


def test_no_houses_is_an_error() -> None:
    with pytest.raises(EvaluationError, match="no houses"):
        held_out([], [generate_house(0)], 1.0, PlannerConfig())


def test_a_missing_dataset_folder_is_bad_input(tmp_path, capsys) -> None:
    assert room_set_smoothing.main(["--dataset", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
