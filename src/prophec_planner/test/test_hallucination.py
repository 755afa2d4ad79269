"""Hallucinated completions: caps, anchors, determinism, and exact distances of the overlay."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import PlannerConfig
from prophec_planner.hallucination import (
    FURNITURE_RADIUS_M,
    ROOM_OFFSET_M,
    Completion,
    HallucinationError,
    HallucinationTables,
    hallucinate,
)
from prophec_planner.completion_graph import hallucinated_ids, to_scene_graph
from prophec_planner.rollout import GraphMetric, PointSet


def link_model(room_count: dict[str, float] | None = None, furniture_count: str = "3") -> LinkModel:
    return LinkModel(
        room_count=room_count or {"3": 0.1, "5": 0.3, "8": 0.6},
        room_type={"kitchen": 0.4, "bedroom": 0.6},
        room_adjacency={"kitchen": {"bedroom": 1.0}, "bedroom": {"kitchen": 0.5, "bedroom": 0.5}},
        furniture_count={"kitchen": {furniture_count: 1.0}, "bedroom": {"1": 0.5, furniture_count: 0.5}},
        furniture_given_room={"kitchen": {"fridge": 0.7, "table": 0.3}, "bedroom": {"bed": 0.6, "desk": 0.4}},
        object_given_furniture={"fridge": {"milk": 1.0}, "table": {"plate": 1.0}, "bed": {"pillow": 1.0}, "desk": {"laptop": 1.0}},
        object_given_room={"kitchen": {"milk": 0.5, "plate": 0.5}, "bedroom": {"pillow": 0.5, "laptop": 0.5}},
        direct_in_room={},
    ).validate()


def observed() -> tuple[SceneGraph, list[str]]:
    """A kitchen (explored, two furniture pieces) with two unexplored neighbours (the frontier)."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("k", NodeClass.ROOM, "kitchen", (0.0, 0.0), explored=True, doorways=((2.0, 0.0), (0.0, -2.0))),
        Node("fridge", NodeClass.FURNITURE, "fridge", (1.0, 1.0)),
        Node("table", NodeClass.FURNITURE, "table", (-1.0, 1.0)),
        Node("b0", NodeClass.ROOM, "bedroom", (6.0, 0.0)),
        Node("b1", NodeClass.ROOM, "bedroom", (0.0, -6.0)),
    ]
    edges = [Edge("house", r, Relation.CONTAINS) for r in ("k", "b0", "b1")]
    edges += [Edge("k", "fridge", Relation.CONTAINS), Edge("k", "table", Relation.CONTAINS)]
    edges += [Edge("fridge", "table", Relation.NEAR), Edge("k", "b0", Relation.ADJACENT), Edge("k", "b1", Relation.ADJACENT)]
    return SceneGraph(nodes, edges), ["b0", "b1"]


def sample(seed: int, config: PlannerConfig = PlannerConfig(), model: LinkModel | None = None,
           known_rooms: int = 3) -> tuple[Completion, HallucinationTables, SceneGraph, list[str]]:
    graph, frontier = observed()
    tables = HallucinationTables(model or link_model())
    rows = np.array([tables.row(graph.node(f).label) for f in frontier])
    positions = np.array([graph.node(f).position for f in frontier])
    completion = hallucinate(tables, rows, positions, known_rooms, config, np.random.default_rng(seed))
    return completion, tables, graph, frontier


@pytest.mark.parametrize("max_rooms", [3, 4, 6, 10])
def test_room_count_never_exceeds_max_rooms(max_rooms: int) -> None:
    extras = set()
    for seed in range(40):
        completion, *_ = sample(seed, PlannerConfig(max_rooms=max_rooms))
        assert 3 + completion.extra_rooms <= max_rooms
        extras.add(completion.extra_rooms)
    if max_rooms >= 8:  # the link model's 8-room houses appear once the cap allows them
        assert 5 in extras
    if max_rooms == 3:
        assert extras == {0}


def test_furniture_is_capped_per_room() -> None:
    config = PlannerConfig(max_furniture_per_room=2)
    for seed in range(30):
        completion, *_ = sample(seed, config, link_model(furniture_count="9"))
        assert completion.furniture_per_slot().max(initial=0) <= 2
    completion, *_ = sample(0, PlannerConfig(max_furniture_per_room=0))
    assert completion.furniture_per_slot().sum() == 0


