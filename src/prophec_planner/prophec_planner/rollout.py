"""Trajectory sampling, rollout values and the distance model PROPHE-C scores trajectories with.

Three pieces, each usable (and tested) on its own:

- ``sample_trajectories``: m trajectories of n distinct leaves drawn from a belief, all at once.
  Sequential sampling without replacement (draw a leaf, remove it, renormalise, draw again) is
  exactly the Gumbel-top-k trick: sort the keys ``log b(a) + G(a)`` (G standard Gumbel) and take the
  first n. With ``G = -log E`` (E standard exponential) the order of ``log b - log E`` is the order of
  ``b / E``, so the keys need no logarithm at all. ``sequential_sample`` is the slow reference.
- ``trajectory_values``: value = sum_k [ b_k(a_k) - eta * d(a_{k-1}, a_k) ], where b_k is the belief
  renormalised after removing the leaves visited earlier in the same trajectory
  (b_k(a) = b(a) / (1 - sum of b over earlier steps)) and a_0 is the robot's node.
- ``GraphMetric`` / ``PointSet``: shortest-path distances over a scene graph without an all-pairs
  matrix. Every point (a leaf, the robot, a hallucinated node) is described by a *port* (a room, or in
  the general case any node), its distance to that port (*offset*), a furniture *group* (the room
  whose furniture clique it belongs to) and a hallucination *slot*. The distance of two points is
  ``offset_u + D_port[port_u, port_v] + offset_v`` with two exact corrections (same-room furniture,
  points in the same hallucinated room tree), see ``PointSet.pair_distance``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from prophec_msgs_py.scene_graph import TRANSITION_COST_M, TRANSITION_RELATIONS, NodeClass, Relation, SceneGraph

#: Smallest remaining belief mass used as a renormalisation denominator (avoids 0/0 when a
#: trajectory has already collected almost all mass); dimensionless.
MIN_REMAINING_MASS = 1e-12

DistanceFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class RolloutError(ValueError):
    """Bad input to the sampler or the rollout (empty belief, bad shapes, negative sizes)."""


# -- sampling -------------------------------------------------------------------------------------


def sample_trajectories(belief: np.ndarray, count: int, horizon: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` trajectories of up to ``horizon`` distinct leaf indices, as a (count, k) int array.

    Row i is a draw of sequential sampling without replacement from ``belief`` (Gumbel-top-k; see
    the module doc). k = min(horizon, number of leaves with positive belief): when the horizon is
    longer than the leaves available, trajectories visit every (possible) leaf.
    """
    belief = np.asarray(belief, dtype=float)
    if belief.ndim != 1 or belief.size == 0:
        raise RolloutError(f"belief must be a non-empty 1-D array, got shape {belief.shape}")
    if count < 1 or horizon < 1:
        raise RolloutError(f"count ({count}) and horizon ({horizon}) must be >= 1")
    if not math.isfinite(belief.sum()) or belief.min() < 0:
        raise RolloutError("belief must be finite and non-negative")
    positive = int(np.count_nonzero(belief))
    if positive == 0:
        raise RolloutError("belief has no positive entry")
    return top_k_trajectories(belief, rng.standard_exponential(size=(count, belief.size)), horizon)


def top_k_trajectories(belief: np.ndarray, noise: np.ndarray, horizon: int) -> np.ndarray:
    """The trajectories ``sample_trajectories`` draws, from given noise: row i orders the leaves by
    ``belief / noise[i]`` (``noise``: (count, leaves) standard exponentials) and keeps the first
    min(horizon, positive leaves). Split out so two planners can consume the same draws."""
    belief = np.asarray(belief, dtype=float)
    noise = np.asarray(noise, dtype=float)
    if noise.ndim != 2 or noise.shape[1] != belief.size or noise.shape[0] < 1:
        raise RolloutError(f"noise of shape {noise.shape} does not fit {belief.size} leaves")
    if horizon < 1:
        raise RolloutError(f"horizon ({horizon}) must be >= 1")
    positive = int(np.count_nonzero(belief))
    if positive == 0:
        raise RolloutError("belief has no positive entry")
    k = min(horizon, positive)
    leaves = belief.size
    count = noise.shape[0]
    # keys = b / E orders like log b + Gumbel; zero-belief leaves get key 0 and are never in the top k.
    keys = belief / noise
    rows = np.arange(count)[:, None]
    top = np.argpartition(keys, leaves - k, axis=1)[:, leaves - k :] if k < leaves else np.broadcast_to(np.arange(leaves), (count, leaves))
    order = np.argsort(keys[rows, top], axis=1)[:, ::-1]  # keys are continuous: no ties in the top k
    return top[rows, order]


def sequential_sample(belief: np.ndarray, horizon: int, rng: np.random.Generator) -> np.ndarray:
    """Reference sampler: draw, remove, renormalise, repeat (one trajectory). Slow; for tests."""
    weights = np.asarray(belief, dtype=float).copy()
    chosen: list[int] = []
    for _ in range(min(horizon, int(np.count_nonzero(weights)))):
        index = int(rng.choice(weights.size, p=weights / weights.sum()))
        chosen.append(index)
        weights[index] = 0.0
    return np.array(chosen, dtype=int)


