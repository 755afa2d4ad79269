"""Geodesic tables against the plain twin: one heapq Dijkstra over every cell of every floor plus
the portal links; incremental fields; the cache by map digest."""

from __future__ import annotations

import heapq
import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass
from prophec_planner.geodesic_tables import GeodesicTable, configure_tables, stand_points, tables_for
from prophec_planner.planner_maps import SINGLE_FLOOR, PlannerMaps, Portal
from test_grid_distances import plain_dijkstra

RES_M = 0.5  # coarse enough not to be merged (>= MIN_CELL_M)
SNAP_M = 0.5

Node = tuple[str | None, int, int]


def plain_cell(free: np.ndarray, point: tuple[float, float]) -> tuple[int, int] | None:
    """The free cell whose centre is nearest ``point`` (its own cell if free), within SNAP_M."""
    row, col = math.floor(point[1] / RES_M), math.floor(point[0] / RES_M)
    if 0 <= row < free.shape[0] and 0 <= col < free.shape[1] and free[row, col]:
        return (row, col)
    found = [(math.hypot((c + 0.5) * RES_M - point[0], (r + 0.5) * RES_M - point[1]), r, c)
             for r in range(free.shape[0]) for c in range(free.shape[1]) if free[r, c]]
    if not found or min(found)[0] > SNAP_M:
        return None
    return min(found)[1:]


def plain_distances(frees: dict[str | None, np.ndarray], links: list[tuple[Node, Node, float]],
                    start: Node) -> dict[Node, float]:
    """Octile metres from ``start`` to every reachable (floor, row, col): 8 moves on each floor, a
    diagonal only with both orthogonal neighbours free, plus the portal links (both ways)."""
    jumps: dict[Node, list[tuple[Node, float]]] = {}
    for a, b, cost in links:
        jumps.setdefault(a, []).append((b, cost))
        jumps.setdefault(b, []).append((a, cost))
    best = {start: 0.0}
    queue = [(0.0, start)]
    while queue:
        d, here = heapq.heappop(queue)
        if d > best[here]:
            continue
        floor, r, c = here
        free = frees[floor]
        steps = []
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < free.shape[0] and 0 <= nc < free.shape[1]):
                    continue
                if not free[nr, nc] or (dr and dc and not (free[r + dr, c] and free[r, c + dc])):
                    continue
                steps.append(((floor, nr, nc), (math.sqrt(2.0) if dr and dc else 1.0) * RES_M))
        for there, cost in steps + jumps.get(here, []):
            if d + cost < best.get(there, math.inf):
                best[there] = d + cost
                heapq.heappush(queue, (d + cost, there))
    return best


def plain_matrix(frees: dict[str | None, np.ndarray], portals: list[Portal],
                 points: list[tuple[str | None, tuple[float, float]]]) -> np.ndarray:
    links = []
    for p in portals:
        a, b = plain_cell(frees[p.floor_a], p.point_a), plain_cell(frees[p.floor_b], p.point_b)
        if a is not None and b is not None:
            links.append(((p.floor_a, *a), (p.floor_b, *b), p.cost_m))
    cells = [plain_cell(frees[f], pt) if f in frees else None for f, pt in points]
    out = np.full((len(points), len(points)), math.nan)
    for i, ci in enumerate(cells):
        if ci is None:
            continue
        reach = plain_distances(frees, links, (points[i][0], *ci))
        for j, cj in enumerate(cells):
            if cj is not None:
                out[i, j] = reach.get((points[j][0], *cj), math.inf)
    return out


def random_point(rng: np.random.Generator, free: np.ndarray) -> tuple[float, float]:
    height, width = free.shape
    return (float(rng.uniform(-0.3, width * RES_M + 0.3)), float(rng.uniform(-0.3, height * RES_M + 0.3)))


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 10_000), floors=st.integers(1, 3), height=st.integers(2, 8),
       width=st.integers(2, 8), wall_share=st.floats(0.0, 0.5), portal_count=st.integers(0, 3))
