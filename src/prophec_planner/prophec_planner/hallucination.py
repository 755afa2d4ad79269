"""Hallucination: complete a partially observed scene graph into a plausible full household.

This module holds the ``independent`` model (``PlannerConfig.hallucination_model``), the
``Completion`` arrays every model returns and the tables they share; ``fitted_hallucination`` holds
the ``fitted`` model (the default where the link model has completion tables) and
``sampling.complete`` picks the model of a decision.

PROPHE-C plans over sampled completions of what the robot has seen. A completion adds, by sampling
the household ``LinkModel``:

- furniture in every *frontier* room (a known room whose contents were never observed: unexplored,
  no known children, no known doorways): count from ``furniture_count[room type]`` (capped by
  ``PlannerConfig.max_furniture_per_room``), types from ``furniture_given_room[room type]``;
- rooms beyond the frontier (unexplored rooms lead to further rooms): the house's room count is drawn
  from ``room_count`` conditioned on being at least the known room count and at most
  ``PlannerConfig.max_rooms``; each extra room hangs off a uniformly chosen frontier or earlier
  hallucinated room, with its type from ``room_adjacency[parent type]``, and gets furniture too.

Speed is the point of the representation: a ``Completion`` is a handful of arrays (no SceneGraph,
no copies of the observed graph). Every hallucinated node hangs, through a tree of hallucinated
rooms, off exactly one known frontier room, its *anchor*; ``offset`` is its path length from the
anchor along the tree. Distances to everything else are therefore the anchor's distance plus the
offset, which is exact for tree-attached additions (``rollout.PointSet`` does the arithmetic).
Hallucinated furniture of one room is mutually ``near`` (a clique, like the data set), so two pieces
of one room are at their straight-line distance.

*Buildings* (a graph with floor nodes and a link model with floor tables, ``FloorLayout``): the
whole-house ``room_count`` is replaced by per-floor counts. On every known floor holding frontier
rooms, that floor's room count is drawn from ``floor_room_count[floor label]`` conditioned on being
at least the floor's known rooms, and min(count - known, ``max_rooms``) rooms hang off that floor's
frontier (and earlier hallucinated) rooms. The building's floor count is drawn from ``floor_count``
conditioned on the floors seen; every unseen floor gets an *entry* room at the same x-y as its
*portal*: a frontier stair hall / lift lobby (a room with a ``stairs``/``lift`` edge) on the nearest
known floor, else any frontier or hallucinated room of that floor (the stairs may lie behind it).
The entry joins its portal by a lift ride, or by one flight of stairs per floor (a chain of entries),
so its offset includes ``STAIRS_COST_M`` / ``LIFT_COST_M`` exactly as ``SceneGraph.distance`` counts
them on ``to_scene_graph``'s graph; then min(count - 1, ``max_rooms`` - 1) more rooms hang off the
entry's floor (``PlannerConfig.unseen_floor_rooms`` caps that floor's rooms instead when set).
``PlannerConfig.floor_hallucination`` chooses: ``all`` (the above), ``unseen_floors`` (the known
floors drawn as one house, the whole-house ``room_count`` path below ``max_rooms`` in all, each room
on its parent's floor; then the unseen floors as above) or ``off`` (no ``FloorLayout``: the building
is completed as one house). Floor-less graphs take the whole-house path unchanged under every setting
(same draws, same completions).

Positions are sampled near the node a hallucinated node hangs off, with distances measured on the
data set (houses 0-199, 0.02 m per pixel): furniture lies uniformly in a disc around its room's
position, rooms at a fixed offset from their parent room in a uniformly random direction.
"""

from __future__ import annotations

import logging
import math
from bisect import bisect_right
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import TRANSITION_RELATIONS, Node, NodeClass, Relation, SceneGraph, edge_weight_m
from prophec_msgs_py.search import FloorHallucination, PlannerConfig
from prophec_msgs_py.tuned import tuned_parameters

LOG = logging.getLogger(__name__)

#: Radius (metres) of the disc around a room's position in which hallucinated furniture is placed,
#: and distance (metres) from a room to a hallucinated room hanging off it: both from
#: ``tuned_parameters.json`` (prophec_tune, tuning split). For scale, in the data set furniture lie a
#: median 3.1 m from their room's centroid (a uniform 4.5 m disc: mean 3.0 m) and adjacent room
#: centroids are 6.8 m apart.
FURNITURE_RADIUS_M = tuned_parameters().hallucination["furniture_radius_m"]
ROOM_OFFSET_M = tuned_parameters().hallucination["room_offset_m"]


