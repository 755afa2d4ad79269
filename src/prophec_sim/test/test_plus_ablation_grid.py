"""The PROPHE-C+ ablation hands the house's map to the grid-metres variant, and only to it."""

from __future__ import annotations

from prophec_msgs_py.search import PlannerConfig
from prophec_planner.prophec_plus import Metric, ProphecPlusPlanner

from prophec_sim.evaluation.plus_ablation import CHOSEN, GRID_VARIANT, VARIANTS, _planner
from prophec_sim.world.generator import generate_house


def test_only_the_grid_variant_gets_the_map() -> None:
    house = generate_house(4)
    config = PlannerConfig(seed=0)
    grid_planner = _planner(GRID_VARIANT, "domain", config, house)
    assert isinstance(grid_planner, ProphecPlusPlanner) and grid_planner.rule.metric is Metric.GRID
    assert grid_planner.geodesics is not None and grid_planner.geodesics.grid is house.grid
    straight = _planner(CHOSEN, "domain", config, house)
    assert isinstance(straight, ProphecPlusPlanner) and straight.geodesics is None
    assert VARIANTS[CHOSEN] != VARIANTS[GRID_VARIANT]