def test_tables_equal_a_plain_dijkstra_over_every_floor(seed: int, floors: int, height: int, width: int,
                                                        wall_share: float, portal_count: int) -> None:
    rng = np.random.default_rng(seed)
    ids: list[str | None] = [SINGLE_FLOOR] if floors == 1 and portal_count == 0 else [f"f{k}" for k in range(floors)]
    occupied = {f: rng.random((height, width)) < wall_share for f in ids}
    portals = []
    for _ in range(portal_count if len(ids) > 1 or ids[0] is not None else 0):
        fa, fb = rng.choice(len(ids), 2, replace=len(ids) == 1)
        portals.append(Portal(ids[fa], random_point(rng, occupied[ids[fa]]), ids[fb],
                              random_point(rng, occupied[ids[fb]]), float(rng.uniform(0.0, 6.0))))
    maps = PlannerMaps({f: OccupancyGrid(o, RES_M) for f, o in occupied.items()}, tuple(portals))
    table = GeodesicTable(maps)
    points = [(ids[int(rng.integers(len(ids)))], random_point(rng, occupied[ids[0]])) for _ in range(5)]
    first, later = points[:3], points  # incremental: a second call adds two points to three known
    frees = {f: ~o for f, o in occupied.items()}
    assert table.matrix(first) == pytest.approx(plain_matrix(frees, portals, first), nan_ok=True)
    assert table.matrix(later) == pytest.approx(plain_matrix(frees, portals, later), nan_ok=True)
    table.add_points(later)  # the worker's hubs, then a reveal measured by look-ups
    revealed = later + [(ids[int(rng.integers(len(ids)))], random_point(rng, occupied[ids[0]])) for _ in range(2)]
    assert table.matrix(revealed) == pytest.approx(plain_matrix(frees, portals, revealed), nan_ok=True)


def two_floors() -> tuple[PlannerMaps, dict[str, np.ndarray]]:
    """Two 6 m x 3 m floors at 0.5 m; floor f0 split by a full wall at x = 3 m; stairs from the left
    half of f0 to f1 and a lift from f1 to the right half of f0: the only way across f0 is upstairs."""
    f0 = np.zeros((6, 12), dtype=bool)
    f0[:, 6] = True
    f1 = np.zeros((6, 12), dtype=bool)
    portals = (Portal("f0", (0.75, 0.75), "f1", (0.75, 0.75), 4.0), Portal("f1", (5.25, 0.75), "f0", (5.25, 0.75), 2.0))
    return PlannerMaps({"f0": OccupancyGrid(f0, RES_M), "f1": OccupancyGrid(f1, RES_M)}, portals), {"f0": ~f0, "f1": ~f1}


def test_across_a_wall_the_way_runs_over_the_other_floor() -> None:
    maps, frees = two_floors()
    points = [("f0", (1.25, 2.25)), ("f0", (4.75, 2.25)), ("f1", (3.0, 2.25))]
    got = GeodesicTable(maps).matrix(points)
    assert got == pytest.approx(plain_matrix(frees, list(maps.portals), points))
    assert got[0, 1] > 4.0 + 2.0 + 4.5  # both transitions and the drive upstairs: no way through the wall


def test_a_point_costs_one_search_at_most_and_after_the_worker_none() -> None:
    """The portal graph costs one field per floor (the other ends are looked up in it); a decision's
    point costs at most one search, once; once the worker made the known cells hubs, a revealed
    point costs none (its metres are look-ups); the cache is by digest."""
    configure_tables()  # no field of these grids in memory
    maps, frees = two_floors()
    table = tables_for(maps)
    again, _ = two_floors()  # another PlannerMaps of the same grids and portals: the same digest
    assert tables_for(again) is table
    assert table.fields_computed == 2  # one per floor with portal ends
    a, b, c = ("f0", (1.25, 2.25)), ("f0", (2.25, 0.25)), ("f1", (3.0, 2.25))
    table.matrix([a, b])
    assert table.fields_computed == 2 + 2
    table.matrix([a, b, c])
    table.matrix([c, a])
    assert table.fields_computed == 2 + 3
    table.add_points([a, b, c])  # the worker: every known cell a hub
    searched = table.fields_computed
    revealed = [("f0", (0.75, 2.75)), ("f1", (4.25, 1.25))]
    got = table.matrix([a, b, c, *revealed])
    assert table.fields_computed == searched
    assert got == pytest.approx(plain_matrix(frees, list(maps.portals), [a, b, c, *revealed]))


