"""PROPHE-C+'s grid metric: the scipy geodesics against a plain Dijkstra over cells (the slow
readable twin), the per-completion metric against a plain formula, and a decision that the grid
changes where a wall makes a near leaf far."""

from __future__ import annotations

import heapq
import logging
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.decision import SearchState
from prophec_planner.grid_distances import GridGeodesics, coarsen, geodesics_for, grid_edges
from prophec_planner.planner import CompletionBuilder
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.prophec_plus import Metric, PlusRule, ProphecPlusPlanner, anchor_geodesics, grid_metric

RES_M = 0.5  # coarse enough not to be merged (>= MIN_CELL_M)
SNAP_M = 0.5


def plain_dijkstra(free: np.ndarray, start: tuple[int, int], res: float) -> dict[tuple[int, int], float]:
    """Every reachable cell's octile metres from ``start``: heapq Dijkstra, 8 moves, a diagonal
    step only with both orthogonal neighbours free."""
    height, width = free.shape
    best = {start: 0.0}
    queue = [(0.0, start)]
    while queue:
        d, (r, c) = heapq.heappop(queue)
        if d > best[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < height and 0 <= nc < width) or not free[nr, nc]:
                    continue
                if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                    continue
                step = math.sqrt(2.0) if dr and dc else 1.0
                nd = d + step * res
                if nd < best.get((nr, nc), math.inf):
                    best[(nr, nc)] = nd
                    heapq.heappush(queue, (nd, (nr, nc)))
    return best


def plain_cell(free: np.ndarray, point: tuple[float, float], res: float) -> tuple[int, int] | None:
    """The free cell whose centre is nearest ``point`` (the point's own cell if free), within SNAP_M."""
    row, col = math.floor(point[1] / res), math.floor(point[0] / res)
    if 0 <= row < free.shape[0] and 0 <= col < free.shape[1] and free[row, col]:
        return (row, col)
    found = [(math.hypot((c + 0.5) * res - point[0], (r + 0.5) * res - point[1]), r, c)
             for r in range(free.shape[0]) for c in range(free.shape[1]) if free[r, c]]
    if not found or min(found)[0] > SNAP_M:
        return None
    return min(found)[1:]


def plain_geodesic(free: np.ndarray, a: tuple[float, float], b: tuple[float, float], res: float) -> float:
    ca, cb = plain_cell(free, a, res), plain_cell(free, b, res)
    if ca is None or cb is None:
        return math.nan
    return plain_dijkstra(free, ca, res).get(cb, math.inf)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), height=st.integers(2, 9), width=st.integers(2, 9),
       wall_share=st.floats(0.0, 0.6))
def test_grid_geodesics_equal_a_plain_dijkstra(seed: int, height: int, width: int, wall_share: float) -> None:
    rng = np.random.default_rng(seed)
    occupied = rng.random((height, width)) < wall_share
    geodesics = GridGeodesics(OccupancyGrid(occupied, RES_M))
    points = [tuple(p) for p in rng.uniform(-0.3, [width * RES_M + 0.3, height * RES_M + 0.3], (5, 2))]
    matrix = geodesics.matrix(points)
    for i, a in enumerate(points):
        for j, b in enumerate(points):
            assert matrix[i, j] == pytest.approx(plain_geodesic(~occupied, a, b, RES_M), nan_ok=True)


def two_rooms_grid() -> OccupancyGrid:
    """10 m x 5 m at 0.5 m: a wall at x = 2.0 .. 2.5 m from y = 0 to 4 m, a doorway above it."""
    occupied = np.zeros((10, 20), dtype=bool)
    occupied[:8, 4] = True
    return OccupancyGrid(occupied, RES_M)


def test_a_wall_makes_the_way_round_through_the_doorway() -> None:
    grid = two_rooms_grid()
    (d,) = GridGeodesics(grid).matrix([(1.25, 0.75), (3.25, 0.75)])[0, 1:]
    assert d == pytest.approx(plain_geodesic(~grid.occupied, (1.25, 0.75), (3.25, 0.75), RES_M))
    assert d > 2 * 3.5  # up to the doorway at y = 4 and down again, not the 2 m straight line


def test_merged_cells_are_free_only_when_all_their_cells_are() -> None:
    occupied = np.zeros((4, 5), dtype=bool)
    occupied[0, 1] = True
    merged = coarsen(occupied, 2)
    assert merged.tolist() == [[True, False], [False, False]]  # the odd last column is dropped


def two_rooms_graph() -> SceneGraph:
    """Robot room r (left), its desk 3.5 m up; room b behind the wall, its bed 2 m away in a
    straight line but about 8 m round through the doorway."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (5.0, 2.5)),
        Node("r", NodeClass.ROOM, "kitchen", (1.25, 0.75), explored=True, doorways=((2.25, 4.5),)),
        Node("b", NodeClass.ROOM, "bedroom", (6.0, 2.5), explored=True, doorways=((2.25, 4.5),)),
        Node("desk", NodeClass.FURNITURE, "desk", (1.25, 4.25)),
        Node("bed", NodeClass.FURNITURE, "bed", (3.25, 0.75)),
    ]
    edges = [Edge("house", "r", Relation.CONTAINS), Edge("house", "b", Relation.CONTAINS),
             Edge("r", "b", Relation.ADJACENT), Edge("r", "desk", Relation.CONTAINS), Edge("b", "bed", Relation.CONTAINS)]
    return SceneGraph(nodes, edges)


class LabelPrior:
    """Logit by the leaf's own label (0 when not listed)."""

    kind = "fake"

    def __init__(self, table: dict[str, float]) -> None:
        self.table = table

    def logits(self, graph: SceneGraph, leaves: tuple[str, ...], target: str) -> np.ndarray:
        return np.array([self.table.get(graph.node(leaf).label, 0.0) for leaf in leaves])


