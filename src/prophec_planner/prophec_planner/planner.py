"""The PROPHE-C search planner: one decision = hallucinate g completions, roll out m trajectories of
n leaves in each, execute the most frequent first action.

Per decision (``ProphecPlanner.decide``):

1. *Leaves*: the untried candidate leaves of the observed graph (``SceneGraph.candidate_leaves``).
   None left raises ``NoCandidateLeaves``.
2. *Hallucination* (``hallucination.hallucinate``): g completions, each from its own stream
   (``SeedSequence([config.seed, decision_index]).spawn(g)``), as array overlays on the observed graph.
3. *Belief*: per completion, softmax(logits / temperature) over the known leaves plus the
   hallucinated rooms and furniture. A frontier room stays a leaf beside its hallucinated furniture
   (objects lie directly in rooms too).
4. *Rollouts* (``rollout.best_rollout``): m trajectories of n leaves, the best one's first action;
   a hallucinated first action is executed through its anchor, the known frontier room it hangs off.
5. *Execution*: the mode of the g executable first actions. Ties: the highest summed best value
   among the tied leaves, then the lowest leaf id (string order), so decisions are deterministic.

``Decision.belief`` of PROPHE-C is the belief mass each executable leaf stands for, averaged over
the g completions: a hallucinated node's mass is credited to its anchor. It sums to 1 and reduces to
the plain observed-graph belief when nothing is hallucinated (fully known scenario).

Prior logits are cached per (target, node class, context labels): the contract of the priors is that
a leaf's logit depends only on those (its label and its ancestors' labels), so hallucinated nodes,
whose contexts come from small vocabularies, cost a table look-up each.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig
from prophec_planner.priors import softmax_belief
from prophec_planner.hallucination import Completion, HallucinationTables, hallucinate
from prophec_planner.rollout import GraphMetric, PointSet, best_rollout

if TYPE_CHECKING:
    from prophec_planner.priors import Prior

LOG = logging.getLogger(__name__)

#: PROPHE-C methods (the rest are baselines).
PROPHEC_METHODS = frozenset({Method.PROPHEC_SM, Method.PROPHEC_MD, Method.PROPHEC_DOMAIN})


class PlannerError(ValueError):
    """A search state is malformed (unknown robot node, unknown tried ids, empty target)."""


class NoCandidateLeaves(Exception):
    """``decide`` was called while every candidate leaf of the observed graph has been tried."""


@dataclass(frozen=True)
class SearchState:
    """What a decision is made from: the observed graph only, never ground truth."""

    graph: SceneGraph
    robot_node: str
    target: str
    tried: frozenset[str] = frozenset()
    decision_index: int = 0


@dataclass(frozen=True)
class Decision:
    """One decision and what it was made from (JSON-ready through ``to_dict``)."""

    leaf: str
    method: Method
    belief: Mapping[str, float]
    first_actions: tuple[str, ...] = ()
    best_values: tuple[float, ...] = ()
    planning_time_s: float = 0.0
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types; non-finite values (an unreachable best trajectory: -inf) become None."""
        return {
            "leaf": self.leaf,
            "method": self.method.value,
            "belief": {k: float(v) for k, v in self.belief.items()},
            "first_actions": list(self.first_actions),
            "best_values": [float(v) if math.isfinite(v) else None for v in self.best_values],
            "planning_time_s": float(self.planning_time_s),
            "seed": int(self.seed),
        }

    def same_choice(self, other: Decision) -> bool:
        """Equal in everything but the planning time (determinism checks, replay verification)."""
        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("planning_time_s")
        theirs.pop("planning_time_s")
        return mine == theirs


class SearchPlanner(Protocol):
    method: Method

    def decide(self, state: SearchState) -> Decision: ...


# -- shared helpers (also used by the baselines) --------------------------------------------------


def decision_seed_sequence(config: PlannerConfig, state: SearchState) -> np.random.SeedSequence:
    """The decision's seed sequence: ``SeedSequence([config.seed, decision_index])`` (the contract)."""
    if not isinstance(state.decision_index, int) or state.decision_index < 0:
        raise PlannerError(f"decision_index: {state.decision_index!r} must be a whole number >= 0")
    return np.random.SeedSequence([config.seed, state.decision_index])


#: ``Decision.seed`` fits a signed 64-bit integer (the wire format's ``Seed``).
SEED_MASK = 2**63 - 1


