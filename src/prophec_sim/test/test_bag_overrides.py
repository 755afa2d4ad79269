"""``prophec_bag verify --set``: planner parameters from text, bad names and values named."""

from __future__ import annotations

import pytest
from prophec_msgs_py.search import Metric
from prophec_sim.bags.verify import BagError, parse_overrides


def test_a_bag_replay_takes_the_metric_as_an_override_and_names_a_bad_one() -> None:
    assert parse_overrides(["metric=grid", "seed=4"]) == {"metric": Metric.GRID, "seed": 4}
    with pytest.raises(BagError, match="'metres' is not a valid Metric"):
        parse_overrides(["metric=metres"])
