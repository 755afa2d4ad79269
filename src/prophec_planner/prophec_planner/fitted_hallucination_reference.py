"""The slow, plainly written twin of the ``fitted`` completion (``fitted_hallucination``): the same
model in explicit loops over the JSON tables, with and without a map, which
``test_fitted_hallucination`` compares with the fast sampler in distribution. Why a separate module:
the fast sampler is compiled against table rows and arrays; this one reads the tables as written, so
a mistake in the compilation shows up as a difference between the two.
"""

from __future__ import annotations

import math
import weakref
from bisect import bisect_left
from collections import Counter
from collections.abc import Sequence

import numpy as np

from prophec_msgs_py.completion_model import CompletionTables, set_labels
from prophec_msgs_py.search import PlannerConfig
from prophec_planner.fitted_hallucination import (
    BEHIND_DOORWAY_QUANTILE,
    DIRECTION_SPREAD_RAD,
    RAY_STEP_M,
    RING_HALF_WIDTH_M,
    _draw_index,
    _quantile_loop,
)
from prophec_planner.hallucination import HallucinationTables
from prophec_planner.unseen_space import FrontierSpace, UnseenSpace


def hallucinate_fitted_reference(
    tables: HallucinationTables,
    completion: CompletionTables,
    frontier_labels: Sequence[str],
    frontier_positions: Sequence[tuple[float, float]],
    known_room_labels: Sequence[str],
    config: PlannerConfig,
    rng: np.random.Generator,
    seen_centre: tuple[float, float] | None = None,
    space: FrontierSpace | None = None,
    explored_room_labels: Sequence[str] = (),
) -> dict[str, list]:
    """The fitted model written plainly (module doc, steps 1-3 and *On a map* with ``space``):
    loops over the JSON tables and over the map's cells.

    Returns per slot (frontier rooms first, then unseen rooms in the order placed) its ``label``,
    ``parent`` (-1 for frontier rooms), ``position``, ``offset`` and ``furniture`` (a list of
    (label, position, offset)). Draws from ``rng`` in its own order (not the fast sampler's)."""
    labels = list(frontier_labels)
    parents = [-1] * len(labels)
    positions = [tuple(p) for p in frontier_positions]
    offsets = [0.0] * len(labels)
    origins: list[tuple[float, float] | None] = [seen_centre] * len(labels)
    anchors = list(range(len(labels)))
    if labels:
        remaining = _unseen_reference(completion, known_room_labels, config.max_rooms, rng, explored_room_labels)
        claimed: list[tuple[float, float]] = []
        geodesic = [0.0] * len(labels)
        while remaining:
            child = remaining.pop(int(rng.integers(len(remaining))))
            if space is not None:
                _place_on_map_reference(tables, completion, space, child, labels, parents, positions, offsets,
                                        anchors, claimed, geodesic, rng)
                continue
            parent, distance, position = _hang_reference(tables, completion, child, list(range(len(labels))), labels,
                                                         origins, positions, rng)
            labels.append(child)
            parents.append(parent)
            anchors.append(anchors[parent])
            offsets.append(offsets[parent] + distance)
            origins.append(positions[parent])
            positions.append(position)
    furniture: list[list[tuple[str, tuple[float, float], float]]] = []
    for slot, (label, position, offset) in enumerate(zip(labels, positions, offsets)):
        pieces: list[tuple[str, tuple[float, float], float]] = []
        names = _furniture_set_reference(tables, completion, label, config.max_furniture_per_room, rng)
        quantiles = completion.furniture_distance_m.get(label)
        for name in names:
            radius = 0.0 if quantiles is None else _quantile_loop(quantiles, float(rng.random()))
            angle = 2.0 * math.pi * float(rng.random())
            start = position
            if space is not None:
                room = space.frontier_rooms[anchors[slot]]
                seed = space.space.seed_cells[room]
                if seed is not None:
                    if slot < len(frontier_labels):
                        start = _cell_centre(space.space, seed)
                    start, _ = _walk_reference(space.space, room, start, radius, angle)
                    pieces.append((name, start, offset + math.dist(start, position)))
                    continue
            pieces.append((name, (start[0] + radius * math.cos(angle), start[1] + radius * math.sin(angle)),
                           offset + radius))
        furniture.append(pieces)
    return {"label": labels, "parent": parents, "position": positions, "offset": offsets, "furniture": furniture}


