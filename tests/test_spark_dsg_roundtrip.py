"""Every data-set house exports to Spark-DSG (JSON file) and imports back to an equal scene graph, and
the planner decides identically on the original and the round-tripped house: both scenarios, one
decision each with the domain and the small language-model prior (PROPHE-C)."""

from __future__ import annotations

from pathlib import Path

import pytest
from prophec_msgs_py.dataset import iter_houses
from prophec_msgs_py.house import House
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_msgs_py.spark_dsg_convert import from_spark_dsg, load_dsg, save_dsg, to_spark_dsg
from prophec_planner.decision import SearchState
from prophec_planner.factory import make_planner
from prophec_sim.episode.cli import default_start_room
from prophec_sim.world.household import World

TARGET = "laptop"
METHODS = (Method.PROPHEC_DOMAIN, Method.PROPHEC_SM)
DATASET_HOUSES = 700


def _first_decision(planner: object, house: House, scenario: Scenario) -> tuple[object, ...]:
    world = World(house, scenario, default_start_room(house), TARGET)
    decision = planner.decide(SearchState(world.observed, world.robot_node, TARGET, frozenset(), 0))  # type: ignore[attr-defined]
    return (decision.leaf, decision.first_actions, dict(decision.belief), decision.best_values)


@pytest.mark.dataset
@pytest.mark.slow
def test_every_dataset_house_round_trips_and_decides_identically(dataset_dir: Path, tmp_path: Path) -> None:
    planners = {m: make_planner(m, PlannerConfig(seed=5)) for m in METHODS}
    path = tmp_path / "graph.json"
    houses = 0
    for house in iter_houses(dataset_dir):
        save_dsg(to_spark_dsg(house.graph, house.id), path)
        imported = from_spark_dsg(load_dsg(path))
        assert imported.exact, house.id
        assert imported.graph == house.graph, house.id
        assert list(imported.graph.nodes) == list(house.graph.nodes), f"{house.id}: node order changed"
        twin = House(house.id, imported.graph, house.grid, str(path))
        for scenario in Scenario:
            for method, planner in planners.items():
                assert _first_decision(planner, twin, scenario) == _first_decision(planner, house, scenario), (
                    house.id, scenario.value, method.value)
        houses += 1
    assert houses == DATASET_HOUSES