# -- values ---------------------------------------------------------------------------------------


def step_distances(trajectories: np.ndarray, start: int, distance: DistanceFn) -> np.ndarray:
    """d(a_{k-1}, a_k) for every step of every trajectory, with a_0 = ``start``; shape like input."""
    previous = np.empty_like(trajectories)
    previous[:, 0] = start
    previous[:, 1:] = trajectories[:, :-1]
    return distance(previous.ravel(), trajectories.ravel()).reshape(trajectories.shape)


def matrix_distance(matrix: np.ndarray) -> DistanceFn:
    """A ``DistanceFn`` reading a dense distance matrix (tests, small graphs)."""
    return lambda u, v: matrix[u, v]


def trajectory_values(
    trajectories: np.ndarray, belief: np.ndarray, distances: np.ndarray, eta_per_m: float
) -> np.ndarray:
    """Value of each trajectory: sum_k [ b_k(a_k) - eta * d_k ] with renormalised beliefs b_k."""
    mass = belief[trajectories]
    earlier = np.zeros_like(mass)
    np.cumsum(mass[:, :-1], axis=1, out=earlier[:, 1:])
    remaining = np.maximum(1.0 - earlier, MIN_REMAINING_MASS)
    with np.errstate(invalid="ignore"):
        steps = mass / remaining - eta_per_m * distances
    return steps.sum(axis=1)


def rollout_values(
    trajectories: np.ndarray, belief: np.ndarray, start: int, distance: DistanceFn, eta_per_m: float
) -> np.ndarray:
    """``trajectory_values`` from the robot's point ``start``, NaN (cannot occur, but be safe) as -inf."""
    values = trajectory_values(trajectories, belief, step_distances(trajectories, start, distance), eta_per_m)
    return np.where(np.isnan(values), -np.inf, values)


@dataclass(frozen=True)
class RolloutResult:
    """The best sampled trajectory of one belief."""

    trajectory: np.ndarray  # leaf indices, first action first
    value: float

    @property
    def first_action(self) -> int:
        return int(self.trajectory[0])


def best_rollout(
    belief: np.ndarray,
    start: int,
    distance: DistanceFn,
    *,
    trajectories: int,
    horizon: int,
    eta_per_m: float,
    rng: np.random.Generator,
) -> RolloutResult:
    """Sample trajectories, score them, keep the best (the first one among equal values).

    Unreachable steps (infinite distance) give a value of -inf; NaN values (inf - inf cannot occur,
    but be safe) rank below everything.
    """
    sampled = sample_trajectories(belief, trajectories, horizon, rng)
    values = rollout_values(sampled, belief, start, distance, eta_per_m)
    best = int(np.argmax(values))
    return RolloutResult(trajectory=sampled[best].copy(), value=float(values[best]))


# -- distances ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GraphMetric:
    """Port description of every node of one observed graph (computed once per graph structure).

    *Hierarchical* mode (the usual case: furniture touches only its own room and the other furniture
    of that room, and each room's furniture forms a ``near`` clique, as in the data set and the
    world): ports are the non-furniture, non-object nodes, ``port_distance`` is Dijkstra over the
    room graph, a furniture piece's offset is its straight-line distance to its room, and two
    furniture pieces of one room are at their straight-line distance. This is exact between
    containers (the only points a search moves between): with Euclidean edge weights a direct edge
    is a shortest path, any path leaving a room's furniture passes the room node, and objects are
    dead ends. (An object gets its parent chain as offset: exact to points outside its room only.) Otherwise (*general* mode) every node is its own port and
    ``port_distance`` is ``SceneGraph.distance_matrix()``.
    """

    ids: tuple[str, ...]
    index: dict[str, int]
    positions: np.ndarray  # (N, 2) metres
    port: np.ndarray  # (N,) int, row of port_distance
    offset: np.ndarray  # (N,) metres from the node to its port
    group: np.ndarray  # (N,) int furniture group (room) for furniture, -1 otherwise
    port_distance: np.ndarray  # (P, P) metres
    hierarchical: bool

    @property
    def group_count(self) -> int:
        return int(self.group.max()) + 1 if self.group.size else 0

    @classmethod
    def from_graph(cls, graph: SceneGraph) -> GraphMetric:
        ids = tuple(graph.nodes)
        index = {nid: i for i, nid in enumerate(ids)}
        nodes = graph.nodes
        positions = np.array([nodes[nid].position for nid in ids], dtype=float).reshape(-1, 2)
        metric = _hierarchical_metric(graph, ids, index, positions)
        if metric is not None:
            return metric
        _, matrix = graph.distance_matrix()
        n = len(ids)
        return cls(
            ids=ids,
            index=index,
            positions=positions,
            port=np.arange(n),
            offset=np.zeros(n),
            group=np.full(n, -1),
            port_distance=matrix,
            hierarchical=False,
        )