def _unseen_reference(completion: CompletionTables, known: Sequence[str], max_rooms: int | None,
                      rng: np.random.Generator, explored: Sequence[str] = ()) -> list[str]:
    """Step 1's draw written plainly: every room set (of at most ``max_rooms`` rooms; None: any size)
    containing ``known``, weight p(C) H(K | C) A(E | C) (``explored``: the explored rooms' labels),
    those of weight 0 left out, reweighted by ``unseen_room_count[|K|]`` per unseen count; the unseen
    rooms of the drawn set (none without a candidate)."""
    need = Counter(known)
    candidates: list[list[str]] = []
    weights: list[float] = []
    for key, probability in completion.room_sets.items():
        house = Counter(set_labels(key))
        if probability <= 0 or (max_rooms is not None and sum(house.values()) > max_rooms):
            continue
        if not all(house[name] >= count for name, count in need.items()):
            continue
        unseen: list[str] = []
        for name in sorted(house):
            unseen.extend([name] * (house[name] - need[name]))
        ways = 1.0
        for name, count in need.items():
            ways *= math.comb(house[name], count)
        ways /= math.comb(sum(house.values()), len(known))
        for room in explored:  # A(E | C): no unseen room opens onto an explored one
            for name in unseen:
                ways *= 1.0 - completion.adjacent_given_types.get(room, {}).get(name, 0.0)
        if ways <= 0.0:
            continue
        candidates.append(unseen)
        weights.append(probability * ways)
    if not candidates:
        return []
    count_row = completion.unseen_room_count.get(str(len(known)), {})
    given = [count_row.get(str(len(c)), 0.0) for c in candidates]
    if sum(given) > 0:
        # The mass of each unseen count, summed in candidate order (one pass, not one per candidate:
        # a building floor has about a thousand room sets).
        mass: dict[int, float] = {}
        for c, w in zip(candidates, weights):
            mass[len(c)] = mass.get(len(c), 0.0) + w
        weights = [given[i] * weights[i] / mass[len(c)] for i, c in enumerate(candidates)]
    return list(candidates[_draw_index(weights, float(rng.random()))])


def _hang_reference(tables: HallucinationTables, completion: CompletionTables, child: str, members: Sequence[int],
                    labels: Sequence[str], origins: Sequence[tuple[float, float] | None], positions: Sequence,
                    rng: np.random.Generator) -> tuple[int, float, tuple[float, float]]:
    """Step 2 without a map, written plainly, for one unseen room: (parent slot among ``members``,
    distance from it, position), the parent drawn by ``room_adjacency`` (uniformly when all are 0),
    the direction away from the parent's origin (none: uniform)."""
    model = tables.link_model
    weights = [model.room_adjacency.get(labels[m], model.room_type).get(child, 0.0) for m in members]
    if sum(weights) > 0:
        parent = members[_draw_index(weights, float(rng.random()))]
    else:
        parent = members[int(rng.integers(len(members)))]
    distance = _quantile_loop(completion.room_distance_m, float(rng.random()))
    origin, through = origins[parent], positions[parent]
    if origin is None or (origin[0] == through[0] and origin[1] == through[1]):
        angle = 2.0 * math.pi * float(rng.random())
    else:
        base = math.atan2(through[1] - origin[1], through[0] - origin[0])
        angle = base + (2.0 * float(rng.random()) - 1.0) * DIRECTION_SPREAD_RAD
    return parent, distance, (through[0] + distance * math.cos(angle), through[1] + distance * math.sin(angle))


def _furniture_set_reference(tables: HallucinationTables, completion: CompletionTables, label: str, cap: int,
                             rng: np.random.Generator) -> tuple[str, ...]:
    """Step 3's set written plainly: one of ``furniture_sets[label]``'s sets of at most ``cap``
    pieces the tables know, drawn by its probability (none: no piece)."""
    table = completion.furniture_sets.get(label) if cap > 0 else None
    if not table:
        return ()
    sets = [(key, p) for key, p in table.items()
            if p > 0 and len(set_labels(key)) <= cap and all(n in tables.furniture_labels for n in set_labels(key))]
    if not sets:
        return ()
    return set_labels(sets[_draw_index([p for _, p in sets], float(rng.random()))][0])