def derived_seed(sequence: np.random.SeedSequence) -> int:
    """The integer recorded as ``Decision.seed``: the first 64-bit word of the sequence's state,
    masked to 63 bits. Informative (it identifies the streams); replay uses (config.seed, index)."""
    return int(sequence.generate_state(1, dtype=np.uint64)[0]) & SEED_MASK


def observed_target_container(graph: SceneGraph, target: str) -> str | None:
    """The container of an already observed object of the target type, if any (lowest id).

    An episode whose target is visible before any decision (an object lying in the start room) is
    found without a step; the episode runner and the planner node both apply this rule.
    """
    holders = sorted(
        parent
        for node in graph.of_class(NodeClass.OBJECT)
        if node.label == target and (parent := graph.parent(node.id)) is not None
    )
    return holders[0] if holders else None


def untried_candidates(state: SearchState) -> tuple[str, ...]:
    """Validate ``state`` and return its untried candidate leaves (graph order); raise if none."""
    graph = state.graph
    if not isinstance(state.target, str) or not state.target:
        raise PlannerError(f"target: {state.target!r} must be a non-empty object type")
    if state.robot_node not in graph:
        raise PlannerError(f"robot_node {state.robot_node!r} is not in the observed graph")
    unknown = [nid for nid in state.tried if nid not in graph]
    if unknown:
        raise PlannerError(f"tried ids not in the observed graph: {sorted(unknown)}")
    candidates = tuple(nid for nid in graph.candidate_leaves() if nid not in state.tried)
    if not candidates:
        raise NoCandidateLeaves(
            f"no untried candidate leaf left in the observed graph ({len(state.tried)} tried)"
        )
    return candidates


#: What a leaf's logit may depend on: (node class, context labels [leaf, parent, ..., root], whether
#: the room's contents are known). The last item mirrors the domain prior, which scores a room whose
#: furniture is unknown with the chance that the target is anywhere in it, and a room whose furniture
#: is known with the objects lying directly in it only; it is always False for furniture.
LeafKey = tuple[NodeClass, tuple[str, ...], bool]


def leaf_key(graph: SceneGraph, leaf: str) -> LeafKey:
    """The cache key of a leaf's logit (see ``LeafKey``)."""
    node = graph.nodes[leaf]
    furnished = node.node_class is NodeClass.ROOM and (
        bool(node.contour) or any(graph.nodes[c].node_class is NodeClass.FURNITURE for c in graph.children(leaf))
    )
    return (node.node_class, graph.context(leaf), furnished)


@dataclass(frozen=True)
class VocabularyLogits:
    """Logits of hallucinated nodes by table row / furniture column, for one target and building."""

    rows: int
    room_bare: np.ndarray  # (rows,) a room without (hallucinated) furniture
    room_furnished: np.ndarray  # (rows,) a room holding (hallucinated) furniture
    furniture: np.ndarray  # (rows, furniture columns)