def _hierarchical_metric(
    graph: SceneGraph, ids: tuple[str, ...], index: dict[str, int], positions: np.ndarray
) -> GraphMetric | None:
    """The port description in hierarchical mode, or None when the graph does not qualify."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    nodes = graph.nodes
    node_class = [nodes[nid].node_class for nid in ids]
    parent: dict[str, str] = {}
    near: list[tuple[str, str]] = []
    rows: list[int] = []
    cols: list[int] = []
    extra: list[float] = []  # transition cost of stairs and lifts on top of the plan-view length
    for edge in graph.edges:  # building -> (floor ->) room edges are not traversable but harmless here
        relation = edge.relation
        if relation is Relation.CONTAINS:
            parent[edge.target] = edge.source
        elif relation is Relation.ADJACENT or relation in TRANSITION_RELATIONS:
            rows.append(index[edge.source])
            cols.append(index[edge.target])
            extra.append(TRANSITION_COST_M.get(relation, 0.0))
        else:
            near.append((edge.source, edge.target))
    near_pairs: dict[str, int] = {}
    for a, b in near:
        room = parent.get(a)
        if room is None or room != parent.get(b):
            return None  # furniture linked across rooms (or without a room): general mode
        near_pairs[room] = near_pairs.get(room, 0) + 1
    furniture_per_room: dict[str, int] = {}
    room_class = NodeClass.ROOM
    for i, nid in enumerate(ids):
        if node_class[i] is NodeClass.FURNITURE:
            room = parent.get(nid)
            if room is None or nodes[room].node_class is not room_class:
                return None
            furniture_per_room[room] = furniture_per_room.get(room, 0) + 1
    for room, k in furniture_per_room.items():
        if near_pairs.get(room, 0) != k * (k - 1) // 2:
            return None  # furniture of a room is not a near clique: straight lines are not exact
    n = len(ids)
    port_nodes = [i for i in range(n) if node_class[i] not in (NodeClass.FURNITURE, NodeClass.OBJECT)]
    port_of_node = {node: p for p, node in enumerate(port_nodes)}
    weights = np.maximum(np.hypot(*(positions[rows] - positions[cols]).T), _MIN_EDGE_M) if rows else []
    if rows and any(extra):
        weights = weights + np.asarray(extra)
    adjacency = coo_matrix(
        (weights, ([port_of_node[r] for r in rows], [port_of_node[c] for c in cols])),
        shape=(len(port_nodes), len(port_nodes)),
    ).tocsr()
    port_distance = dijkstra(adjacency, directed=False) if port_nodes else np.full((1, 1), math.inf)
    port = np.empty(n, dtype=int)
    offset = np.zeros(n)
    group = np.full(n, -1)
    for i in port_nodes:
        port[i] = port_of_node[i]
    # Furniture first (their parent is a port), then objects (parent: a port or a furniture piece).
    for wanted in (NodeClass.FURNITURE, NodeClass.OBJECT):
        members = [i for i in range(n) if node_class[i] is wanted]
        if not members:
            continue
        ups = [index.get(parent.get(ids[i], ""), -1) for i in members]
        member_idx, up_idx = np.array(members), np.array(ups)
        orphan = up_idx < 0
        up_safe = np.where(orphan, 0, up_idx)
        step = np.maximum(np.hypot(*(positions[member_idx] - positions[up_safe]).T), _MIN_EDGE_M)
        port[member_idx] = np.where(orphan, 0, port[up_safe])
        offset[member_idx] = np.where(orphan, math.inf, offset[up_safe] + step)  # orphans are unreachable
        if wanted is NodeClass.FURNITURE:
            group[member_idx] = port[up_safe]
    return GraphMetric(
        ids=ids,
        index=index,
        positions=positions,
        port=port,
        offset=offset,
        group=group,
        port_distance=port_distance,
        hierarchical=True,
    )


#: Same floor as ``SceneGraph.distance_matrix`` gives a zero-length edge (metres).
_MIN_EDGE_M = 1e-6


@dataclass(frozen=True)
class PointSet:
    """Points a rollout moves between: leaves (known or hallucinated) and the robot.

    ``slot`` indexes ``slot_shared`` (a (S+1, S+1) matrix whose last row/column is zero, so slot -1
    means "not in a hallucinated room tree"): ``slot_shared[s, t]`` is the distance from the tree's
    known anchor room to the deepest room the two slots' paths share, which the plain
    ``offset + port + offset`` sum counts twice for two points hanging in the same tree.
    """

    port: np.ndarray
    offset: np.ndarray
    group: np.ndarray
    slot: np.ndarray
    positions: np.ndarray
    port_distance: np.ndarray
    slot_shared: np.ndarray

    def pair_distance(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Shortest-path distance (metres) between points ``u[i]`` and ``v[i]``."""
        d = self.offset[u] + self.port_distance[self.port[u], self.port[v]] + self.offset[v]
        d = d - 2.0 * self.slot_shared[self.slot[u], self.slot[v]]
        same_room = (self.group[u] == self.group[v]) & (self.group[u] >= 0)
        if same_room.any():
            delta = self.positions[u[same_room]] - self.positions[v[same_room]]
            d[same_room] = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), _MIN_EDGE_M)
        d[u == v] = 0.0
        return d