def _cell_centre(space: UnseenSpace, flat: int) -> tuple[float, float]:
    row, col = divmod(flat, space.shape[1])
    return (space.origin[0] + (col + 0.5) * space.resolution_m, space.origin[1] + (row + 0.5) * space.resolution_m)


_REFERENCE_REGIONS: weakref.WeakKeyDictionary[UnseenSpace, dict[int, list[tuple[float, int]]]] = (
    weakref.WeakKeyDictionary())


def _region_reference(space: UnseenSpace, room: int) -> list[tuple[float, int]]:
    """(geodesic metres, flat cell) of every cell of ``room``'s region, nearest first (listed once
    per space: the slow twin is slow in its loops, not in repeating them)."""
    regions = _REFERENCE_REGIONS.setdefault(space, {})
    if room not in regions:
        cells = []
        for flat in range(space.owner.size):
            if int(space.owner.flat[flat]) == room:
                cells.append((float(space.distance_m.flat[flat]), flat))
        regions[room] = sorted(cells)
    return regions[room]


def _place_on_map_reference(tables: HallucinationTables, completion: CompletionTables, space: FrontierSpace, child: str,
                            labels: list[str], parents: list[int], positions: list, offsets: list[float],
                            anchors: list[int], claimed: list[tuple[float, float]], geodesic: list[float],
                            rng: np.random.Generator) -> None:
    """One unseen room placed on the map, written plainly (module doc, *On a map*)."""
    gap = _quantile_loop(completion.room_distance_m, BEHIND_DOORWAY_QUANTILE)
    open_slots = []
    for slot in range(len(labels)):
        room = space.frontier_rooms[anchors[slot]]
        if space.space.seed_cells[room] is None:
            continue
        region = _region_reference(space.space, room)
        if region and region[-1][0] >= geodesic[slot] + gap:
            open_slots.append(slot)
    parent_u, distance_u, cell_u = float(rng.random()), float(rng.random()), float(rng.random())
    if not open_slots:
        return
    weights = [tables.link_model.room_adjacency.get(labels[s], tables.link_model.room_type).get(child, 0.0)
               for s in open_slots]
    if sum(weights) > 0:
        parent = open_slots[_draw_index(weights, parent_u)]
    else:
        parent = open_slots[min(int(parent_u * len(open_slots)), len(open_slots) - 1)]
    wanted = geodesic[parent] + _quantile_loop(completion.room_distance_m, distance_u)
    available = []
    region = _region_reference(space.space, space.frontier_rooms[anchors[parent]])
    nearest = bisect_left(region, (geodesic[parent] + gap, -1))  # the cells nearer are the parent's own floor
    for distance, flat in region[nearest:]:
        x, y = _cell_centre(space.space, flat)
        if all(math.hypot(x - cx, y - cy) >= gap for cx, cy in claimed):
            available.append((distance, (x, y)))
    if not available:
        return
    ring = [cell for cell in available if abs(cell[0] - wanted) <= RING_HALF_WIDTH_M]
    if ring:
        distance, position = ring[min(int(cell_u * len(ring)), len(ring) - 1)]
    else:
        distance, position = min(available, key=lambda cell: abs(cell[0] - wanted))
    claimed.append(position)
    geodesic.append(distance)
    labels.append(child)
    parents.append(parent)
    anchors.append(anchors[parent])
    offsets.append(offsets[parent] + math.dist(position, positions[parent]))
    positions.append(position)


def _walk_reference(space: UnseenSpace, room: int, start: tuple[float, float], radius: float,
                    angle: float) -> tuple[tuple[float, float], float]:
    """(position, metres walked) of a piece walking from ``start``: ``RAY_STEP_M`` steps toward
    ``angle``, up to ``radius``, stopping before the first point off ``room``'s free region."""
    here, walked = start, 0.0
    step = 0
    while walked < radius:
        step += 1
        along = min(step * RAY_STEP_M, radius)
        point = (start[0] + along * math.cos(angle), start[1] + along * math.sin(angle))
        if space.owner_of(point) != room:
            break
        here, walked = point, along
    return here, walked
