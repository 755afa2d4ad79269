"""Unseen room-type shares, truth against the fitted rule's exact expectation (``unseen_room_shares``)."""

from __future__ import annotations

import pytest
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import PlannerConfig

from prophec_sim.evaluation import unseen_room_shares
from prophec_sim.evaluation.problems import EvaluationError
from prophec_sim.evaluation.unseen_room_shares import markdown, pair_shares
from prophec_sim.world.generator import generate_house


@pytest.mark.parametrize("seed", [0, 3, 8])
def test_fitted_on_the_house_itself_the_expectation_is_the_truth(seed: int) -> None:
    """One fitted house: one room set, so every pair's unseen rooms are exactly the truth's."""
    house = generate_house(seed)
    shares = pair_shares([house], [house], PlannerConfig(max_rooms=len(house.rooms())), room_set_smoothing=0.0)
    assert shares.no_candidate == 0 and sum(shares.truth.values()) > 0
    assert set(shares.truth) == set(shares.fitted)
    for room_type, count in shares.truth.items():
        assert shares.fitted[room_type] == pytest.approx(count)


def test_other_houses_give_a_different_expectation_and_a_table() -> None:
    houses = [generate_house(s) for s in range(6)]
    shares = pair_shares(houses[:3], houses[3:], PlannerConfig())
    assert shares.houses == 3
    assert shares.fitted != shares.truth
    labels = {room.label for h in houses[3:] for room in h.graph.of_class(NodeClass.ROOM)}
    assert set(shares.truth) <= labels
    text = markdown([("a -> b", shares)])
    assert text.count("\n") == 3 and "| a -> b | 3 |" in text


def test_no_houses_is_an_error() -> None:
    with pytest.raises(EvaluationError, match="no houses"):
        pair_shares([], [generate_house(0)], PlannerConfig())


def test_a_missing_dataset_folder_is_bad_input(tmp_path, capsys) -> None:
    assert unseen_room_shares.main(["--dataset", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
