"""Trajectory sampling, rollout values and the port distance model."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_planner.rollout import (
    GraphMetric,
    PointSet,
    RolloutError,
    best_rollout,
    matrix_distance,
    sample_trajectories,
    sequential_sample,
    step_distances,
    trajectory_values,
)


def test_gumbel_top_k_matches_sequential_sampling_frequencies() -> None:
    belief = np.array([0.4, 0.3, 0.2, 0.1])
    draws = 20000
    fast = sample_trajectories(belief, draws, 2, np.random.default_rng(1))
    slow_rng = np.random.default_rng(2)
    slow = np.array([sequential_sample(belief, 2, slow_rng) for _ in range(4000)])
    for i, j in itertools.permutations(range(4), 2):
        exact = belief[i] * belief[j] / (1 - belief[i])
        fast_freq = np.mean((fast[:, 0] == i) & (fast[:, 1] == j))
        slow_freq = np.mean((slow[:, 0] == i) & (slow[:, 1] == j))
        assert fast_freq == pytest.approx(exact, abs=0.012), (i, j)
        assert slow_freq == pytest.approx(exact, abs=0.025), (i, j)


def test_trajectories_never_repeat_a_leaf_and_skip_zero_belief() -> None:
    belief = np.array([0.5, 0.0, 0.25, 0.25, 0.0])
    sampled = sample_trajectories(belief, 200, 3, np.random.default_rng(0))
    assert sampled.shape == (200, 3)
    assert all(len(set(row)) == 3 for row in sampled.tolist())
    assert not np.isin(sampled, [1, 4]).any()


def test_horizon_longer_than_leaves_gives_every_leaf() -> None:
    sampled = sample_trajectories(np.array([0.7, 0.3]), 10, 5, np.random.default_rng(0))
    assert sampled.shape == (10, 2)
    assert all(sorted(row) == [0, 1] for row in sampled.tolist())


@pytest.mark.parametrize("belief", [np.array([]), np.array([0.0, 0.0]), np.array([0.5, np.nan]), np.array([-0.1, 1.1])])
def test_bad_beliefs_are_rejected(belief: np.ndarray) -> None:
    with pytest.raises(RolloutError):
        sample_trajectories(belief, 5, 2, np.random.default_rng(0))


def test_trajectory_value_by_hand() -> None:
    belief = np.array([0.5, 0.3, 0.2])
    trajectory = np.array([[1, 0, 2]])
    distances = np.array([[2.0, 1.0, 4.0]])
    # b1 = 0.3; b2 = 0.5 / (1 - 0.3); b3 = 0.2 / (1 - 0.8) = 1.0; eta = 0.1
    expected = (0.3 - 0.2) + (0.5 / 0.7 - 0.1) + (1.0 - 0.4)
    assert trajectory_values(trajectory, belief, distances, 0.1)[0] == pytest.approx(expected)


def test_best_rollout_on_three_leaves_by_hand() -> None:
    # Points 0, 1, 2 are leaves, 3 is the robot. Leaf 0 is likely but far; 1 and 2 are close.
    belief = np.array([0.5, 0.3, 0.2])
    d = np.array(
        [
            [0.0, 9.0, 9.5, 10.0],
            [9.0, 0.0, 1.0, 1.0],
            [9.5, 1.0, 0.0, 1.5],
            [10.0, 1.0, 1.5, 0.0],
        ]
    )
    eta = 0.1
    by_hand = {
        # order: (value terms written out), robot -> a -> b -> c
        (0, 1, 2): (0.5 - 1.0) + (0.3 / 0.5 - 0.9) + (1.0 - 0.1),
        (0, 2, 1): (0.5 - 1.0) + (0.2 / 0.5 - 0.95) + (1.0 - 0.1),
        (1, 0, 2): (0.3 - 0.1) + (0.5 / 0.7 - 0.9) + (1.0 - 0.95),
        (1, 2, 0): (0.3 - 0.1) + (0.2 / 0.7 - 0.1) + (1.0 - 0.95),
        (2, 0, 1): (0.2 - 0.15) + (0.5 / 0.8 - 0.95) + (1.0 - 0.9),
        (2, 1, 0): (0.2 - 0.15) + (0.3 / 0.8 - 0.1) + (1.0 - 0.9),
    }
    best_order = max(by_hand, key=by_hand.__getitem__)
    assert best_order == (1, 2, 0)
    result = best_rollout(
        belief, 3, matrix_distance(d), trajectories=200, horizon=3, eta_per_m=eta, rng=np.random.default_rng(7)
    )
    assert tuple(result.trajectory.tolist()) == best_order
    assert result.first_action == 1
    assert result.value == pytest.approx(by_hand[best_order])
    # Every permutation is scored like the hand computation.
    orders = np.array(list(by_hand))
    values = trajectory_values(orders, belief, step_distances(orders, 3, matrix_distance(d)), eta)
    assert values == pytest.approx([by_hand[tuple(o)] for o in orders.tolist()])


def test_unreachable_steps_rank_last() -> None:
    belief = np.array([0.9, 0.1])
    d = np.array([[0.0, np.inf, np.inf], [np.inf, 0.0, 1.0], [np.inf, 1.0, 0.0]])
    result = best_rollout(
        belief, 2, matrix_distance(d), trajectories=20, horizon=1, eta_per_m=0.1, rng=np.random.default_rng(0)
    )
    assert result.first_action == 1


# -- distances ------------------------------------------------------------------------------------


def _house(clique: bool = True) -> SceneGraph:
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("a", NodeClass.ROOM, "kitchen", (0.0, 0.0)),
        Node("b", NodeClass.ROOM, "bedroom", (5.0, 0.0)),
        Node("c", NodeClass.ROOM, "bathroom", (5.0, 5.0)),
        Node("a1", NodeClass.FURNITURE, "fridge", (1.0, 1.0)),
        Node("a2", NodeClass.FURNITURE, "table", (-1.0, 2.0)),
        Node("a3", NodeClass.FURNITURE, "chair", (0.0, -2.0)),
        Node("b1", NodeClass.FURNITURE, "bed", (6.0, -1.0)),
        Node("o1", NodeClass.OBJECT, "plate", (1.2, 1.1)),
    ]
    edges = [Edge("house", r, Relation.CONTAINS) for r in "abc"]
    edges += [Edge("a", "b", Relation.ADJACENT), Edge("b", "c", Relation.ADJACENT)]
    edges += [Edge("a", f, Relation.CONTAINS) for f in ("a1", "a2", "a3")] + [Edge("b", "b1", Relation.CONTAINS)]
    edges += [Edge("a1", "a2", Relation.NEAR), Edge("a2", "a3", Relation.NEAR)]
    if clique:
        edges.append(Edge("a1", "a3", Relation.NEAR))
    edges.append(Edge("a1", "o1", Relation.CONTAINS))
    return SceneGraph(nodes, edges)


def _all_pairs(metric: GraphMetric) -> np.ndarray:
    n = len(metric.ids)
    points = PointSet(
        port=metric.port,
        offset=metric.offset,
        group=metric.group,
        slot=np.full(n, -1),
        positions=metric.positions,
        port_distance=metric.port_distance,
        slot_shared=np.zeros((1, 1)),
    )
    u, v = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return points.pair_distance(u.ravel(), v.ravel()).reshape(n, n)


@pytest.mark.parametrize("clique", [True, False])
def test_graph_metric_equals_dijkstra(clique: bool) -> None:
    graph = _house(clique)
    metric = GraphMetric.from_graph(graph)
    assert metric.hierarchical is clique
    ids, reference = graph.distance_matrix()
    assert metric.ids == ids
    # Search points are containers (the robot stands at one, leaves are ones): compare those.
    containers = [i for i, nid in enumerate(ids) if graph.node(nid).is_container]
    mine = _all_pairs(metric)[np.ix_(containers, containers)]
    reference = reference[np.ix_(containers, containers)]
    finite = np.isfinite(reference)
    np.testing.assert_array_equal(np.isfinite(mine), finite)
    np.testing.assert_allclose(mine[finite], reference[finite], atol=1e-5)


def test_graph_metric_falls_back_for_furniture_linked_across_rooms() -> None:
    graph = _house().with_changes(edges=[Edge("a1", "b1", Relation.NEAR)])
    metric = GraphMetric.from_graph(graph)
    assert not metric.hierarchical
    ids, reference = graph.distance_matrix()
    np.testing.assert_allclose(_all_pairs(metric), reference, atol=1e-9)


def test_single_room_distances_are_straight_lines() -> None:
    graph = _house()
    metric = GraphMetric.from_graph(graph)
    i, j = metric.index["a2"], metric.index["a3"]
    assert _all_pairs(metric)[i, j] == pytest.approx(math.dist((-1.0, 2.0), (0.0, -2.0)))


def _two_floor_building() -> SceneGraph:
    """The house above on the ground floor, and a first floor (d above a, e beside it) joined to it
    by stairs a -- d and a lift b -- e."""
    base = _house()
    nodes = [Node(n.id, n.node_class, n.label, n.position) for n in base if n.id != "house"]
    nodes += [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("f0", NodeClass.FLOOR, "ground_floor", (0.0, 0.0)),
        Node("f1", NodeClass.FLOOR, "first_floor", (0.0, 0.0)),
        Node("d", NodeClass.ROOM, "stair_hall", (0.0, 0.0)),
        Node("e", NodeClass.ROOM, "bedroom", (5.0, 0.5)),
        Node("e1", NodeClass.FURNITURE, "bed", (6.0, 2.0)),
    ]
    edges = [e for e in base.edges if e.source != "house"]
    edges += [Edge("house", "f0", Relation.CONTAINS), Edge("house", "f1", Relation.CONTAINS)]
    edges += [Edge("f0", r, Relation.CONTAINS) for r in "abc"] + [Edge("f1", r, Relation.CONTAINS) for r in "de"]
    edges += [Edge("d", "e", Relation.ADJACENT), Edge("e", "e1", Relation.CONTAINS)]
    edges += [Edge("a", "d", Relation.STAIRS), Edge("b", "e", Relation.LIFT)]
    return SceneGraph(nodes, edges)


def test_graph_metric_equals_dijkstra_across_floors() -> None:
    """The room-graph metric carries the stairs and lift costs exactly as the scene graph does."""
    graph = _two_floor_building()
    metric = GraphMetric.from_graph(graph)
    assert metric.hierarchical
    ids, reference = graph.distance_matrix()
    containers = [i for i, nid in enumerate(ids) if graph.node(nid).is_container]
    mine = _all_pairs(metric)[np.ix_(containers, containers)]
    np.testing.assert_allclose(mine, reference[np.ix_(containers, containers)], atol=1e-5)
    assert np.isfinite(mine).all()
