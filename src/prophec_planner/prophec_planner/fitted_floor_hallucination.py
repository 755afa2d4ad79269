"""The ``fitted_floors`` hallucination of a building: the ``fitted`` rules (``fitted_hallucination``)
applied floor by floor, with the tables of that floor (``LinkModel.floor_completion``, fitted over
generated buildings: ``prophec_msgs_py.building_completion``).

Why per floor: a building's rooms are not one data-set house. An office floor holds a corridor band
and 12-40 rooms of the office tables, a home's upper floor only bedrooms, bathrooms and closets;
conditioning one whole-building table on the known rooms would mix floors that never go together.

One completion, for a ``FloorLayout`` (the observed floors, their frontier rooms and stairs/lifts):

1. *Known floors.* On every known floor holding frontier rooms, the unseen rooms are a draw of the
   ``fitted`` step 1 from that floor label's ``room_sets`` conditioned on the floor's known rooms
   (every known room of that floor, explored or not; ``H(K | C)`` and ``unseen_room_count[|K|]``
   exactly as for a house). No size cap on the candidate sets (an office floor holds 12-40 rooms):
   ``PlannerConfig.max_rooms`` caps the rooms *imagined* per floor instead, the first ``max_rooms``
   of the unseen rooms in a uniformly random order (the independent floor path's
   min(count - known, ``max_rooms``)). Each hangs off a frontier or earlier unseen room *of its
   floor* with weight ``room_adjacency[parent type][its type]``, at a ``room_distance_m`` distance
   (the floor's table) away from the centre of the floor's explored rooms (none explored there: of
   all explored rooms; none at all: uniform), as in ``fitted_hallucination`` step 2.
2. *Unseen floors* (``PlannerConfig.floor_hallucination`` ``unseen_floors`` or ``all``; ``off``:
   none): the floor count, portals and entry rooms exactly as the ``independent`` floor path
   (``hallucination.unseen_floor_entries``: an entry of the portal's type at the portal's x-y, joined by one
   flight per floor or a lift ride); then the floor's rooms are a draw from its label's
   ``room_sets`` conditioned on the entry room alone, at most ``unseen_floor_cap`` - 1 of them,
   placed as in 1. A floor label without tables gets its entry only.
3. *Furniture.* Every frontier and imagined room gets one furniture multiset of its floor's
   ``furniture_sets[type]`` (at most ``max_furniture_per_room`` pieces; a type the table lacks:
   none), each piece at a ``furniture_distance_m`` distance from its room in a uniform direction.

``floor_setting`` does not choose the known floors' rule: the fitted tables are per floor, so every
known floor is completed by its own table under all three settings; the setting says whether unseen
floors are imagined. ``hallucinate_fitted_floors`` is the sampler the planner runs;
``hallucinate_fitted_floors_reference`` its slow twin (explicit loops over the JSON tables), compared
in distribution by ``test_fitted_floor_hallucination``.
"""

from __future__ import annotations

import math
import sys
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from prophec_msgs_py.completion_model import CompletionTables
from prophec_msgs_py.search import FloorHallucination, PlannerConfig
from prophec_planner.fitted_hallucination import (
    FittedTables,
    _assemble,
    _behind,
    _draw_index,
    _pick_parent,
    _quantile_loop,
)
from prophec_planner.fitted_hallucination_reference import _furniture_set_reference, _hang_reference, _unseen_reference
from prophec_planner.hallucination import (
    _ADJACENT,
    _LIFT,
    _STAIRS,
    Completion,
    FloorLayout,
    HallucinationError,
    HallucinationTables,
    unseen_floor_entries,
)

#: ``FittedTables.unseen_rooms``' set-size cap on floors: none (``max_rooms`` caps what is imagined).
UNCAPPED_SET_SIZE = sys.maxsize


@dataclass(frozen=True)
class FloorKnowledge:
    """What the per-floor model conditions on: the table row and floor level of every known room
    (parallel tuples) and, per level, the mean position (metres) of its explored rooms."""

    rows: tuple[int, ...]
    levels: tuple[int, ...]
    explored_centres: Mapping[int, tuple[float, float]]
    seen_centre: tuple[float, float] | None

    def rows_on(self, level: int) -> list[int]:
        return [r for r, lv in zip(self.rows, self.levels) if lv == level]

    def centre_of(self, level: int) -> tuple[float, float] | None:
        return self.explored_centres.get(level, self.seen_centre)


