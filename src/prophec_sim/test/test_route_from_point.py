"""Routes from an arbitrary point on a floor (``building_navigation.plan_route_from``): where a
stopped drive left the robot. Checked against the slow layered-grid Dijkstra and against routes
between nodes."""

from __future__ import annotations

import numpy as np
import pytest

from prophec_sim.world.building_generator import BuildingConfig, generate_building
from prophec_sim.world.building_navigation import plan_route, plan_route_from, reference_route_cost
from prophec_sim.world.generator import GeneratorConfig

#: Coarse cells keep the slow twin's all-cells Dijkstra to a fraction of a second per route.
SMALL_OFFICE = BuildingConfig(rooms=16, floors=2, layout=GeneratorConfig(resolution_m=0.1))
BUILDING_SEED = 11
POINTS = 6


def _free_points(house, rng: np.random.Generator, count: int) -> list[tuple[str, tuple[float, float]]]:  # noqa: ANN001
    """Random free-cell centres on random floors (not node stand points)."""
    floors = list(house.floor_grids)
    picked = []
    for _ in range(count):
        floor = floors[int(rng.integers(len(floors)))]
        grid = house.floor_grids[floor]
        rows, cols = np.nonzero(~grid.occupied)
        k = int(rng.integers(len(rows)))
        picked.append((floor, grid.centre_of((int(rows[k]), int(cols[k])))))
    return picked


def test_routes_from_points_equal_the_layered_grid_dijkstra() -> None:
    house = generate_building(BUILDING_SEED, SMALL_OFFICE)
    rng = np.random.default_rng(5)
    containers = [n.id for n in house.graph if n.is_container]
    crossing = 0
    for floor, point in _free_points(house, rng, POINTS):
        goal = containers[int(rng.integers(len(containers)))]
        route = plan_route_from(house, (floor, point), goal)
        assert route.ok, route.reason
        assert route.cost_m == pytest.approx(reference_route_cost(house, (floor, point), goal), abs=1e-6)
        assert route.legs[0].floor == floor and route.legs[-1].floor == house.graph.floor_of(goal)
        crossing += floor != house.graph.floor_of(goal)
    assert 0 < crossing < POINTS, "the sampled starts include routes within a floor and across floors"


def test_a_node_stand_point_start_is_the_node_route() -> None:
    house = generate_building(BUILDING_SEED, SMALL_OFFICE)
    containers = [n.id for n in house.graph if n.is_container]
    a, b = containers[0], containers[-1]
    start = (house.graph.floor_of(a), house.graph.node(a).stand_point)
    assert house.graph.floor_of(a) != house.graph.floor_of(b)
    from_point, from_node = plan_route_from(house, start, b), plan_route(house, a, b)
    assert from_point.cost_m == from_node.cost_m and from_point.points == from_node.points


def test_bad_starts_fail_with_the_reason() -> None:
    house = generate_building(BUILDING_SEED, SMALL_OFFICE)
    goal = next(n.id for n in house.graph if n.is_container)
    route = plan_route_from(house, ("floor9", (1.0, 1.0)), goal)
    assert not route.ok and "floor9" in route.reason and "floor0" in route.reason
    blocked = plan_route_from(house, ("floor0", (-50.0, -50.0)), goal)
    assert not blocked.ok and "no free cell" in blocked.reason