def test_grid_metres_send_the_robot_to_the_leaf_it_reaches_first(caplog: pytest.LogCaptureFixture) -> None:
    """Equal beliefs: in straight lines the bed (2 m) comes first; on the grid (~8 m round the wall)
    the desk (3.5 m). Without a grid the grid rule falls back to straight lines and says so."""
    prior = LabelPrior({"desk": 0.0, "bed": 0.0})
    config = PlannerConfig(seed=1)
    state = SearchState(two_rooms_graph(), "r", "laptop")
    link_model = default_link_model()
    grid_rule = PlusRule(metric=Metric.GRID)
    straight = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model).decide(state)
    on_grid = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, grid_rule,
                                 grid=two_rooms_grid()).decide(state)
    assert (straight.leaf, on_grid.leaf) == ("bed", "desk")
    with caplog.at_level(logging.INFO, logger="prophec_planner.prophec_plus"):
        fallback = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, grid_rule).decide(state)
    assert fallback.same_choice(straight)
    assert "without an occupancy grid" in caplog.text


def test_the_grid_metric_of_a_completion_equals_the_plain_formula() -> None:
    """On a generated house, partially observed (hallucinated nodes hang off frontier rooms): every
    pair of points = straight line with the same anchor, else offsets + plain Dijkstra between the
    anchors' stand points (straight where that is not finite)."""
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_house(4)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    state = SearchState(world.observed, world.robot_node, "laptop")
    config = PlannerConfig(seed=3)
    link_model = default_link_model()
    inputs = CompletionBuilder(make_prior(PriorKind.DOMAIN, link_model, config.similarity_scale), link_model).build(
        state, config)
    view = next(v for v in inputs.views if not v.plain)
    grid = house.grid
    geodesics = geodesics_for(grid)
    assert geodesics_for(grid) is geodesics  # once per grid
    anchors = anchor_geodesics(geodesics, state.graph, inputs.candidates, state.robot_node)
    distance = grid_metric(view, anchors)
    count = len(inputs.candidates)
    nodes = state.graph.nodes
    stand = [nodes[c].stand_point for c in inputs.candidates] + [nodes[state.robot_node].stand_point]
    free = ~coarsen(grid.occupied, geodesics.factor)
    res = geodesics.resolution_m
    positions = view.points.positions
    anchor_of = list(view.executable) + [count]
    anchor_point = list(view.executable) + [view.robot]
    rng = np.random.default_rng(0)
    sources = [view.robot, view.robot - 1, *rng.integers(0, view.robot, 2).tolist()]  # few plain fields
    pairs = np.column_stack([rng.choice(sources, 40), rng.integers(0, view.robot + 1, 40)])
    pairs[0] = (view.robot, view.robot - 1)  # the robot and a hallucinated node
    fields: dict[int, dict[tuple[int, int], float]] = {}
    longer = 0  # pairs where the grid is longer than the straight line (walls in the way)
    for u, v in pairs.tolist():
        line = math.dist(positions[u], positions[v])
        expected = line
        if anchor_of[u] != anchor_of[v]:
            a, b = anchor_of[u], anchor_of[v]  # fields from u's side only (few sources)
            ca, cb = plain_cell(free, stand[a], res), plain_cell(free, stand[b], res)
            if ca is not None and cb is not None:
                if a not in fields:
                    fields[a] = plain_dijkstra(free, ca, res)
                g = fields[a].get(cb, math.inf)
                if math.isfinite(g):
                    expected = (math.dist(positions[u], positions[anchor_point[u]]) + g
                                + math.dist(positions[v], positions[anchor_point[v]]))
        got = float(distance(np.array([u]), np.array([v]))[0])
        assert got == pytest.approx(expected), (u, v)
        longer += expected > line + RES_M
    assert longer >= 5
    assert view.executable[-1] < count  # the last point is hallucinated, executed through its anchor


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), height=st.integers(1, 9), width=st.integers(1, 9), wall_share=st.floats(0.0, 0.6))
def test_the_compressed_move_graph_is_the_plain_edge_list_both_ways(seed: int, height: int, width: int,
                                                                    wall_share: float) -> None:
    """``move_graph`` (built straight into compressed rows) holds exactly ``grid_edges``' moves, in
    both directions, at their metres."""
    from scipy.sparse import coo_matrix

    from prophec_planner.geodesic_fields import move_graph

    free = np.random.default_rng(seed).random((height, width)) >= wall_share
    rows, cols, costs = grid_edges(free)
    size = free.size
    both_ways = (np.concatenate([rows, cols]), np.concatenate([cols, rows]))
    plain = coo_matrix((np.concatenate([costs, costs]) * RES_M, both_ways), shape=(size, size)).tocsr()
    plain.sort_indices()
    fast = move_graph(free, RES_M)
    assert np.array_equal(fast.indptr, plain.indptr) and np.array_equal(fast.indices, plain.indices)
    assert np.allclose(fast.data, plain.data, rtol=0, atol=0)