class ContextScorer:
    """Prior logits cached per (target, ``LeafKey``): the priors' logit of a leaf depends on nothing
    else (language: the context labels; domain: leaf type, room type, room contents known).

    Known leaves are scored on the observed graph; hallucinated nodes on a small vocabulary graph
    (building, per room type one bare and one furnished room, one furniture piece per (room type,
    furniture type)) built once per (target, building label, table size), so no model call happens
    inside sampling loops and a hallucinated node costs an array look-up.
    """

    def __init__(self, prior: Prior) -> None:
        self.prior = prior
        self._cache: dict[tuple[str, LeafKey], float] = {}
        self._vocabulary: dict[tuple[str, tuple[str, ...]], VocabularyLogits] = {}
        self.prior_calls = 0

    def _score(self, graph: SceneGraph, ids: Sequence[str], keys: Sequence[tuple[str, LeafKey]], target: str) -> None:
        if not ids:
            return
        logits = np.asarray(self.prior.logits(graph, list(ids), target), dtype=float)
        self.prior_calls += 1
        if logits.shape != (len(ids),) or not np.all(np.isfinite(logits)):
            raise PlannerError(
                f"prior {getattr(self.prior, 'kind', self.prior)!r} returned logits of shape {logits.shape} "
                f"for {len(ids)} leaves, or non-finite values"
            )
        for key, value in zip(keys, logits.tolist()):
            self._cache[key] = value

    def known(self, graph: SceneGraph, leaves: Sequence[str], keys: Sequence[LeafKey], target: str) -> np.ndarray:
        """Logits of observed leaves, given their keys (one prior call for the unseen keys)."""
        full = [(target, key) for key in keys]
        cache = self._cache
        missing_ids: list[str] = []
        missing_keys: list[tuple[str, LeafKey]] = []
        seen: set[tuple[str, LeafKey]] = set()
        for leaf, key in zip(leaves, full):
            if key not in cache and key not in seen:
                seen.add(key)
                missing_ids.append(leaf)
                missing_keys.append(key)
        self._score(graph, missing_ids, missing_keys, target)
        return np.fromiter((cache[key] for key in full), dtype=float, count=len(full))

    def vocabulary(self, tables: HallucinationTables, suffix: tuple[str, ...], target: str) -> VocabularyLogits:
        """Logits for hallucinated nodes whose rooms hang below ``suffix``, the building's context
        (``(building label,)``, or ``()`` for a graph without a building)."""
        cached = self._vocabulary.get((target, suffix))
        rows = tables.row_count
        if cached is not None and cached.rows == rows:
            return cached
        nodes: list[Node] = []
        edges: list[Edge] = []
        if suffix:
            nodes.append(Node("building", NodeClass.BUILDING, suffix[0], (0.0, 0.0)))
        ids: list[str] = []
        keys: list[tuple[str, LeafKey]] = []
        support = [tables.furniture_support(r).tolist() for r in range(rows)]

        def add_room(node_id: str, label: str, key: tuple[str, LeafKey]) -> None:
            nodes.append(Node(node_id, NodeClass.ROOM, label, (0.0, 0.0)))
            if suffix:
                edges.append(Edge("building", node_id, Relation.CONTAINS))
            if key not in self._cache:
                ids.append(node_id)
                keys.append(key)

        for r in range(rows):
            label = tables.room_labels[r]
            add_room(f"bare{r}", label, (target, (NodeClass.ROOM, (label, *suffix), False)))
            if not support[r]:
                continue
            room_id = f"room{r}"
            add_room(room_id, label, (target, (NodeClass.ROOM, (label, *suffix), True)))
            for col in support[r]:
                furniture_label = tables.furniture_labels[col]
                furniture_id = f"room{r}_furniture{col}"
                nodes.append(Node(furniture_id, NodeClass.FURNITURE, furniture_label, (0.0, 0.0)))
                edges.append(Edge(room_id, furniture_id, Relation.CONTAINS))
                key = (target, (NodeClass.FURNITURE, (furniture_label, label, *suffix), False))
                if key not in self._cache:
                    ids.append(furniture_id)
                    keys.append(key)
        if ids:
            self._score(SceneGraph(nodes, edges), ids, keys, target)
        cache = self._cache
        bare = np.array([cache[(target, (NodeClass.ROOM, (tables.room_labels[r], *suffix), False))] for r in range(rows)])
        furnished = bare.copy()
        furniture = np.zeros((rows, max(len(tables.furniture_labels), 1)))
        for r in range(rows):
            label = tables.room_labels[r]
            if support[r]:
                furnished[r] = cache[(target, (NodeClass.ROOM, (label, *suffix), True))]
            for col in support[r]:
                furniture[r, col] = cache[(target, (NodeClass.FURNITURE, (tables.furniture_labels[col], label, *suffix), False))]
        result = VocabularyLogits(rows=rows, room_bare=bare, room_furnished=furnished, furniture=furniture)
        self._vocabulary[(target, suffix)] = result
        return result


class _Structure:
    """Per-graph-structure data, reused while only explored flags change (checking a leaf)."""

    __slots__ = ("signature", "edges", "keys", "room_count", "_graph", "_metric")

    def __init__(self, graph: SceneGraph, signature: list[tuple[object, ...]]) -> None:
        self.signature = signature
        self.edges = graph.edges
        self.keys: dict[str, LeafKey] = {}
        self.room_count = sum(1 for n in graph.nodes.values() if n.node_class is NodeClass.ROOM)
        self._graph: SceneGraph | None = graph
        self._metric: GraphMetric | None = None

    @property
    def metric(self) -> GraphMetric:
        """Distances description, computed on first use (greedy baselines never need it)."""
        if self._metric is None:
            assert self._graph is not None
            self._metric = GraphMetric.from_graph(self._graph)
            self._graph = None
        return self._metric