def test_fields_added_from_a_worker_thread_are_the_ones_a_decision_reads() -> None:
    maps, frees = two_floors()
    table = GeodesicTable(maps)
    points = [("f0", (0.25 + 0.5 * k, 2.75)) for k in range(6)] + [("f1", (0.25 + 0.5 * k, 0.25)) for k in range(6)]
    worker = threading.Thread(target=table.add_points, args=(points[::2],))
    worker.start()
    got = table.matrix(points)  # computes what the worker has not yet added
    worker.join()
    assert got == pytest.approx(plain_matrix(frees, list(maps.portals), points))
    assert table.matrix(points) == pytest.approx(got)


def test_stand_points_are_the_leaves_doorways_and_robot_on_their_floors() -> None:
    from prophec_msgs_py.scene_graph import Edge, Node as GraphNode, NodeClass, Relation, SceneGraph

    graph = SceneGraph(
        [GraphNode("b", NodeClass.BUILDING, "building", (0.0, 0.0)), GraphNode("f0", NodeClass.FLOOR, "floor", (0.0, 0.0)),
         GraphNode("r", NodeClass.ROOM, "kitchen", (1.0, 1.0), doorways=((2.0, 1.0),)),
         GraphNode("t", NodeClass.FURNITURE, "table", (1.5, 1.5), approach=(1.5, 1.0))],
        [Edge("b", "f0", Relation.CONTAINS), Edge("f0", "r", Relation.CONTAINS), Edge("r", "t", Relation.CONTAINS)])
    assert stand_points(graph, "r", ["t"]) == [("f0", (1.5, 1.0)), ("f0", (2.0, 1.0)), ("f0", (1.0, 1.0))]


def test_plus_grid_metric_on_the_maps_equals_the_one_grid_path_and_names_the_digest() -> None:
    """PROPHE-C+ with ``Metric.GRID`` on ``SearchState.maps`` (the table) decides as with the one grid
    it was given (``grid_distances``): the same cells, the same fields."""
    from prophec_msgs_py.household_tables import default_link_model
    from prophec_msgs_py.search import Method, PlannerConfig, Scenario
    from prophec_planner.decision import SearchState
    from prophec_planner.priors import PriorKind, make_prior
    from prophec_planner.prophec_plus import Metric, PlusRule, ProphecPlusPlanner
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_house(4)
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    link_model = default_link_model()
    config = PlannerConfig(seed=3)
    prior = make_prior(PriorKind.DOMAIN, link_model, config.similarity_scale)
    rule = PlusRule(metric=Metric.GRID)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    state = SearchState(world.observed, world.robot_node, "laptop", frozenset(), 0)
    with_maps = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, rule).decide(
        SearchState(state.graph, state.robot_node, state.target, maps=maps))
    with_grid = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, rule,
                                   grid=house.grid).decide(state)
    assert with_maps.map_digest == maps.digest and with_grid.map_digest is None
    assert with_maps.to_dict() | {"map_digest": None, "planning_time_s": 0} == with_grid.to_dict() | {
        "planning_time_s": 0}