def test_nodes_hang_only_off_frontier_rooms_and_sit_near_them() -> None:
    for seed in range(30):
        completion, tables, graph, frontier = sample(seed)
        assert set(completion.anchor.tolist()) <= {0, 1}
        slot_positions = np.vstack([[graph.node(f).position for f in frontier], completion.positions[completion.is_room]])
        furniture = ~completion.is_room
        gap = np.hypot(*(completion.positions[furniture] - slot_positions[completion.slot[furniture]]).T)
        assert np.all(gap <= FURNITURE_RADIUS_M + 1e-9)
        rooms = np.flatnonzero(completion.is_room)
        for i in rooms:
            parent = completion.slot_parent[completion.slot[i]]
            assert math.dist(completion.positions[i], slot_positions[parent]) == pytest.approx(ROOM_OFFSET_M)
        # Types come from the link model's support for the room type.
        for i in np.flatnonzero(furniture):
            room = tables.room_labels[completion.room_row[i]]
            assert tables.furniture_labels[completion.furniture_col[i]] in tables.link_model.furniture_given_room[room]


def test_no_frontier_no_hallucination() -> None:
    tables = HallucinationTables(link_model())
    completion = hallucinate(tables, np.zeros(0, int), np.zeros((0, 2)), 2, PlannerConfig(), np.random.default_rng(0))
    assert completion.size == 0 and completion.extra_rooms == 0


def test_same_stream_same_completion() -> None:
    a, *_ = sample(5)
    b, *_ = sample(5)
    for name in ("is_room", "room_row", "furniture_col", "anchor", "offset", "slot", "positions", "slot_shared"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert any(not np.array_equal(a.positions, sample(s)[0].positions) for s in range(6, 9))


def test_unknown_room_type_gets_no_furniture() -> None:
    tables = HallucinationTables(link_model(room_count={"2": 1.0}))
    row = tables.row("sauna")
    assert tables.room_labels[row] == "sauna"
    completion = hallucinate(tables, np.array([row]), np.zeros((1, 2)), 2, PlannerConfig(), np.random.default_rng(0))
    assert completion.size == 0


def test_bad_input_is_named() -> None:
    tables = HallucinationTables(link_model())
    with pytest.raises(HallucinationError, match="positions"):
        hallucinate(tables, np.array([0, 1]), np.zeros((1, 2)), 3, PlannerConfig(), np.random.default_rng(0))
    with pytest.raises(HallucinationError, match="known_rooms"):
        hallucinate(tables, np.array([0, 1]), np.zeros((2, 2)), 1, PlannerConfig(), np.random.default_rng(0))


@pytest.mark.parametrize("seed", range(12))
def test_overlay_distances_equal_dijkstra_on_the_completed_graph(seed: int) -> None:
    """The offset arithmetic is exact for the tree-attached additions (checked against a SceneGraph)."""
    completion, tables, graph, frontier = sample(seed, PlannerConfig(max_rooms=8))
    full = to_scene_graph(graph, frontier, completion, tables)
    metric = GraphMetric.from_graph(graph)
    known = [metric.index[n] for n in ("fridge", "table", "b0", "b1", "k")]
    frontier_slot = {"b0": 0, "b1": 1}
    anchors = np.array([metric.index[f] for f in frontier])[completion.anchor]
    points = PointSet(
        port=np.concatenate([metric.port[known], metric.port[anchors]]),
        offset=np.concatenate([metric.offset[known], completion.offset]),
        group=np.concatenate([metric.group[known], np.where(completion.is_room, -1, metric.group_count + completion.slot)]),
        slot=np.concatenate([[frontier_slot.get(metric.ids[i], -1) for i in known], completion.slot]),
        positions=np.vstack([metric.positions[known], completion.positions]),
        port_distance=metric.port_distance,
        slot_shared=completion.slot_shared,
    )
    names = [metric.ids[i] for i in known] + hallucinated_ids(completion)
    n = len(names)
    u, v = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    mine = points.pair_distance(u.ravel(), v.ravel()).reshape(n, n)
    ids, reference = full.distance_matrix()
    order = [ids.index(name) for name in names]
    np.testing.assert_allclose(mine, reference[np.ix_(order, order)], atol=1e-5)