class StructureCache:
    """Holds the structure data of the last graph and reuses it for a new graph whose containers
    (ids, classes, labels, positions, contour known) are unchanged and whose edges extend the old
    ones by object edges only (checking a leaf marks it explored and reveals objects, which are dead
    ends of the distance graph and nobody's context). Cheap: ``with_changes`` keeps the edge order,
    so the old edges are a prefix, and unchanged nodes share their field objects."""

    def __init__(self) -> None:
        self._last: _Structure | None = None
        self.builds = 0

    def get(self, graph: SceneGraph) -> _Structure:
        nodes = graph.nodes
        obj = NodeClass.OBJECT
        signature = [
            (nid, n.node_class, n.label, n.position, bool(n.contour)) for nid, n in nodes.items() if n.node_class is not obj
        ]
        last = self._last
        if last is not None and last.signature == signature:
            edges = graph.edges
            known = len(last.edges)
            if edges[:known] == last.edges and all(
                nodes[e.target].node_class is obj or nodes[e.source].node_class is obj for e in edges[known:]
            ):
                return last
        self._last = _Structure(graph, signature)
        self.builds += 1
        return self._last

    @staticmethod
    def leaf_keys(structure: _Structure, graph: SceneGraph, leaves: Sequence[str]) -> list[LeafKey]:
        """``leaf_key`` per leaf, cached with the structure (contexts change only with it)."""
        keys = structure.keys
        out = []
        for leaf in leaves:
            key = keys.get(leaf)
            if key is None:
                key = keys[leaf] = leaf_key(graph, leaf)
            out.append(key)
        return out


def is_frontier_room(graph: SceneGraph, node_id: str) -> bool:
    """A room whose contents were never observed: unexplored, no known children, no known doorways
    (in the fully known scenario unexplored rooms have furniture and doorways: nothing to invent)."""
    node = graph.nodes[node_id]
    return (
        node.node_class is NodeClass.ROOM
        and not node.explored
        and not node.doorways
        and not graph.children(node_id)
    )


# -- PROPHE-C -------------------------------------------------------------------------------------


class ProphecPlanner:
    """PROPHE-C (see the module doc). ``prior`` implements ``priors.Prior``."""

    def __init__(
        self,
        method: Method,
        config: PlannerConfig,
        prior: Prior,
        link_model: LinkModel,
    ) -> None:
        self.method = Method(method)
        self.config = config.validate()
        self.prior = prior
        self.tables = HallucinationTables(link_model)
        self.scorer = ContextScorer(prior)
        self._structures = StructureCache()
        self._softmax = softmax_belief

    def decide(self, state: SearchState) -> Decision:
        started = time.perf_counter()
        config = self.config
        sequence = decision_seed_sequence(config, state)
        candidates = untried_candidates(state)
        graph = state.graph
        structure = self._structures.get(graph)
        metric = structure.metric
        index = metric.index
        known = np.fromiter((index[c] for c in candidates), dtype=int, count=len(candidates))
        count = known.size
        known_logits = self.scorer.known(
            graph, candidates, self._structures.leaf_keys(structure, graph, candidates), state.target
        )

        frontier_idx = np.array([i for i, c in enumerate(candidates) if is_frontier_room(graph, c)], dtype=int)
        frontier_rows = np.array([self.tables.row(graph.nodes[candidates[i]].label) for i in frontier_idx], dtype=int)
        frontier_positions = metric.positions[known[frontier_idx]]
        vocabulary = None
        if frontier_idx.size:
            root = graph.root
            suffix = (graph.nodes[root].label,) if root is not None else ()
            vocabulary = self.scorer.vocabulary(self.tables, suffix, state.target)

        robot = index[state.robot_node]
        known_slot = np.full(count, -1)
        known_slot[frontier_idx] = np.arange(frontier_idx.size)
        # Points: the known leaves, then (per completion) the hallucinated nodes, then the robot.
        known_points = (
            metric.port[known], metric.offset[known], metric.group[known], known_slot, metric.positions[known]
        )
        one = slice(robot, robot + 1)
        robot_points = (metric.port[one], metric.offset[one], metric.group[one], np.full(1, -1), metric.positions[one])
        plain_points = _point_set(known_points, robot_points, None, metric, np.zeros((1, 1)))
        plain_belief = self._softmax(known_logits, config.temperature)

        first: list[int] = []
        values: list[float] = []
        belief_sum = np.zeros(count)
        for child in sequence.spawn(config.hallucinations):
            rng = np.random.default_rng(child)
            completion = hallucinate(self.tables, frontier_rows, frontier_positions, structure.room_count, config, rng)
            if completion.size == 0 or vocabulary is None:
                points, belief, executable = plain_points, plain_belief, None
            else:
                hallucinated = (
                    metric.port[known[frontier_idx[completion.anchor]]],
                    completion.offset,
                    np.where(completion.is_room, -1, metric.group_count + completion.slot),
                    completion.slot,
                    completion.positions,
                )
                points = _point_set(known_points, robot_points, hallucinated, metric, completion.slot_shared)
                belief = self._softmax(
                    _completion_logits(known_logits, frontier_idx, completion, vocabulary), config.temperature
                )
                executable = np.concatenate([np.arange(count), frontier_idx[completion.anchor]])
            result = best_rollout(
                belief,
                belief.size,  # the robot is the last point
                points.pair_distance,
                trajectories=config.trajectories,
                horizon=config.horizon,
                eta_per_m=config.eta_per_m,
                rng=rng,
            )
            values.append(result.value)
            if executable is None:
                first.append(result.first_action)
                belief_sum += belief
            else:
                first.append(int(executable[result.first_action]))
                belief_sum += np.bincount(executable, weights=belief, minlength=count)

        leaf = _mode(first, values, candidates)
        mean_belief = belief_sum / config.hallucinations
        return Decision(
            leaf=candidates[leaf],
            method=self.method,
            belief=dict(zip(candidates, mean_belief.tolist())),
            first_actions=tuple(candidates[i] for i in first),
            best_values=tuple(values),
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(sequence),
        )