def test_the_paper_rule_on_the_grid_equals_the_plain_formula_and_falls_back_to_the_graph() -> None:
    """PROPHE-C with ``grid_metric``: between points of different anchors, offsets + the table's
    metres (checked against the plain Dijkstra); the same anchor, or no finite grid length: the
    scene-graph metric. Without maps it is PROPHE-C on the scene graph."""
    from prophec_msgs_py.household_tables import default_link_model
    from prophec_msgs_py.search import Method, PlannerConfig, Scenario
    from prophec_planner.decision import SearchState
    from prophec_planner.grid_distances import coarsen
    from prophec_planner.grid_metric import anchored_grid_distance, candidate_anchors
    from prophec_planner.planner import CompletionBuilder, ProphecPlanner
    from prophec_planner.priors import PriorKind, make_prior
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_house(4)
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    state = SearchState(world.observed, world.robot_node, "laptop", maps=maps)
    link_model = default_link_model()
    config = PlannerConfig(seed=3)
    prior = make_prior(PriorKind.DOMAIN, link_model, config.similarity_scale)
    inputs = CompletionBuilder(prior, link_model).build(state, config)
    view = next(v for v in inputs.views if not v.plain)
    anchors = candidate_anchors(maps, state.graph, inputs.candidates, state.robot_node)
    distance = anchored_grid_distance(view, anchors, view.points.pair_distance)
    table = tables_for(maps)
    geodesics = table.floors[None].fields
    free, res = ~coarsen(house.grid.occupied, geodesics.factor), geodesics.resolution_m
    nodes = state.graph.nodes
    stand = [nodes[c].stand_point for c in inputs.candidates] + [nodes[state.robot_node].stand_point]
    anchor_of = list(view.executable) + [len(inputs.candidates)]
    positions = view.points.positions
    robot = view.robot
    from_robot = None
    checked = 0
    for u, v in [(robot, p) for p in range(robot)][:40]:
        graph_metres = float(view.points.pair_distance(np.array([u]), np.array([v]))[0])
        expected = graph_metres
        a, b = anchor_of[u], anchor_of[v]
        if a != b and math.isfinite(graph_metres):
            if from_robot is None:
                start = plain_grid_cell(free, stand[a], res, house.grid.origin)
                from_robot = {} if start is None else plain_dijkstra(free, start, res)
            cb = plain_grid_cell(free, stand[b], res, house.grid.origin)
            g = from_robot.get(cb, math.inf) if cb is not None else math.nan
            if math.isfinite(g):
                expected = g + math.dist(positions[v], positions[view.executable[v]])
                checked += 1
        assert float(distance(np.array([u]), np.array([v]))[0]) == pytest.approx(expected), (u, v)
    assert checked >= 5
    plain = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model).decide(state)
    mapless = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model, grid_metric=True).decide(
        SearchState(state.graph, state.robot_node, state.target))
    assert mapless.to_dict() | {"planning_time_s": 0} == plain.to_dict() | {"planning_time_s": 0, "map_digest": None}
    on_grid = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model, grid_metric=True).decide(state)
    assert on_grid.map_digest == maps.digest
    assert on_grid.best_values != plain.best_values  # the metres changed the rollouts' values


def plain_grid_cell(free: np.ndarray, point: tuple[float, float], res: float,
                    origin: tuple[float, float]) -> tuple[int, int] | None:
    """``plain_cell`` on a grid of any resolution and origin (snap radius SNAP_M)."""
    row, col = math.floor((point[1] - origin[1]) / res), math.floor((point[0] - origin[0]) / res)
    if 0 <= row < free.shape[0] and 0 <= col < free.shape[1] and free[row, col]:
        return (row, col)
    rows, cols = np.nonzero(free)
    gap = np.hypot(origin[0] + (cols + 0.5) * res - point[0], origin[1] + (rows + 0.5) * res - point[1])
    best = int(np.argmin(gap))
    return None if gap[best] > SNAP_M else (int(rows[best]), int(cols[best]))


def test_the_table_worker_fills_the_table_of_the_maps_once_per_graph() -> None:
    """What the planner node's worker computes ahead is what a decision then reads: every stand
    point's field is in the table of the maps' digest, and the same graph is not submitted twice."""
    from prophec_msgs_py.scene_graph import LeafRule
    from prophec_planner.nodes.table_worker import TableWorker
    from prophec_sim.world.generator import generate_house

    house = generate_house(5)
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    graph = house.graph
    worker = TableWorker()
    try:
        worker.prepare(maps, graph, house.rooms()[0], LeafRule.PAPER)
        worker.wait()
        table = tables_for(maps)
        points = stand_points(graph, house.rooms()[0], graph.candidate_leaves(LeafRule.PAPER))
        computed = table.fields_computed
        assert computed == len({table.cell(f, p) for f, p in points} - {None})
        worker.prepare(maps, graph, house.rooms()[0], LeafRule.PAPER)  # the same maps and graph: nothing to add
        worker.wait()
        assert table.add_points(points) == 0 and table.fields_computed == computed
    finally:
        worker.shutdown()


