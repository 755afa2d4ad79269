"""The dsg_bridge's floor plans without ROS (``prophec_sim.hydra.bridge_maps``): one all-free grid per
floor of a graph streamed through Spark-DSG, announced as the sim announces its floors, and routes
on them that count stairs and lifts."""

from __future__ import annotations

import math

import pytest

from prophec_msgs_py.floor_maps import map_floors
from prophec_msgs_py.scene_graph import TRANSITION_COST_M, NodeClass, SceneGraph, edge_weight_m
from prophec_msgs_py.search import Scenario
from prophec_msgs_py.spark_dsg_convert import to_spark_dsg
from prophec_sim.hydra.bridge import live_graph
from prophec_sim.hydra.bridge_maps import (
    BridgeMapError,
    FloorPlan,
    PublishedPlans,
    bridge_house,
    floor_plans,
    free_grid,
)
from prophec_sim.world.building_generator import generate_preset
from prophec_sim.world.building_navigation import plan_route, reference_route_cost
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World

#: The bridge node's defaults (``BridgeConfig``), m.
RESOLUTION_M = 0.05
MARGIN_M = 2.0
#: A coarse cell for the slow twin's Dijkstra over every cell of every floor (m).
COARSE_RESOLUTION_M = 0.25
#: Costs of the fast route and its slow twin agree to this (m).
TOLERANCE_M = 1e-6


def _streamed(preset: str):  # noqa: ANN202 (the live graph and its ground-truth house)
    """A building as the bridge receives it: fully known, exported to Spark-DSG and converted back."""
    house = generate_preset(preset, 0)
    observed = World(house, Scenario.FULLY_KNOWN, house.rooms()[0], "book").observed
    return live_graph(to_spark_dsg(observed, house.id)).graph, house


def _without_floor(graph: SceneGraph, floor_id: str) -> SceneGraph:
    """``graph`` before Hydra mapped ``floor_id``: its nodes and every edge touching them removed."""
    kept = [n for n in graph if graph.floor_of(n.id) != floor_id]
    ids = {n.id for n in kept}
    return SceneGraph(kept, [e for e in graph.edges if e.source in ids and e.target in ids])


def _outline(floor):  # noqa: ANN001, ANN202 (MapFloor -> comparable structure)
    return (floor.floor_id, floor.index, floor.count, [n.id for n in floor.nodes], [e.key for e in floor.edges])


def test_one_free_grid_per_floor_covers_exactly_that_floors_nodes() -> None:
    graph, _ = _streamed("home")
    house = bridge_house("home_0", graph, RESOLUTION_M, MARGIN_M)
    floors = [n.id for n in graph.of_class(NodeClass.FLOOR)]
    assert len(floors) == 3 and set(house.floor_grids) == set(floors) and house.grid is house.floor_grids[floors[0]]
    for floor in floors:
        grid = house.floor_grids[floor]
        assert not grid.occupied.any(), "all free"
        points = [p for n in graph if graph.floor_of(n.id) == floor for p in (n.position, n.stand_point)]
        low_x, low_y = min(p[0] for p in points), min(p[1] for p in points)
        assert grid.origin == pytest.approx((low_x - MARGIN_M, low_y - MARGIN_M), abs=1e-12)
        high_x, high_y = max(p[0] for p in points) + MARGIN_M, max(p[1] for p in points) + MARGIN_M
        assert 0 <= grid.origin[0] + grid.width * RESOLUTION_M - high_x <= 2 * RESOLUTION_M
        assert 0 <= grid.origin[1] + grid.height * RESOLUTION_M - high_y <= 2 * RESOLUTION_M
    assert len({(g.origin, g.width, g.height) for g in house.floor_grids.values()}) == 3, "each floor its own extent"


def test_the_floors_are_announced_as_the_sim_announces_them() -> None:
    graph, truth = _streamed("office36")
    plans = floor_plans(bridge_house(truth.id, graph, RESOLUTION_M, MARGIN_M))
    assert [_outline(p.floor) for p in plans] == [_outline(f) for f in map_floors(truth)]
    assert [p.floor.index for p in plans] == [0, 1, 2]