_Points = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # port, offset, group, slot, positions


def _point_set(
    known: _Points, robot: _Points, hallucinated: _Points | None, metric: GraphMetric, slot_shared: np.ndarray
) -> PointSet:
    parts = (known, robot) if hallucinated is None else (known, hallucinated, robot)
    port, offset, group, slot, positions = (np.concatenate(arrays) for arrays in zip(*parts))
    return PointSet(
        port=port,
        offset=offset,
        group=group,
        slot=slot,
        positions=positions,
        port_distance=metric.port_distance,
        slot_shared=slot_shared,
    )


def _completion_logits(
    known_logits: np.ndarray, frontier_idx: np.ndarray, completion: Completion, vocabulary: VocabularyLogits
) -> np.ndarray:
    """Logits of the known leaves and the hallucinated nodes of one completion.

    A room that received hallucinated furniture is scored as a furnished room (what the prior says
    about the completed graph: for the domain prior, only the objects lying directly in it); a room
    without any keeps its bare logit.
    """
    furnished = completion.furniture_per_slot() > 0
    logits = known_logits
    frontier_furnished = furnished[: frontier_idx.size]
    if frontier_furnished.any():
        logits = known_logits.copy()
        rows = completion.slot_row[: frontier_idx.size][frontier_furnished]
        logits[frontier_idx[frontier_furnished]] = vocabulary.room_furnished[rows]
    rows = completion.room_row
    room_logits = np.where(furnished[completion.slot], vocabulary.room_furnished[rows], vocabulary.room_bare[rows])
    furniture_logits = vocabulary.furniture[rows, np.maximum(completion.furniture_col, 0)]
    return np.concatenate([logits, np.where(completion.is_room, room_logits, furniture_logits)])


def _mode(first: Sequence[int], values: Sequence[float], candidates: Sequence[str]) -> int:
    """Most frequent first action; ties: highest summed best value, then lowest leaf id."""
    tally: dict[int, list[float]] = {}
    for action, value in zip(first, values):
        entry = tally.setdefault(action, [0.0, 0.0])
        entry[0] += 1
        entry[1] += value
    return min(tally, key=lambda a: (-tally[a][0], -tally[a][1], candidates[a]))


# -- factory --------------------------------------------------------------------------------------


def make_planner(method: Method | str, config: PlannerConfig, link_model: LinkModel | None = None) -> SearchPlanner:
    """The planner for ``method`` with its prior (``priors.prior_for_method``/``make_prior``).

    ``link_model`` defaults to ``LinkModel.default()`` where a method needs one (hallucination,
    domain prior). Priors are imported here, lazily: language models load on first use only.
    """
    from prophec_planner import baselines, priors

    method = Method(method)
    config = config.validate()
    if method is Method.RANDOM:
        return baselines.RandomPlanner(config)
    kind = priors.prior_for_method(method)
    needs_model = method in PROPHEC_METHODS or kind is priors.PriorKind.DOMAIN
    if link_model is None and needs_model:
        link_model = LinkModel.default()
    prior = priors.make_prior(kind, link_model, config.similarity_scale)
    if method in PROPHEC_METHODS:
        assert link_model is not None
        return ProphecPlanner(method, config, prior, link_model)
    return baselines.GreedyPlanner(method, config, prior)
