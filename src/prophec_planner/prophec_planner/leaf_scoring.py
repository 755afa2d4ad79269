"""Prior logits of leaves, cached by what they may depend on (node class, context labels, room
contents known), and the per-graph-structure cache that lets a decision reuse them while only
explored flags change. Shared by PROPHE-C and the greedy baselines: no model call happens inside a
sampling loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph

from prophec_planner.decision import PlannerError
from prophec_planner.hallucination import HallucinationTables
from prophec_planner.rollout import GraphMetric

if TYPE_CHECKING:
    from prophec_planner.priors import Prior


#: What a leaf's logit may depend on: (node class, context labels [leaf, parent, ..., root], whether
#: the room's contents are known). The last item mirrors the domain prior, which scores a room whose
#: furniture is unknown with the chance that the target is anywhere in it, and a room whose furniture
#: is known with the objects lying directly in it only; it is always False for furniture.
LeafKey = tuple[NodeClass, tuple[str, ...], bool]


def leaf_key(graph: SceneGraph, leaf: str) -> LeafKey:
    """The cache key of a leaf's logit (see ``LeafKey``)."""
    node = graph.nodes[leaf]
    furnished = node.node_class is NodeClass.ROOM and graph.furniture_known(leaf)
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

    A prior that learns (``experience.prior.ExperiencePrior``) offers ``context_logits`` (cached
    here like any prior's logits), ``memory_adjust`` (applied to the known leaves on every call: it
    depends on leaf ids and on the whole leaf set) and ``revision()`` (the caches drop when it changes).
    """

    def __init__(self, prior: Prior) -> None:
        self.prior = prior
        self._cache: dict[tuple[str, LeafKey], float] = {}
        self._vocabulary: dict[tuple[str, tuple[str, ...]], VocabularyLogits] = {}
        self.prior_calls = 0
        self._context_logits = getattr(prior, "context_logits", prior.logits)
        self._memory_adjust = getattr(prior, "memory_adjust", None)
        self._revision_of = getattr(prior, "revision", None)
        self._revision: object = None

    def _check_revision(self) -> None:
        """Drop the caches when a learning prior's store changed (a finished episode, a reset)."""
        if self._revision_of is None:
            return
        revision = self._revision_of()
        if revision != self._revision:
            self._cache.clear()
            self._vocabulary.clear()
            self._revision = revision

    def _score(self, graph: SceneGraph, ids: Sequence[str], keys: Sequence[tuple[str, LeafKey]], target: str) -> None:
        if not ids:
            return
        logits = np.asarray(self._context_logits(graph, list(ids), target), dtype=float)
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
        self._check_revision()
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
        logits = np.fromiter((cache[key] for key in full), dtype=float, count=len(full))
        if self._memory_adjust is not None:
            logits = np.asarray(self._memory_adjust(graph, list(leaves), target, logits), dtype=float)
        return logits

    def vocabulary(self, tables: HallucinationTables, suffix: tuple[str, ...], target: str) -> VocabularyLogits:
        """Logits for hallucinated nodes whose rooms hang below ``suffix``, the building's context
        (``(building label,)``, ``(floor label, building label)`` on a floor of a building, or ``()``
        for a graph without a building)."""
        self._check_revision()
        cached = self._vocabulary.get((target, suffix))
        rows = tables.row_count
        if cached is not None and cached.rows == rows:
            return cached
        nodes: list[Node] = []
        edges: list[Edge] = []
        holder = None
        if suffix:
            holder = "building"
            nodes.append(Node("building", NodeClass.BUILDING, suffix[-1], (0.0, 0.0)))
        if len(suffix) == 2:
            holder = "floor"
            nodes.append(Node("floor", NodeClass.FLOOR, suffix[0], (0.0, 0.0)))
            edges.append(Edge("building", "floor", Relation.CONTAINS))
        ids: list[str] = []
        keys: list[tuple[str, LeafKey]] = []
        support = [tables.furniture_support(r).tolist() for r in range(rows)]

        def add_room(node_id: str, label: str, key: tuple[str, LeafKey]) -> None:
            nodes.append(Node(node_id, NodeClass.ROOM, label, (0.0, 0.0)))
            if holder is not None:
                edges.append(Edge(holder, node_id, Relation.CONTAINS))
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
    (ids, classes, labels, positions, contour known, furnished flag) are unchanged and whose edges extend the old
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
            (nid, n.node_class, n.label, n.position, bool(n.contour), n.furnished)
            for nid, n in nodes.items() if n.node_class is not obj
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