def test_routes_on_the_free_floor_grids_count_stairs_and_lifts() -> None:
    graph, truth = _streamed("home")
    fine = bridge_house(truth.id, graph, RESOLUTION_M, MARGIN_M)
    coarse = bridge_house(truth.id, graph, COARSE_RESOLUTION_M, MARGIN_M)
    rooms = [n.id for n in graph.of_class(NodeClass.ROOM)]
    start = rooms[0]
    crossing = [r for r in rooms if graph.floor_of(r) != graph.floor_of(start)]
    assert crossing
    for room in crossing:
        route = plan_route(fine, start, room)
        assert route.ok and route.transitions, room
        assert route.cost_m == pytest.approx(route.driven_m + sum(t.cost_m for t in route.transitions), abs=1e-9)
        for t in route.transitions:  # each stairs flight / lift ride costs its length plus its transition cost
            ends = graph.node(t.from_room), graph.node(t.to_room)
            assert t.cost_m == pytest.approx(edge_weight_m(*ends, t.relation), abs=1e-9)
            assert t.cost_m >= TRANSITION_COST_M[t.relation] > 0
        slow = reference_route_cost(coarse, start, room)
        assert math.isclose(plan_route(coarse, start, room).cost_m, slow, abs_tol=TOLERANCE_M), room
    same = [r for r in rooms if r != start and graph.floor_of(r) == graph.floor_of(start)]
    assert not plan_route(fine, start, same[0]).transitions


def test_a_floor_less_graph_keeps_one_grid_over_every_node() -> None:
    house = generate_house(7)
    graph = World(house, Scenario.FULLY_KNOWN, house.rooms()[0], "book").observed
    plans = floor_plans(bridge_house(house.id, graph, RESOLUTION_M, MARGIN_M))
    assert len(plans) == 1 and plans[0].floor is None
    grid = plans[0].grid
    points = [p for n in graph for p in (n.position, n.stand_point)]
    assert grid.origin == pytest.approx((min(p[0] for p in points) - MARGIN_M, min(p[1] for p in points) - MARGIN_M))
    assert all(grid.is_free(grid.cell_of(p)) for p in points)


def test_published_plans_go_out_when_a_floor_appears_grows_or_changes() -> None:
    graph, truth = _streamed("home")
    top = [n.id for n in graph.of_class(NodeClass.FLOOR)][-1]
    earlier = _without_floor(graph, top)
    published = PublishedPlans()
    first = published.update(floor_plans(bridge_house(truth.id, earlier, RESOLUTION_M, MARGIN_M)))
    assert [(p.floor.index, p.floor.count) for p in first] == [(0, 2), (1, 2)]
    assert published.update(floor_plans(bridge_house(truth.id, earlier, RESOLUTION_M, MARGIN_M))) == []
    # Hydra maps the top floor: every floor's count changes, so all are re-announced; the lower
    # floors keep the grids already sent (the new graph lies inside them).
    second = published.update(floor_plans(bridge_house(truth.id, graph, RESOLUTION_M, MARGIN_M)))
    assert [(p.floor.index, p.floor.count) for p in second] == [(0, 3), (1, 3), (2, 3)]
    assert second[0].grid is first[0].grid and second[1].grid is first[1].grid
    # A room of the ground floor moves 10 m out: only that floor's grid grows.
    room = next(n for n in graph.of_class(NodeClass.ROOM)
                if graph.floor_of(n.id) == second[0].floor.floor_id and n.id not in
                {m.id for m in second[0].floor.nodes})
    moved = graph.with_changes([type(room)(room.id, room.node_class, room.label,
                                           (room.position[0] + 10.0, room.position[1]))])
    third = published.update(floor_plans(bridge_house(truth.id, moved, RESOLUTION_M, MARGIN_M)))
    assert [p.floor.index for p in third] == [0] and third[0].grid.width > first[0].grid.width


def test_a_floor_id_that_cannot_name_a_topic_is_refused_by_name() -> None:
    graph, truth = _streamed("home")
    floor = graph.node([n.id for n in graph.of_class(NodeClass.FLOOR)][0])
    renamed = SceneGraph([type(floor)("ground floor", floor.node_class, floor.label, floor.position)
                          if n.id == floor.id else n for n in graph],
                         [e.__class__("ground floor" if e.source == floor.id else e.source,
                                      "ground floor" if e.target == floor.id else e.target, e.relation)
                          for e in graph.edges])
    with pytest.raises(BridgeMapError, match="floor id 'ground floor' cannot name a map topic"):
        bridge_house(truth.id, renamed, RESOLUTION_M, MARGIN_M)
    with pytest.raises(ValueError, match="at least one point"):
        free_grid([], RESOLUTION_M, MARGIN_M)
    assert FloorPlan(None, free_grid([(0.0, 0.0)], RESOLUTION_M, MARGIN_M)).key is None