def test_across_floors_the_table_equals_the_simulator_s_routes() -> None:
    """On a 3-floor office (0.05 m plans: fields on the plan's own cells) the table's metres between
    leaves on different floors, and on one floor, equal what the simulator drives and charges
    (``building_navigation.plan_route``: tcod A* per floor plus the stairs/lift costs)."""
    from prophec_msgs_py.scene_graph import LeafRule
    from prophec_sim.world.building_generator import generate_preset
    from prophec_sim.world.building_navigation import plan_route

    house = generate_preset("office36", 0)
    maps = PlannerMaps.from_house(house)
    assert maps is not None and len(maps.grids) == 3 and maps.portals
    graph = house.graph
    by_floor: dict[str | None, list[str]] = {}
    for leaf in graph.candidate_leaves(LeafRule.PAPER):
        by_floor.setdefault(graph.floor_of(leaf), []).append(leaf)
    low, high = by_floor[min(by_floor)], by_floor[max(by_floor)]
    pairs = [(low[0], high[-1]), (low[3], low[-2]), (high[1], low[5])]
    points = [(graph.floor_of(n), graph.node(n).stand_point) for pair in pairs for n in pair]
    metres = GeodesicTable(maps).matrix(points)
    for k, (a, b) in enumerate(pairs):
        route = plan_route(house, a, b)
        assert route.ok
        assert metres[2 * k, 2 * k + 1] == pytest.approx(route.cost_m, rel=1e-6), (a, b)
    assert graph.floor_of(pairs[0][0]) != graph.floor_of(pairs[0][1])


def test_a_revealed_point_behind_a_wall_is_measured_by_a_widening_bounded_search() -> None:
    """A point entered next to a known cell without a field: the first radius (from the straight
    line) misses the way round the wall, the widened one reaches it; the metres equal the plain
    Dijkstra's and the search is not kept as a field (it did not cover the plan)."""
    configure_tables()
    occupied = np.zeros((8, 40), dtype=bool)
    occupied[:7, 20] = True  # a wall with a gap in the last row only
    maps = PlannerMaps({SINGLE_FLOOR: OccupancyGrid(occupied, RES_M)})
    table = GeodesicTable(maps)
    hub, left, right = (None, (1.25, 0.25)), (None, (9.75, 0.25)), (None, (10.75, 0.25))
    table.add_points([hub])
    table.matrix([hub, left])  # a look-up in the hub's field
    assert table.fields_computed == 1
    got = table.matrix([hub, left, right])
    fields = table.floors[SINGLE_FLOOR].fields
    assert table.fields_computed > 2  # the first radius fell short
    assert fields.cached(table.cell(*right)) is None  # bounded searches, not a field
    assert got == pytest.approx(plain_matrix({SINGLE_FLOOR: ~occupied}, [], [hub, left, right]))
    assert got[1, 2] > 3.0  # round the wall, not through it


def test_the_table_worker_computes_the_unseen_space_a_fitted_decision_reads() -> None:
    """With ``unseen`` the worker computes the partition of the graph's known rooms; the decision's
    ``frontier_space`` then runs no search, and gives what it computes without the worker."""
    from prophec_msgs_py.scene_graph import LeafRule
    from prophec_msgs_py.search import Scenario
    from prophec_planner.geodesic_fields import field_grid
    from prophec_planner.nodes.table_worker import TableWorker
    from prophec_planner.unseen_space import forget_spaces, frontier_space, merge_factor
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    configure_tables()
    forget_spaces()
    house = generate_house(6)
    maps = PlannerMaps.from_house(house)
    assert maps is not None and house.grid is not None
    graph = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop").observed
    frontier = [r.id for r in graph.of_class(NodeClass.ROOM) if graph.is_frontier_room(r.id)]
    assert frontier
    worker = TableWorker()
    try:
        worker.prepare(maps, graph, None, LeafRule.PAPER, geodesics=False, unseen=True)
        worker.wait()
    finally:
        worker.shutdown()
    provider = field_grid(house.grid, merge_factor(house.grid))
    searched = provider.runs
    assert searched > 0
    ahead = frontier_space(house.grid, graph, frontier)
    assert provider.runs == searched
    configure_tables()
    forget_spaces()
    alone = frontier_space(house.grid, graph, frontier)
    assert np.array_equal(ahead.space.owner, alone.space.owner)
    assert np.array_equal(ahead.space.distance_m, alone.space.distance_m)