class FloorFittedTables(FittedTables):
    """``FittedTables`` of one floor group (its step 1 is the house tables' array weights and lazy
    lists: an office floor table holds 1,000+ sets of 12-40 rooms)."""


def floor_fitted_tables(tables: HallucinationTables) -> dict[str, FittedTables] | None:
    """Compiled per-floor-label tables of ``tables``' link model (built once, kept on it), or None
    when the model has no ``floor_completion``."""
    floor_completion = tables.link_model.floor_completion
    if floor_completion is None:
        return None
    compiled = getattr(tables, "_fitted_floors", None)
    if compiled is None or compiled[0] is not floor_completion:
        shared: dict[int, FittedTables] = {}
        by_label = {}
        for label, completion in floor_completion.items():
            if id(completion) not in shared:
                shared[id(completion)] = FloorFittedTables(tables, completion)
            by_label[label] = shared[id(completion)]
        compiled = (floor_completion, by_label)
        tables._fitted_floors = compiled  # type: ignore[attr-defined]
    return compiled[1]


class _Slots:
    """The growing slot lists of one completion (frontier slots first)."""

    def __init__(self, frontier_rows: list[int], positions: list[tuple[float, float]], levels: list[int],
                 origins: list[tuple[float, float] | None]) -> None:
        k = len(frontier_rows)
        self.parent = [-1] * k
        self.row = list(frontier_rows)
        self.offset = [0.0] * k
        self.anchor = list(range(k))
        self.position = list(positions)
        self.level = list(levels)
        self.relation = [_ADJACENT] * k
        self.origin = list(origins)

    def add(self, parent: int, row: int, level: int, relation: int, position: tuple[float, float], length: float,
            origin: tuple[float, float] | None) -> int:
        self.parent.append(parent)
        self.row.append(row)
        self.offset.append(self.offset[parent] + length)
        self.anchor.append(self.anchor[parent])
        self.position.append(position)
        self.level.append(level)
        self.relation.append(relation)
        self.origin.append(origin)
        return len(self.row) - 1


def _grow(slots: _Slots, compiled: FittedTables, members: list[int], known_rows: Sequence[int], cap: int, level: int,
          rng: np.random.Generator) -> None:
    """Step 1 on one floor: draw the unseen rooms, keep ``cap`` of them, hang them off ``members``."""
    distribution = compiled.unseen_rooms(known_rows, UNCAPPED_SET_SIZE)
    if distribution is None or cap <= 0:
        return
    lists, cdf = distribution
    unseen = lists[bisect_right(cdf, rng.random())]
    if not unseen:
        return
    order = rng.permutation(len(unseen)).tolist()[:cap]
    adjacency = compiled.adjacency_rows()
    quantiles = compiled.room_quantile_list
    for child, (parent_u, distance_u, angle_u) in zip((unseen[i] for i in order), rng.random((len(order), 3)).tolist()):
        weights = [adjacency[slots.row[m]][child] if child < len(adjacency[slots.row[m]]) else 0.0 for m in members]
        parent = members[_pick_parent(weights, parent_u)]
        distance = _quantile_loop(quantiles, distance_u)
        position = _behind(slots.origin[parent], slots.position[parent], distance, angle_u)
        members.append(slots.add(parent, child, level, _ADJACENT, position, distance, slots.position[parent]))


def hallucinate_fitted_floors(
    tables: HallucinationTables,
    per_floor: Mapping[str, FittedTables],
    layout: FloorLayout,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    knowledge: FloorKnowledge,
    config: PlannerConfig,
    rng: np.random.Generator,
) -> Completion:
    """One per-floor fitted completion (module doc) hanging off the frontier rooms."""
    frontier_rows = np.asarray(frontier_rows, dtype=int)
    frontier_positions = np.asarray(frontier_positions, dtype=float).reshape(-1, 2)
    k = frontier_rows.size
    if frontier_positions.shape[0] != k or len(layout.frontier_level) != k:
        raise HallucinationError(f"{k} frontier rows but {frontier_positions.shape[0]} positions and a floor layout "
                                 f"of {len(layout.frontier_level)} rooms")
    labels = tables.link_model.floor_labels or ()
    levels = list(layout.frontier_level)
    slots = _Slots(frontier_rows.tolist(), [tuple(p) for p in frontier_positions.tolist()], levels,
                   [knowledge.centre_of(lv) for lv in levels])
    known_levels = sorted(layout.known_rooms)
    for level in known_levels:
        members = [s for s in range(k) if slots.level[s] == level]
        compiled = per_floor.get(labels[level]) if level < len(labels) else None
        if members and compiled is not None:
            _grow(slots, compiled, members, knowledge.rows_on(level), config.max_rooms, level, rng)
    if config.floor_hallucination is not FloorHallucination.OFF and known_levels:
        _unseen_floors(tables, per_floor, layout, slots, config, rng, known_levels)
    return _furnish(per_floor, labels, slots, k, config, rng)