@dataclass(frozen=True)
class HallucinationGeometry:
    """Where hallucinated nodes are placed (metres); the defaults are the tuned ones."""

    furniture_radius_m: float = FURNITURE_RADIUS_M
    room_offset_m: float = ROOM_OFFSET_M

    def __post_init__(self) -> None:
        for name in ("furniture_radius_m", "room_offset_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise HallucinationError(f"{name}: {value!r} must be a finite number of metres >= 0")


class HallucinationError(ValueError):
    """Bad input to the hallucination (shapes, counts); the message names it."""


#: Relation codes of ``Completion.slot_relation``: how a hallucinated room joins its parent.
RELATION_CODES: tuple[Relation, ...] = (Relation.ADJACENT, Relation.STAIRS, Relation.LIFT)
_ADJACENT, _STAIRS, _LIFT = 0, 1, 2


@dataclass(frozen=True)
class FloorLayout:
    """The observed building as the floor-aware completion needs it (see the module doc).

    ``frontier_level``: level (index in the link model's ``floor_labels``) of each frontier room;
    ``frontier_transition``: per frontier room, the relation code of a stairs/lift edge it has, or -1;
    ``known_rooms``: rooms in the observed graph per known level; ``floor_ids``: the observed floor
    node of each known level.
    """

    frontier_level: tuple[int, ...]
    frontier_transition: tuple[int, ...]
    known_rooms: Mapping[int, int]
    floor_ids: Mapping[int, str]


def floor_layout(graph: SceneGraph, frontier: Sequence[str], link_model: LinkModel,
                 setting: FloorHallucination = FloorHallucination.ALL) -> FloorLayout | None:
    """The ``FloorLayout`` of ``graph``, or None (the whole-house path) when ``setting`` is ``off``,
    there is no frontier room (nothing to hang a completion off), the graph has no floors, the link
    model has no floor tables, or a floor label or a room's floor is not known to them."""
    labels = link_model.floor_labels
    if FloorHallucination(setting) is FloorHallucination.OFF or labels is None or not frontier:
        return None
    floors = graph.of_class(NodeClass.FLOOR)
    if not floors:
        return None
    level_of_label = {label: i for i, label in enumerate(labels)}
    floor_level: dict[str, int] = {}
    for floor in floors:
        if floor.label not in level_of_label:
            LOG.info("floor label %r is not in the link model: whole-house hallucination", floor.label)
            return None
        floor_level[floor.id] = level_of_label[floor.label]
    known_rooms: dict[int, int] = {}
    for room in graph.of_class(NodeClass.ROOM):
        floor_id = graph.floor_of(room.id)
        if floor_id is None:
            return None
        level = floor_level[floor_id]
        known_rooms[level] = known_rooms.get(level, 0) + 1
    transition: dict[str, int] = {}
    for edge in graph.edges:
        if edge.relation in TRANSITION_RELATIONS:
            code = RELATION_CODES.index(edge.relation)
            for end in (edge.source, edge.target):
                transition[end] = min(transition.get(end, code), code)  # stairs before lift
    return FloorLayout(
        frontier_level=tuple(floor_level[graph.floor_of(room) or ""] for room in frontier),
        frontier_transition=tuple(transition.get(room, -1) for room in frontier),
        known_rooms=known_rooms,
        floor_ids={level: floor_id for floor_id, level in floor_level.items()},
    )


def _cdf(probabilities: np.ndarray) -> np.ndarray:
    """Cumulative sums with the last entry exactly 1 (an inverse-CDF draw ``(cdf <= u).sum()`` with
    u in [0, 1) then always lands on an outcome of positive probability)."""
    cdf = np.cumsum(probabilities, axis=-1)
    total = cdf[..., -1:]
    cdf = np.divide(cdf, total, out=np.zeros_like(cdf), where=total > 0)
    cdf[..., -1] = 1.0
    return cdf


class HallucinationTables:
    """A ``LinkModel`` compiled into inverse-CDF arrays (rows: room types, grown on demand).

    A frontier room whose label the link model does not know gets a row of its own on first use:
    no hallucinated furniture (nothing is known about it) and neighbours drawn from the marginal
    ``room_type`` distribution. Rooms the model knows without an adjacency row use that marginal too.
    """

    def __init__(self, link_model: LinkModel, geometry: HallucinationGeometry | None = None) -> None:
        self.link_model = link_model
        self.geometry = HallucinationGeometry() if geometry is None else geometry
        vocabulary: dict[str, None] = {}
        for name in link_model.room_type:
            vocabulary[name] = None
        for given, row in link_model.room_adjacency.items():
            vocabulary[given] = None
            for name in row:
                vocabulary[name] = None
        for table in (link_model.furniture_count, link_model.furniture_given_room):
            for name in table:
                vocabulary[name] = None
        #: Outcome columns of ``adjacency_cdf`` (fixed); rows of every table start with these labels.
        self.neighbour_labels: tuple[str, ...] = tuple(vocabulary)
        self.room_labels: list[str] = list(self.neighbour_labels)
        self.furniture_labels: tuple[str, ...] = link_model.furniture_types
        self._row = {name: i for i, name in enumerate(self.room_labels)}
        furniture_col = {name: j for j, name in enumerate(self.furniture_labels)}
        counts = sorted({int(k) for row in link_model.furniture_count.values() for k in row} | {0})
        self.count_values = np.array(counts, dtype=int)
        count_col = {c: j for j, c in enumerate(counts)}

        rows = len(self.room_labels)
        marginal = np.array([link_model.room_type.get(n, 0.0) for n in self.neighbour_labels])
        self._marginal = marginal
        adjacency = np.zeros((rows, len(self.neighbour_labels)))
        count = np.zeros((rows, len(counts)))
        furniture = np.zeros((rows, max(len(self.furniture_labels), 1)))
        for i, name in enumerate(self.room_labels):
            adjacency_row = link_model.room_adjacency.get(name)
            if adjacency_row:
                for other, p in adjacency_row.items():
                    adjacency[i, self._row[other]] = p
            else:
                adjacency[i] = marginal
            furniture_row = link_model.furniture_given_room.get(name)
            count_row = link_model.furniture_count.get(name)
            if furniture_row and count_row:
                for key, p in count_row.items():
                    count[i, count_col[int(key)]] = p
                for other, p in furniture_row.items():
                    furniture[i, furniture_col[other]] = p
            else:
                count[i, count_col[0]] = 1.0
                furniture[i, 0] = 1.0
        self._adjacency_p, self._count_p, self._furniture_p = adjacency, count, furniture
        self._compile()
        self._extra_cache: dict[tuple[int, int], tuple[list[int], list[float]] | None] = {}
        self._floor_cache: dict[tuple[int, int, int], tuple[list[int], list[float]] | None] = {}
        self._floor_count_cache: dict[int, tuple[list[int], list[float]] | None] = {}
        here = Node("transition", NodeClass.ROOM, "transition", (0.0, 0.0))
        #: Length (metre-equivalents) the scene graph gives a zero-length edge of each relation code.
        self.relation_m: tuple[float, ...] = tuple(edge_weight_m(here, here, r) for r in RELATION_CODES)

    def _compile(self) -> None:
        self.adjacency_cdf = _cdf(self._adjacency_p)
        self.count_cdf = _cdf(self._count_p)
        self.furniture_cdf = _cdf(self._furniture_p)
        # Python lists for the per-slot scalar draws: bisect on a list beats a numpy call there.
        self.adjacency_cdf_rows: list[list[float]] = self.adjacency_cdf.tolist()
        self.count_cdf_rows: list[list[float]] = self.count_cdf.tolist()
        self.count_value_list: list[int] = self.count_values.tolist()

    @property
    def row_count(self) -> int:
        return len(self.room_labels)

    def row(self, label: str) -> int:
        """The table row of a room type, added (see class doc) when the link model lacks it."""
        found = self._row.get(label)
        if found is not None:
            return found
        LOG.info("room type %r is not in the link model: no hallucinated furniture for it", label)
        self._row[label] = len(self.room_labels)
        self.room_labels.append(label)
        zero_count = np.zeros((1, self._count_p.shape[1]))
        zero_count[0, 0] = 1.0  # count_values[0] == 0
        one_furniture = np.zeros((1, self._furniture_p.shape[1]))
        one_furniture[0, 0] = 1.0
        self._adjacency_p = np.vstack([self._adjacency_p, self._marginal[None, :]])
        self._count_p = np.vstack([self._count_p, zero_count])
        self._furniture_p = np.vstack([self._furniture_p, one_furniture])
        self._compile()
        return self._row[label]

    def furniture_support(self, row: int) -> np.ndarray:
        """Furniture columns a room of this row can receive (positive probability, count > 0)."""
        if self._count_p[row, 1:].sum() <= 0:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(self._furniture_p[row] > 0)

    def neighbour_rows(self) -> np.ndarray:
        """Rows of the room types a hallucinated room can have."""
        return np.flatnonzero(self._adjacency_p.sum(axis=0) > 0)

    def extra_room_distribution(self, known_rooms: int, max_rooms: int) -> tuple[list[int], list[float]] | None:
        """(extra-room counts, CDF) of P(N - known | known <= N <= max_rooms), or None if no mass."""
        key = (known_rooms, max_rooms)
        if key not in self._extra_cache:
            pairs = [
                (int(k) - known_rooms, p)
                for k, p in self.link_model.room_count.items()
                if known_rooms <= int(k) <= max_rooms and p > 0
            ]
            pairs.sort()
            if not pairs or all(extra == 0 for extra, _ in pairs):
                self._extra_cache[key] = None
            else:
                values = [e for e, _ in pairs]
                self._extra_cache[key] = (values, _cdf(np.array([p for _, p in pairs])).tolist())
        return self._extra_cache[key]


def _truncated(pairs: list[tuple[int, float]]) -> tuple[list[int], list[float]] | None:
    """(values, CDF) of a distribution given as (value, probability) pairs (equal values merged)."""
    merged: dict[int, float] = {}
    for value, p in pairs:
        if p > 0:
            merged[value] = merged.get(value, 0.0) + p
    if not merged or all(v == 0 for v in merged):
        return None
    values = sorted(merged)
    return values, _cdf(np.array([merged[v] for v in values])).tolist()


def floor_extra_rooms(tables: HallucinationTables, level: int, known: int, cap: int) -> tuple[list[int], list[float]] | None:
    """(extra-room counts, CDF) of min(N - known, cap), N ~ P(rooms on floor ``level`` | N >= known),
    or None when the floor's row gives no extra room (or the model has no row for the level)."""
    key = (level, known, cap)
    cache = tables._floor_cache
    if key not in cache:
        model = tables.link_model
        assert model.floor_labels is not None and model.floor_room_count is not None
        row = model.floor_room_count.get(model.floor_labels[level]) if level < len(model.floor_labels) else None
        pairs = [(min(int(n) - known, cap), p) for n, p in (row or {}).items() if int(n) >= known]
        cache[key] = _truncated(pairs) if cap > 0 else None
    return cache[key]


def building_floor_count(tables: HallucinationTables, seen: int) -> tuple[list[int], list[float]] | None:
    """(floor counts, CDF) of P(F | F >= seen) from the model's ``floor_count``, or None."""
    cache = tables._floor_count_cache
    if seen not in cache:
        model = tables.link_model
        assert model.floor_count is not None
        found = _truncated([(int(f), p) for f, p in model.floor_count.items() if int(f) >= seen])
        cache[seen] = None if found is None or found[0] == [seen] else found
    return cache[seen]


@dataclass(frozen=True)
class Completion:
    """One hallucinated completion: arrays over its H hallucinated nodes and S room slots.

    Slots 0..k-1 are the k frontier rooms (in the order given), slots k..S-1 the hallucinated
    rooms. Nodes: hallucinated rooms first (in slot order), then furniture.
    """

    is_room: np.ndarray  # (H,) bool
    room_row: np.ndarray  # (H,) table row of the node's room type (its own for rooms)
    furniture_col: np.ndarray  # (H,) furniture column, -1 for rooms
    anchor: np.ndarray  # (H,) index into the frontier list: the known room it is reached through
    offset: np.ndarray  # (H,) metres along the hallucinated tree from the anchor
    slot: np.ndarray  # (H,) the room slot the node is (room) or lies in (furniture)
    positions: np.ndarray  # (H, 2) metres, map frame
    slot_parent: np.ndarray  # (S,) parent slot, -1 for frontier rooms
    slot_row: np.ndarray  # (S,) table row of each slot's room type
    slot_shared: np.ndarray  # (S+1, S+1) metres, see rollout.PointSet
    #: Buildings only (None on the whole-house path): each slot's floor level, and the relation code
    #: (``RELATION_CODES``) joining a hallucinated slot to its parent (0 for frontier slots).
    slot_level: np.ndarray | None = None
    slot_relation: np.ndarray | None = None

    @property
    def size(self) -> int:
        return int(self.is_room.size)

    @property
    def extra_rooms(self) -> int:
        return int(np.count_nonzero(self.slot_parent >= 0))

    def furniture_per_slot(self) -> np.ndarray:
        return np.bincount(self.slot[~self.is_room], minlength=self.slot_parent.size)


def hallucinate(
    tables: HallucinationTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_rooms: int,
    config: PlannerConfig,
    rng: np.random.Generator,
    floors: FloorLayout | None = None,
) -> Completion:
    """Sample one completion hanging off the given frontier rooms (see the module doc).

    ``frontier_rows``: table rows (``tables.row(label)``) of the frontier rooms; ``frontier_positions``:
    their (k, 2) positions; ``known_rooms``: rooms in the observed graph (explored or not);
    ``floors``: the building's ``FloorLayout`` (None: the whole-house path).
    """
    frontier_rows = np.asarray(frontier_rows, dtype=int)
    frontier_positions = np.asarray(frontier_positions, dtype=float).reshape(-1, 2)
    k = frontier_rows.size
    if frontier_positions.shape[0] != k:
        raise HallucinationError(f"{k} frontier rows but {frontier_positions.shape[0]} positions")
    if known_rooms < k:
        raise HallucinationError(f"known_rooms ({known_rooms}) is below the frontier size ({k})")

    slot_parent = [-1] * k
    slot_row = frontier_rows.tolist()
    slot_offset = [0.0] * k
    slot_anchor = list(range(k))
    extra_positions: list[tuple[float, float]] = []
    slot_level: list[int] | None = None
    slot_relation: list[int] | None = None
    if floors is not None:
        if len(floors.frontier_level) != k:
            raise HallucinationError(f"{k} frontier rows but a floor layout of {len(floors.frontier_level)} rooms")
        slot_level = list(floors.frontier_level)
        slot_relation = [_ADJACENT] * k
        _floor_slots(tables, floors, frontier_positions.tolist(), known_rooms, config, rng, slot_parent, slot_row,
                     slot_offset, slot_anchor, slot_level, slot_relation, extra_positions)
    elif k:
        distribution = tables.extra_room_distribution(known_rooms, config.max_rooms)
        if distribution is not None:
            values, cdf = distribution
            extra = values[bisect_right(cdf, rng.random())]
            if extra:
                room_offset_m = tables.geometry.room_offset_m
                all_positions = frontier_positions.tolist()
                adjacency = tables.adjacency_cdf_rows
                for parent_u, type_u, angle_u in rng.random((extra, 3)).tolist():
                    parent = min(int(parent_u * len(slot_row)), len(slot_row) - 1)
                    angle = 2.0 * math.pi * angle_u
                    px, py = all_positions[parent]
                    position = (px + room_offset_m * math.cos(angle), py + room_offset_m * math.sin(angle))
                    slot_parent.append(parent)
                    slot_row.append(bisect_right(adjacency[slot_row[parent]], type_u))
                    slot_offset.append(slot_offset[parent] + room_offset_m)
                    slot_anchor.append(slot_anchor[parent])
                    all_positions.append(position)
                    extra_positions.append(position)
    slots = len(slot_row)
    rooms = slots - k
    positions = np.vstack([frontier_positions, np.array(extra_positions).reshape(-1, 2)]) if rooms else frontier_positions
    rows = np.array(slot_row, dtype=int)
    offsets = np.array(slot_offset)
    anchors = np.array(slot_anchor, dtype=int)

    cap = config.max_furniture_per_room
    counts = [0] * slots
    if slots and cap > 0:
        count_rows, count_values = tables.count_cdf_rows, tables.count_value_list
        counts = [min(count_values[bisect_right(count_rows[r], u)], cap) for r, u in zip(slot_row, rng.random(slots).tolist())]
    furniture_slot = np.repeat(np.arange(slots), counts)
    pieces = furniture_slot.size
    if pieces:
        draws = rng.random((pieces, 3))
        columns = (tables.furniture_cdf[rows[furniture_slot]] <= draws[:, :1]).sum(axis=1)
        radius = tables.geometry.furniture_radius_m * np.sqrt(draws[:, 1])
        angle = (2.0 * math.pi) * draws[:, 2]
        furniture_pos = positions[furniture_slot]
        furniture_pos[:, 0] += radius * np.cos(angle)
        furniture_pos[:, 1] += radius * np.sin(angle)
        furniture_offset = offsets[furniture_slot] + radius
    else:
        columns = _EMPTY_INT
        furniture_pos = _EMPTY_POINTS
        furniture_offset = _EMPTY_FLOAT

    shared = np.zeros((slots + 1, slots + 1))
    if rooms:
        shared[k:slots, k:slots] = shared_offsets(slot_parent, offsets, k)
        room_slots = np.arange(k, slots)
        return Completion(
            is_room=np.arange(rooms + pieces) < rooms,
            room_row=np.concatenate([rows[k:], rows[furniture_slot]]),
            furniture_col=np.concatenate([np.full(rooms, -1), columns]),
            anchor=np.concatenate([anchors[k:], anchors[furniture_slot]]),
            offset=np.concatenate([offsets[k:], furniture_offset]),
            slot=np.concatenate([room_slots, furniture_slot]),
            positions=np.vstack([positions[k:], furniture_pos]),
            slot_parent=np.array(slot_parent, dtype=int),
            slot_row=rows,
            slot_shared=shared,
            slot_level=None if slot_level is None else np.array(slot_level, dtype=int),
            slot_relation=None if slot_relation is None else np.array(slot_relation, dtype=int),
        )
    return Completion(
        is_room=np.zeros(pieces, dtype=bool),
        room_row=rows[furniture_slot],
        furniture_col=columns,
        anchor=anchors[furniture_slot],
        offset=furniture_offset,
        slot=furniture_slot,
        positions=furniture_pos,
        slot_parent=np.array(slot_parent, dtype=int),
        slot_row=rows,
        slot_shared=shared,
        slot_level=None if slot_level is None else np.array(slot_level, dtype=int),
        slot_relation=None if slot_relation is None else np.array(slot_relation, dtype=int),
    )


def shared_offsets(slot_parent: Sequence[int], offsets: np.ndarray, k: int) -> np.ndarray:
    """(S-k, S-k) offset of the deepest common ancestor slot of every two hallucinated slots (0 when
    they hang off different frontier rooms): the max offset over their common ancestors, offsets
    growing down a tree. A slot's parent always precedes it, so ancestor rows build in one pass."""
    slots = len(slot_parent)
    ancestors = np.eye(slots, dtype=bool)
    for s in range(k, slots):
        ancestors[s] |= ancestors[slot_parent[s]]
    hallucinated = ancestors[k:]
    common = hallucinated[:, None, :] & hallucinated[None, :, :]
    return np.where(common, offsets[None, None, :], 0.0).max(axis=2)


def _floor_slots(
    tables: HallucinationTables, floors: FloorLayout, all_positions: list[list[float]], known_rooms: int,
    config: PlannerConfig, rng: np.random.Generator, slot_parent: list[int], slot_row: list[int], slot_offset: list[float],
    slot_anchor: list[int], slot_level: list[int], slot_relation: list[int],
    extra_positions: list[tuple[float, float]],
) -> None:
    """The building path of ``hallucinate`` (module doc): appends hallucinated slots to the lists."""
    adjacency = tables.adjacency_cdf_rows
    room_offset_m = tables.geometry.room_offset_m

    def add(parent: int, row: int, level: int, relation: int, position: tuple[float, float], length: float) -> int:
        slot_parent.append(parent)
        slot_row.append(row)
        slot_offset.append(slot_offset[parent] + length)
        slot_anchor.append(slot_anchor[parent])
        slot_level.append(level)
        slot_relation.append(relation)
        all_positions.append(list(position))
        extra_positions.append(position)
        return len(slot_row) - 1

    def grow(members: list[int], extra: int, level: int | None) -> None:
        """``extra`` rooms, each off a uniformly chosen member; on ``level`` (None: its parent's)."""
        for parent_u, type_u, angle_u in rng.random((extra, 3)).tolist():
            parent = members[min(int(parent_u * len(members)), len(members) - 1)]
            angle = 2.0 * math.pi * angle_u
            px, py = all_positions[parent]
            position = (px + room_offset_m * math.cos(angle), py + room_offset_m * math.sin(angle))
            row = bisect_right(adjacency[slot_row[parent]], type_u)
            on = slot_level[parent] if level is None else level
            members.append(add(parent, row, on, _ADJACENT, position, room_offset_m))

    def draw(distribution: tuple[list[int], list[float]] | None) -> int:
        if distribution is None:
            return 0
        values, cdf = distribution
        return values[bisect_right(cdf, rng.random())]

    max_rooms = config.max_rooms
    known_levels = sorted(floors.known_rooms)
    if config.floor_hallucination is FloorHallucination.UNSEEN_FLOORS:
        # The known floors as one house (the whole-house path's draw), each room on its parent's floor.
        grow(list(range(len(slot_row))), draw(tables.extra_room_distribution(known_rooms, max_rooms)), None)
    else:
        for level in known_levels:
            members = [s for s in range(len(slot_row)) if slot_level[s] == level]
            if members:
                grow(members, draw(floor_extra_rooms(tables, level, floors.known_rooms[level], max_rooms)), level)
    if not known_levels:
        return

    def enter(level: int, parent: int, portal_slot: int, relation: int) -> int:
        px, py = all_positions[parent]
        entry = add(parent, slot_row[portal_slot], level, relation, (px, py), tables.relation_m[relation])
        grow([entry], draw(floor_extra_rooms(tables, level, 1, config.unseen_floor_cap - 1)), level)
        return entry

    unseen_floor_entries(tables, floors, known_levels, slot_level, rng, enter)


def unseen_floor_entries(
    tables: HallucinationTables, floors: FloorLayout, known_levels: list[int], slot_level: Sequence[int],
    rng: np.random.Generator, enter: Callable[[int, int, int, int], int],
) -> None:
    """The unseen floors of a building (module doc): draws the floor count, then for every unseen
    level (nearest its known base floor first) the portal it is reached by and the slot its entry
    hangs off, and calls ``enter(level, parent slot, portal slot, relation)``, which appends the
    entry (and the floor's rooms) and returns the entry's slot. Shared by the ``independent`` and
    ``fitted_floors`` paths so both imagine the same floors, portals and entries from one stream.

    A base floor's portal is one of its frontier rooms with a stairs/lift transition (uniformly),
    else any of its slots by stairs; read from ``slot_level`` when the base is first needed.
    ``known_levels``: sorted, not empty."""
    distribution = building_floor_count(tables, known_levels[-1] + 1)
    total = 0 if distribution is None else distribution[0][bisect_right(distribution[1], rng.random())]
    unseen = [level for level in range(total) if level not in floors.known_rooms]
    portals: dict[int, tuple[int, int] | None] = {}
    entries: dict[int, int] = {}
    frontier = len(floors.frontier_level)

    def base_of(level: int) -> int:
        below = [b for b in known_levels if b < level]
        return below[-1] if below else known_levels[0]

    for level in sorted(unseen, key=lambda lv: (abs(lv - base_of(lv)), lv)):
        base = base_of(level)
        if base not in portals:
            transitions = [s for s in range(frontier) if slot_level[s] == base and floors.frontier_transition[s] >= 0]
            pool = transitions or [s for s in range(len(slot_level)) if slot_level[s] == base]
            if pool:
                chosen = pool[min(int(rng.random() * len(pool)), len(pool) - 1)]
                portals[base] = (chosen, floors.frontier_transition[chosen] if transitions else _STAIRS)
            else:
                portals[base] = None
        portal = portals[base]
        if portal is None:
            continue
        portal_slot, relation = portal
        toward_base = level - 1 if level > base else level + 1
        parent = portal_slot if relation == _LIFT or toward_base == base else entries.get(toward_base)
        if parent is None:
            continue
        entries[level] = enter(level, parent, portal_slot, relation)


_EMPTY_INT = np.zeros(0, dtype=int)
_EMPTY_FLOAT = np.zeros(0)
_EMPTY_POINTS = np.zeros((0, 2))
_EMPTY_INT.setflags(write=False)
_EMPTY_FLOAT.setflags(write=False)
_EMPTY_POINTS.setflags(write=False)
