"""``PlannerConfig.metric``: the planners ``make_planner`` builds from it, the wire form, bad values
named, and the scene-graph fallback where a grid metric has no grid (said once)."""

from __future__ import annotations

import logging

import pytest
from prophec_msgs_py.messages import decode, encode
from prophec_msgs_py.messages.types import SearchRequest
from prophec_msgs_py.search import ConfigError, Method, Metric, PlannerConfig, Scenario
from prophec_planner.decision import SearchState
from prophec_planner.factory import make_planner
from prophec_planner.planner import ProphecPlanner
from prophec_planner.prophec_plus import PROPHEC_PLUS_RULE, ProphecPlusPlanner


def test_the_default_leaves_every_method_on_its_own_metric() -> None:
    config = PlannerConfig()
    assert config.metric is None
    paper = make_planner(Method.PROPHEC_DOMAIN, config)
    plus = make_planner(Method.PROPHEC_PLUS_DOMAIN, config)
    assert isinstance(paper, ProphecPlanner) and not paper.uses_geodesics
    assert isinstance(plus, ProphecPlusPlanner) and plus.rule == PROPHEC_PLUS_RULE


@pytest.mark.parametrize("metric", list(Metric))
def test_plus_measures_on_the_configured_metric(metric: Metric) -> None:
    plus = make_planner(Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(metric=metric.value))
    assert isinstance(plus, ProphecPlusPlanner)
    assert plus.rule.metric is metric and plus.uses_geodesics == (metric is Metric.GRID)
    assert plus.rule.search is PROPHEC_PLUS_RULE.search and plus.rule.tail is PROPHEC_PLUS_RULE.tail


def test_the_paper_rule_takes_graph_or_grid_and_names_any_other() -> None:
    grid = make_planner(Method.PROPHEC_DOMAIN, PlannerConfig(metric=Metric.GRID))
    graph = make_planner(Method.PROPHEC_DOMAIN, PlannerConfig(metric=Metric.GRAPH))
    assert isinstance(grid, ProphecPlanner) and grid.uses_geodesics
    assert isinstance(graph, ProphecPlanner) and not graph.uses_geodesics
    with pytest.raises(ConfigError, match="metric: 'straight'"):
        make_planner(Method.PROPHEC_DOMAIN, PlannerConfig(metric=Metric.STRAIGHT))


def test_a_bad_metric_is_named_and_the_wire_carries_the_field() -> None:
    with pytest.raises(ConfigError, match="metric: 'metres' is not one of"):
        PlannerConfig(metric="metres")
    request = SearchRequest(episode_id="ep-1", target="laptop", method=Method.PROPHEC_PLUS_DOMAIN,
                            scenario=Scenario.FULLY_KNOWN, planner=PlannerConfig(metric=Metric.GRID))
    assert decode(encode(request), SearchRequest).planner.metric is Metric.GRID
    assert PlannerConfig.text_type("metric") is Metric and PlannerConfig.text_type("seed") is int


def test_without_a_grid_the_paper_rule_measures_on_the_graph_and_says_so_once(
        caplog: pytest.LogCaptureFixture) -> None:
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_house(4)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    state = SearchState(world.observed, world.robot_node, "laptop")  # no maps: a Hydra graph
    config = PlannerConfig(seed=3)
    on_graph = make_planner(Method.PROPHEC_DOMAIN, config).decide(state)
    grid = make_planner(Method.PROPHEC_DOMAIN, PlannerConfig(seed=3, metric=Metric.GRID))
    with caplog.at_level(logging.INFO, logger="prophec_planner.planner"):
        first = grid.decide(state)
        grid.decide(state)
    said = [r for r in caplog.records if "without an occupancy grid" in r.getMessage()]
    assert len(said) == 1
    assert first.leaf == on_graph.leaf and first.best_values == on_graph.best_values