def _unseen_floors(tables: HallucinationTables, per_floor: Mapping[str, FittedTables], layout: FloorLayout,
                   slots: _Slots, config: PlannerConfig, rng: np.random.Generator, known_levels: list[int]) -> None:
    """Step 2: the independent floor path's floor count, portals and entries; rooms from the tables."""
    labels = tables.link_model.floor_labels or ()

    def enter(level: int, parent: int, portal_slot: int, relation: int) -> int:
        position = slots.position[parent]
        entry = slots.add(parent, slots.row[portal_slot], level, relation, position, tables.relation_m[relation], None)
        compiled = per_floor.get(labels[level]) if level < len(labels) else None
        if compiled is not None:
            _grow(slots, compiled, [entry], [slots.row[portal_slot]], config.unseen_floor_cap - 1, level, rng)
        return entry

    unseen_floor_entries(tables, layout, known_levels, slots.level, rng, enter)


def _furnish(per_floor: Mapping[str, FittedTables], labels: Sequence[str], slots: _Slots, k: int, config: PlannerConfig,
             rng: np.random.Generator) -> Completion:
    """Step 3 and the ``Completion`` arrays (hallucinated rooms first, in slot order, then furniture)."""
    count = len(slots.row)
    slot_tables = [per_floor.get(labels[lv]) if lv < len(labels) else None for lv in slots.level]
    columns: list[int] = []
    furniture_slot: list[int] = []
    for s, u in enumerate(rng.random(count).tolist()):
        compiled = slot_tables[s]
        found = None if compiled is None else compiled.furniture_sets(slots.row[s], config.max_furniture_per_room)
        if found is not None:
            chosen = found[0][bisect_right(found[1], u)].tolist()
            columns.extend(chosen)
            furniture_slot.extend([s] * len(chosen))
    pieces = len(columns)
    positions = np.array(slots.position, dtype=float).reshape(-1, 2)
    offsets = np.array(slots.offset)
    piece_slot = np.array(furniture_slot, dtype=int)
    if pieces:
        draws = rng.random((pieces, 2))
        radius = np.zeros(pieces)
        for i, s in enumerate(furniture_slot):
            compiled = slot_tables[s]
            quantiles = None if compiled is None else compiled.furniture_quantiles(slots.row[s])
            if quantiles is not None:
                radius[i] = _quantile_loop(quantiles.tolist(), float(draws[i, 0]))
        angle = 2.0 * math.pi * draws[:, 1]
        furniture_pos = positions[piece_slot] + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        furniture_offset = offsets[piece_slot] + radius
    else:
        furniture_pos, furniture_offset = np.zeros((0, 2)), np.zeros(0)
    return _assemble(k, slots.parent, slots.row, offsets, slots.anchor, positions, piece_slot,
                     np.array(columns, dtype=int), furniture_pos, furniture_offset, slots.level, slots.relation)


# -- the slow twin ----------------------------------------------------------------------------------


def hallucinate_fitted_floors_reference(
    tables: HallucinationTables,
    layout: FloorLayout,
    frontier_labels: Sequence[str],
    frontier_positions: Sequence[tuple[float, float]],
    known_labels: Sequence[str],
    known_levels: Sequence[int],
    explored_centres: Mapping[int, tuple[float, float]],
    seen_centre: tuple[float, float] | None,
    config: PlannerConfig,
    rng: np.random.Generator,
) -> dict[str, list]:
    """The per-floor model written plainly (module doc, steps 1-3): loops over the JSON tables.

    Returns per slot (frontier rooms first, then imagined rooms in the order placed) its ``label``,
    ``parent`` (-1 for frontier rooms), ``level``, ``relation``, ``position``, ``offset`` and
    ``furniture`` (a list of (label, offset)). Draws from ``rng`` in its own order."""
    model = tables.link_model
    floor_labels = model.floor_labels or ()
    per_floor = model.floor_completion or {}

    def table_of(level: int) -> CompletionTables | None:
        return per_floor.get(floor_labels[level]) if level < len(floor_labels) else None

    labels = list(frontier_labels)
    parents = [-1] * len(labels)
    levels = list(layout.frontier_level)
    relations = [_ADJACENT] * len(labels)
    positions = [tuple(p) for p in frontier_positions]
    offsets = [0.0] * len(labels)
    origins = [explored_centres.get(lv, seen_centre) for lv in levels]

    def hang(members: list[int], unseen: list[str], cap: int, level: int, completion: CompletionTables) -> None:
        remaining = list(unseen)
        placed = 0
        while remaining and placed < cap:
            child = remaining.pop(int(rng.integers(len(remaining))))
            parent, distance, position = _hang_reference(tables, completion, child, members, labels, origins, positions,
                                                         rng)
            labels.append(child)
            parents.append(parent)
            levels.append(level)
            relations.append(_ADJACENT)
            offsets.append(offsets[parent] + distance)
            origins.append(positions[parent])
            positions.append(position)
            members.append(len(labels) - 1)
            placed += 1

    seen_levels = sorted(layout.known_rooms)
    for level in seen_levels:
        members = [s for s in range(len(frontier_labels)) if levels[s] == level]
        completion = table_of(level)
        if members and completion is not None:
            known = [name for name, lv in zip(known_labels, known_levels) if lv == level]
            hang(members, _unseen_reference(completion, known, None, rng), config.max_rooms, level, completion)
    if config.floor_hallucination is not FloorHallucination.OFF and seen_levels:
        counts = {int(f): p for f, p in (model.floor_count or {}).items() if int(f) >= seen_levels[-1] + 1 and p > 0}
        total = sorted(counts)[_draw_index([counts[f] for f in sorted(counts)], float(rng.random()))] if counts else 0
        portals: dict[int, tuple[int, int] | None] = {}
        entries: dict[int, int] = {}
        for level in sorted((lv for lv in range(total) if lv not in layout.known_rooms),
                            key=lambda lv: (abs(lv - _below(seen_levels, lv)), lv)):
            base = _below(seen_levels, level)
            if base not in portals:
                transitions = [s for s in range(len(frontier_labels))
                               if levels[s] == base and layout.frontier_transition[s] >= 0]
                pool = transitions or [s for s in range(len(labels)) if levels[s] == base]
                chosen = pool[int(rng.integers(len(pool)))] if pool else -1
                portals[base] = None if chosen < 0 else (
                    chosen, layout.frontier_transition[chosen] if transitions else _STAIRS)
            portal = portals[base]
            if portal is None:
                continue
            portal_slot, relation = portal
            toward_base = level - 1 if level > base else level + 1
            parent = portal_slot if relation == _LIFT or toward_base == base else entries.get(toward_base, -1)
            if parent < 0:
                continue
            labels.append(labels[portal_slot])
            parents.append(parent)
            levels.append(level)
            relations.append(relation)
            offsets.append(offsets[parent] + tables.relation_m[relation])
            origins.append(None)
            positions.append(positions[parent])
            entries[level] = len(labels) - 1
            completion = table_of(level)
            if completion is not None:
                hang([entries[level]], _unseen_reference(completion, [labels[portal_slot]], None, rng),
                     config.unseen_floor_cap - 1, level, completion)
    furniture: list[list[tuple[str, float]]] = []
    for label, level, offset in zip(labels, levels, offsets):
        pieces: list[tuple[str, float]] = []
        completion = table_of(level)
        if completion is not None:
            quantiles = completion.furniture_distance_m.get(label)
            for name in _furniture_set_reference(tables, completion, label, config.max_furniture_per_room, rng):
                radius = 0.0 if quantiles is None else _quantile_loop(quantiles, float(rng.random()))
                pieces.append((name, offset + radius))
        furniture.append(pieces)
    return {"label": labels, "parent": parents, "level": levels, "relation": relations, "position": positions,
            "offset": offsets, "furniture": furniture}


def _below(known_levels: Sequence[int], level: int) -> int:
    """The known level an unseen floor is reached from: the nearest known one below, else the lowest."""
    below = [b for b in known_levels if b < level]
    return below[-1] if below else known_levels[0]
