"""The ``fitted`` hallucination: completions drawn from the joint tables the data set has
(``prophec_msgs_py.completion_model.CompletionTables``), conditioned on what is known.

Why not the ``independent`` model (``hallucination.hallucinate``): it draws a piece count, then each
piece's type on its own, and room types one by one off their parent, so it imagines two fridges in a
kitchen, which the data never holds, and repeats a room type of the house in over half of its
unseen rooms against a fifth in the data (a second kitchen; ``prophec_hallucination_check``). Here
one completion is drawn so (``room_sets`` is smoothed, so a second kitchen keeps the small mass its
type share gives it):

1. *Unseen rooms.* Candidates: the sets of ``room_sets`` that contain every known room (explored or
   not) and hold at most ``PlannerConfig.max_rooms`` rooms; a candidate C leaves u(C) = |C| - |K|
   rooms unseen. Each candidate's prior ``p(C)`` (``room_sets``) is multiplied by the chance that
   |K| rooms picked at random from C have exactly the known types, ``H(K | C) = prod_t binom(c_t, k_t)
   / binom(|C|, |K|)`` (a house with two bedrooms shows "a bedroom" more often than one with one).
   An unseen room is no neighbour of an explored room (entering a room shows its doorways), so each
   candidate is also multiplied by ``A(E | C) = prod over unseen rooms u and explored rooms e of
   (1 - adjacent_given_types[type e][type u])`` (doorways taken as independent; a pair the table
   lacks, or tables without it, count 1): a bathroom is rarely unseen from a bedroom it usually
   opens onto, often from a living room. Write ``w(C) = p(C) H(K | C) A(E | C)``; a candidate with
   ``w(C) = 0`` is none.
   The number u is drawn from ``unseen_room_count[|K|]`` restricted to the u the candidates offer,
   then C among the candidates of that u in proportion to ``w(C)``: weight
   ``P(u | |K|) w(C) / sum of w over the candidates of u``. (Without a row for |K|, or when it
   offers none of those u: weight ``w(C)``.) The unseen rooms are C minus the known
   rooms. No candidate (a house unlike the data): no unseen room. No frontier room: none either
   (nothing to hang one off).
2. *Where they hang.* In a random order, each unseen room picks its parent among the frontier rooms
   and the unseen rooms placed before it, with weight ``room_adjacency[parent type][its type]``
   (uniform when every weight is 0). It lies behind the doorway that leads to it: at a distance drawn
   from ``room_distance_m`` from its parent, in a direction away from what is seen (for a frontier
   parent: from the centre of the explored rooms through the parent; for an unseen parent: from the
   grandparent through it), spread uniformly by +-``DIRECTION_SPREAD_RAD``; with no such direction
   (nothing explored), uniform. The path offset grows by that distance.
3. *Furniture.* Every frontier and unseen room gets one furniture multiset from
   ``furniture_sets[its type]`` among the sets of at most ``PlannerConfig.max_furniture_per_room``
   pieces (a type the tables lack: none). Each piece lies at a distance drawn from
   ``furniture_distance_m[room type]`` from its room's position, in a uniform direction: inside the
   room's extent as the data's furniture fills it.

*On a map* (the decision's ``SearchState.maps`` has a grid for the robot's floor: a
``unseen_space.FrontierSpace``). Without a map the positions above come from the data's distance
statistics alone and land inside walls, outside the house or on explored rooms; with one they use
the map's free space not yet seen, split among the known rooms geodesically (``unseen_space``):

2'. An unseen room can only hang off a slot whose region (a frontier room's, or for an unseen room
    its anchor's) holds cells at least ``offset + gap`` geodesic metres away, ``gap`` the
    ``BEHIND_DOORWAY_QUANTILE`` quantile of ``room_distance_m`` (nearer cells are still the parent's
    own floor); the parent is drawn among those slots as above. A frontier room with no such cells
    is closed (no doorway to unseen space): no unseen room hangs there, which is map knowledge, not
    a sampling gap; with no open slot at all the room is left out. The room takes a cell of that
    region, at least ``gap`` from every earlier imagined room of the completion, drawn uniformly
    among those whose geodesic distance (from the anchor's stand point, through the doorways) is
    within ``RING_HALF_WIDTH_M`` of the parent's geodesic distance plus the distance drawn from
    ``room_distance_m`` (the nearest such distance if none is; every cell taken: the room is left
    out). So the geodesic decides where the room lies; its offset stays the straight line from its
    parent's position, the length ``completion_graph.to_scene_graph``'s edge gives it, so that the
    planner, the reference planner and the completed scene graph measure one completion alike (an
    edge of the scene-graph contract carries no length of its own).
3'. Each piece walks from its room's cell (a frontier room's: its stand point's cell) in the drawn
    direction, up to the radius drawn from ``furniture_distance_m``, in ``RAY_STEP_M`` steps, and
    stops on the last point still on free floor of the room's region: never on a wall, never in a
    seen room's region. Its offset grows by its straight distance from the room's position (the
    completed graph's edge). A frontier room whose stand point is off the map keeps the map-less
    furniture rule.

The draws are the map-less ones (same counts from the same ``rng``), so a grid changes where things
are, not the stream. Without a grid nothing above applies: the completion is the map-less one, bit
for bit.

Buildings (a ``FloorLayout``) keep the ``independent`` floor path: the fitted tables are per house
(``fitted_floors`` completes them floor by floor instead: ``fitted_floor_hallucination``).
A link model without completion tables (hand-written models) also falls back to ``independent``.

``hallucinate_fitted`` is the sampler the planner runs (compiled tables, cached per known-room
multiset); ``fitted_hallucination_reference.hallucinate_fitted_reference`` is its slow twin,
explicit loops over the JSON tables (and over the map's cells), which ``test_fitted_hallucination``
compares with it in distribution, with and without a map.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np

from prophec_msgs_py.completion_model import CompletionTables, set_labels
from prophec_msgs_py.search import PlannerConfig
from prophec_planner.hallucination import Completion, HallucinationError, HallucinationTables, _cdf, shared_offsets
from prophec_planner.unseen_space import FrontierSpace, Region

#: Half-width (radians) of the spread of an unseen room's direction around "away from the seen part".
DIRECTION_SPREAD_RAD = math.pi / 2
#: On a map: quantile of ``room_distance_m`` below which no imagined room sits from its parent (or
#: from an earlier imagined room): 95 % of the data's adjacent rooms lie at least that far apart, so
#: nearer cells are still the parent's own floor (in the fitted tables: 4.3 m).
BEHIND_DOORWAY_QUANTILE = 0.05
#: On a map: an imagined room takes a cell whose geodesic distance is within this many metres of the
#: drawn one (two merged cells, ``unseen_space.UNSEEN_CELL_M``); the nearest distance if none is.
RING_HALF_WIDTH_M = 0.2
#: On a map: furniture walks from its room's cell in steps of this many metres (half a merged cell,
#: so a step never jumps over a wall one cell thick).
RAY_STEP_M = 0.05


def completion_tables(tables: HallucinationTables) -> CompletionTables | None:
    """The fitted joint tables of the link model behind ``tables`` (None: hand-written model)."""
    return tables.link_model.completion


class FittedTables:
    """``CompletionTables`` compiled against a ``HallucinationTables``' rows and columns.

    Room sets become a (sets, room rows) count matrix; furniture sets per (row, cap) lists of column
    arrays with a CDF; distance quantiles arrays. Conditional rows are cached per key."""

    def __init__(self, tables: HallucinationTables, completion: CompletionTables) -> None:
        self.tables = tables
        self.completion = completion
        names, counts = room_set_matrix(completion)
        columns = [tables.row(name) for name in names]  # rows for every room type of the sets (grows the table)
        self._set_rows = len(tables.room_labels)
        matrix = np.zeros((counts.shape[0], self._set_rows), dtype=int)
        matrix[:, columns] = counts
        self.room_set_counts = matrix
        self.room_set_sizes = matrix.sum(axis=1)
        largest = int(self.room_set_sizes.max(initial=0)) + 1
        #: binomial[n, k] = C(n, k) as floats, n, k up to the largest set.
        self._binomial = np.array([[math.comb(n, k) for k in range(largest)] for n in range(largest)], dtype=float)
        self.room_set_p = np.array(list(completion.room_sets.values()), dtype=float)
        self.room_quantiles = np.array(completion.room_distance_m, dtype=float)
        self.room_quantile_list: list[float] = list(completion.room_distance_m)
        self._adjacency_rows: list[list[float]] | None = None
        self._quantile_table: np.ndarray | None = None
        self._unseen_cache: dict[tuple[tuple[int, ...], int, tuple[int, ...]],
                                 tuple[Sequence[list[int]], list[float]] | None] = {}
        self._furniture_cache: dict[tuple[int, int], tuple[list[np.ndarray], list[float]] | None] = {}
        self._distance_cache: dict[int, np.ndarray | None] = {}
        self._column = {name: j for j, name in enumerate(tables.furniture_labels)}

    def unseen_rooms(self, known_rows: Sequence[int], max_rooms: int,
                     explored_rows: Sequence[int] = ()) -> tuple[Sequence[list[int]], list[float]] | None:
        """(unseen-room row lists, CDF) over the room sets that contain ``known_rows`` (step 1;
        ``explored_rows``: the explored ones among them, whose neighbours are all known)."""
        known = tuple(sorted(known_rows))
        explored = tuple(sorted(explored_rows))
        key = (known, max_rooms, explored)
        if key not in self._unseen_cache:
            self._unseen_cache[key] = self._unseen(known, max_rooms, explored)
        return self._unseen_cache[key]

    def _not_adjacent_log(self, explored: tuple[int, ...]) -> np.ndarray:
        """Per room row u: sum over ``explored`` rows e of log(1 - adjacent_given_types[e][u])."""
        table = self.completion.adjacent_given_types
        labels = self.tables.room_labels
        out = np.zeros(self._set_rows)
        for e in explored:
            row = table.get(labels[e], {}) if e < len(labels) else {}
            for u in range(self._set_rows):
                share = row.get(labels[u], 0.0)
                out[u] += math.log(1.0 - share) if share < 1.0 else -math.inf
        return out

    def _unseen(self, known: tuple[int, ...], max_rooms: int,
                explored: tuple[int, ...] = ()) -> tuple[Sequence[list[int]], list[float]] | None:
        if any(r >= self._set_rows for r in known):
            return None
        need = np.bincount(np.array(known, dtype=int), minlength=self._set_rows)
        fits = (self.room_set_counts >= need).all(axis=1) & (self.room_set_sizes <= max_rooms)
        chosen = np.flatnonzero(fits & (self.room_set_p > 0))
        if chosen.size == 0:
            return None
        rest = self.room_set_counts[chosen] - need
        p = self.room_set_p[chosen] * self._ways(chosen, need, len(known))
        if explored:
            penalty = self._not_adjacent_log(explored)
            with np.errstate(invalid="ignore"):
                p = p * np.exp(np.where(rest > 0, rest * penalty, 0.0).sum(axis=1))
            keep = p > 0  # a type that always opens onto an explored room's type cannot be unseen
            if not keep.any():
                return None
            rest, p = rest[keep], p[keep]
        unseen = rest.sum(axis=1)
        row = self.completion.unseen_room_count.get(str(len(known)), {})
        given = np.array([row.get(str(u), 0.0) for u in unseen.tolist()])
        if given.sum() > 0:
            mass = np.bincount(unseen, weights=p)
            p = given * p / mass[unseen]
        return self._unseen_lists(rest), _cdf(p).tolist()

    def _ways(self, chosen: np.ndarray, need: np.ndarray, known: int) -> np.ndarray:
        """``H(K | C)`` of the ``chosen`` sets for the known-room counts ``need`` (``known`` rooms),
        as array operations: the smoothed tables hold every multiset up to the largest house."""
        counts = self.room_set_counts[chosen]
        present = np.flatnonzero(need)
        return (np.prod(self._binomial[counts[:, present], need[present]], axis=1)
                / self._binomial[self.room_set_sizes[chosen], known])

    def _unseen_lists(self, rest: np.ndarray) -> Sequence[list[int]]:
        """The unseen-room row list of every candidate set (``rest``: its unseen count per row),
        built only for the set drawn."""
        return UnseenLists(rest)

    def furniture_sets(self, row: int, cap: int) -> tuple[list[np.ndarray], list[float]] | None:
        """(furniture column arrays, CDF) of ``furniture_sets[row type]`` with at most ``cap`` pieces."""
        key = (row, cap)
        if key not in self._furniture_cache:
            found = None
            table = self.completion.furniture_sets.get(self.tables.room_labels[row]) if cap > 0 else None
            if table:
                sets, p = [], []
                for set_key, probability in table.items():
                    names = set_labels(set_key)
                    if len(names) <= cap and probability > 0 and all(n in self._column for n in names):
                        sets.append(np.array([self._column[n] for n in names], dtype=int))
                        p.append(probability)
                if sets:
                    found = (sets, _cdf(np.array(p)).tolist())
            self._furniture_cache[key] = found
        return self._furniture_cache[key]

    def adjacency_rows(self) -> list[list[float]]:
        """``tables``' adjacency probabilities as Python lists (rebuilt when rows were added)."""
        if self._adjacency_rows is None or len(self._adjacency_rows) != len(self.tables.room_labels):
            self._adjacency_rows = self.tables._adjacency_p.tolist()
        return self._adjacency_rows

    def furniture_quantile_table(self) -> np.ndarray:
        """(rows, QUANTILE_COUNT) furniture-distance quantiles per table row (zeros: no furniture)."""
        rows = len(self.tables.room_labels)
        if self._quantile_table is None or self._quantile_table.shape[0] != rows:
            table = np.zeros((rows, self.room_quantiles.size))
            for row in range(rows):
                quantiles = self.furniture_quantiles(row)
                if quantiles is not None:
                    table[row] = quantiles
            self._quantile_table = table
        return self._quantile_table

    def furniture_quantiles(self, row: int) -> np.ndarray | None:
        if row not in self._distance_cache:
            values = self.completion.furniture_distance_m.get(self.tables.room_labels[row])
            self._distance_cache[row] = None if values is None else np.array(values, dtype=float)
        return self._distance_cache[row]


def room_set_matrix(completion: CompletionTables) -> tuple[list[str], np.ndarray]:
    """(room types, sets x types count matrix) of ``completion.room_sets``, in the table's key order;
    parsed once per tables object and kept on it: the smoothed table holds thousands of sets, and
    every planner compiles it against its own rows."""
    parsed = getattr(completion, "_room_set_matrix", None)
    if parsed is None:
        labels = [set_labels(key) for key in completion.room_sets]
        names = sorted({name for names in labels for name in names})
        column = {name: j for j, name in enumerate(names)}
        counts = np.zeros((len(labels), len(names)), dtype=int)
        for i, row in enumerate(labels):
            for name in row:
                counts[i, column[name]] += 1
        counts.setflags(write=False)
        parsed = (names, counts)
        object.__setattr__(completion, "_room_set_matrix", parsed)  # a cache, not a field of the tables
    return parsed


class UnseenLists(Sequence[list[int]]):
    """The unseen-room row lists of the candidate sets, each built when it is read."""

    def __init__(self, rest: np.ndarray) -> None:
        self._rest = rest
        self._rows = np.arange(rest.shape[1])

    def __len__(self) -> int:
        return int(self._rest.shape[0])

    def __getitem__(self, index):  # type: ignore[override]
        return np.repeat(self._rows, self._rest[index]).tolist()


def fitted_tables(tables: HallucinationTables) -> FittedTables | None:
    """The compiled fitted tables of ``tables`` (built once, kept on it), or None without them."""
    completion = completion_tables(tables)
    if completion is None:
        return None
    compiled = getattr(tables, "_fitted", None)
    if compiled is None or compiled.completion is not completion:
        compiled = FittedTables(tables, completion)
        tables._fitted = compiled  # type: ignore[attr-defined]
    return compiled


def _away_angle(origin: tuple[float, float] | None, through: Sequence[float]) -> float | None:
    if origin is None:
        return None
    dx, dy = through[0] - origin[0], through[1] - origin[1]
    if dx == 0.0 and dy == 0.0:
        return None
    return math.atan2(dy, dx)


def _pick_parent(weights: Sequence[float], u: float) -> int:
    """Index a uniform ``u`` picks among candidate parents, in proportion to ``weights`` (step 2;
    uniformly when every weight is 0)."""
    total = sum(weights)
    if total > 0:
        running, target = 0.0, u * total
        for i, w in enumerate(weights):
            running += w
            if target < running:
                return i
        return len(weights) - 1
    return min(int(u * len(weights)), len(weights) - 1)


def _behind(origin: tuple[float, float] | None, through: Sequence[float], distance: float,
            angle_u: float) -> tuple[float, float]:
    """Position ``distance`` metres from ``through``, away from ``origin`` spread by
    +-``DIRECTION_SPREAD_RAD`` (``angle_u`` uniform; no direction away: a uniform direction)."""
    base = _away_angle(origin, through)
    angle = 2.0 * math.pi * angle_u if base is None else base + (2.0 * angle_u - 1.0) * DIRECTION_SPREAD_RAD
    px, py = through
    return (px + distance * math.cos(angle), py + distance * math.sin(angle))


def hallucinate_fitted(
    compiled: FittedTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_room_rows: Sequence[int],
    config: PlannerConfig,
    rng: np.random.Generator,
    seen_centre: tuple[float, float] | None = None,
    space: FrontierSpace | None = None,
    explored_room_rows: Sequence[int] = (),
) -> Completion:
    """One fitted completion (module doc) hanging off the frontier rooms.

    ``known_room_rows``: table rows of every room in the observed graph (``explored_room_rows``:
    those of its explored rooms, a sub-multiset; none: no ``A(E | C)`` factor); ``seen_centre``: mean
    position of the explored rooms (None: nothing explored, directions uniform); ``space``: the
    map's unseen space (None: no grid, positions as the module doc's steps 2-3 say; else as its
    *On a map* section says)."""
    frontier_rows = np.asarray(frontier_rows, dtype=int)
    frontier_positions = np.asarray(frontier_positions, dtype=float).reshape(-1, 2)
    k = frontier_rows.size
    _check_inputs(k, frontier_positions, known_room_rows)
    slot_parent = [-1] * k
    slot_row = frontier_rows.tolist()
    slot_offset = [0.0] * k
    slot_anchor = list(range(k))
    slot_position = [tuple(p) for p in frontier_positions.tolist()]
    slot_origin: list[tuple[float, float] | None] = [seen_centre] * k
    if k:
        distribution = compiled.unseen_rooms(known_room_rows, config.max_rooms, explored_room_rows)
        if distribution is not None:
            lists, cdf = distribution
            unseen = lists[bisect_right(cdf, rng.random())]
            if unseen:
                order = rng.permutation(len(unseen)).tolist()
                adjacency = compiled.adjacency_rows()
                quantiles = compiled.room_quantile_list
                draws = rng.random((len(unseen), 3)).tolist()
                children = [unseen[i] for i in order]
                if space is not None:
                    _place_on_map(compiled, space, children, draws, slot_parent, slot_row, slot_offset, slot_anchor,
                                  slot_position)
                    children = []
                for child, (parent_u, distance_u, angle_u) in zip(children, draws):
                    parent = _pick_parent([adjacency[r][child] if child < len(adjacency[r]) else 0.0 for r in slot_row],
                                          parent_u)
                    distance = _quantile_loop(quantiles, distance_u)
                    slot_parent.append(parent)
                    slot_row.append(child)
                    slot_offset.append(slot_offset[parent] + distance)
                    slot_anchor.append(slot_anchor[parent])
                    slot_origin.append(slot_position[parent])
                    slot_position.append(_behind(slot_origin[parent], slot_position[parent], distance, angle_u))
    slots = len(slot_row)
    columns_per_slot: list[np.ndarray] = []
    for row, u in zip(slot_row, rng.random(slots).tolist()):
        found = compiled.furniture_sets(row, config.max_furniture_per_room)
        columns_per_slot.append(_EMPTY_INT if found is None else found[0][bisect_right(found[1], u)])
    counts = [c.size for c in columns_per_slot]
    furniture_slot = np.repeat(np.arange(slots), counts)
    pieces = furniture_slot.size
    positions = np.array(slot_position, dtype=float).reshape(-1, 2)
    offsets = np.array(slot_offset)
    if pieces:
        draws = rng.random((pieces, 2))
        table = compiled.furniture_quantile_table()
        piece_rows = np.array(slot_row)[furniture_slot]
        scaled = draws[:, 0] * (table.shape[1] - 1)
        low = np.minimum(scaled.astype(int), table.shape[1] - 2)
        flat = piece_rows * table.shape[1] + low
        lower, upper = table.ravel()[flat], table.ravel()[flat + 1]
        radius = lower + (upper - lower) * (scaled - low)
        angle = (2.0 * math.pi) * draws[:, 1]
        if space is None:
            furniture_pos = positions[furniture_slot] + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        else:
            furniture_pos, radius = _furniture_on_map(space, k, slot_anchor, positions, furniture_slot, radius, angle)
        furniture_offset = offsets[furniture_slot] + radius
        columns = np.concatenate(columns_per_slot)
    else:
        furniture_pos, furniture_offset, columns = np.zeros((0, 2)), np.zeros(0), _EMPTY_INT
    return _assemble(k, slot_parent, slot_row, offsets, slot_anchor, positions, furniture_slot, columns,
                     furniture_pos, furniture_offset)


def _gap_m(compiled: FittedTables) -> float:
    """Nearest an imagined room sits to its parent or another imagined room on a map (metres)."""
    return _quantile_loop(compiled.room_quantile_list, BEHIND_DOORWAY_QUANTILE)


def _slot_region(space: FrontierSpace, slot_anchor: list[int], slot: int) -> int:
    """Room index (in ``space.space.rooms``) whose region holds ``slot``'s imagined nodes."""
    return space.frontier_rooms[slot_anchor[slot]]


def _place_on_map(compiled: FittedTables, space: FrontierSpace, children: list[int], draws: list[list[float]],
                  slot_parent: list[int], slot_row: list[int], slot_offset: list[float], slot_anchor: list[int],
                  slot_position: list[tuple[float, float]]) -> None:
    """Step 2 on a map (module doc, *On a map*): appends the placed unseen rooms to the slot lists."""
    unseen_space = space.space
    adjacency = compiled.adjacency_rows()
    quantiles = compiled.room_quantile_list
    gap = _gap_m(compiled)
    claimed: list[tuple[float, float]] = []
    geodesic = [0.0] * len(slot_row)  # metres from the anchor's stand point through the doorways
    for child, (parent_u, distance_u, cell_u) in zip(children, draws):
        regions = [unseen_space.region(_slot_region(space, slot_anchor, s)) if unseen_space.seed_cells[
            _slot_region(space, slot_anchor, s)] is not None else None for s in range(len(slot_row))]
        open_slot = [r is not None and r.farthest_m >= geodesic[s] + gap for s, r in enumerate(regions)]
        if not any(open_slot):
            continue  # no unseen free space behind any slot: the map holds no room more
        weights = [adjacency[r][child] if child < len(adjacency[r]) and ok else 0.0
                   for r, ok in zip(slot_row, open_slot)]
        total = sum(weights)
        if total > 0:
            running, target = 0.0, parent_u * total
            parent = max(i for i, w in enumerate(weights) if w > 0)  # the last open one if rounding runs past
            for i, w in enumerate(weights):
                running += w
                if w > 0 and target < running:
                    parent = i
                    break
        else:
            allowed = [s for s, ok in enumerate(open_slot) if ok]
            parent = allowed[min(int(parent_u * len(allowed)), len(allowed) - 1)]
        region = regions[parent]
        assert region is not None
        distance = _quantile_loop(quantiles, distance_u)
        cell = _pick_cell(region, geodesic[parent] + gap, geodesic[parent] + distance, claimed, gap, cell_u)
        if cell is None:
            continue  # every cell behind that parent is taken by an earlier imagined room
        position = (float(region.x_m[cell]), float(region.y_m[cell]))
        claimed.append(position)
        geodesic.append(float(region.distance_m[cell]))
        px, py = slot_position[parent]
        slot_parent.append(parent)
        slot_row.append(child)
        slot_offset.append(slot_offset[parent] + math.hypot(position[0] - px, position[1] - py))
        slot_anchor.append(slot_anchor[parent])
        slot_position.append(position)


def _pick_cell(region: Region, nearest_m: float, wanted_m: float, claimed: list[tuple[float, float]], gap: float,
               u: float) -> int | None:
    """Index (in ``region``) of the cell an imagined room takes: among the cells at least
    ``nearest_m`` away and ``gap`` from every ``claimed`` position, one drawn uniformly (``u``) of
    those within ``RING_HALF_WIDTH_M`` of ``wanted_m``, else the one nearest that distance."""
    start = int(np.searchsorted(region.distance_m, nearest_m, side="left"))
    if start >= region.distance_m.size:
        return None
    distance = region.distance_m[start:]
    available = np.ones(distance.size, dtype=bool)
    for x, y in claimed:
        available &= (region.x_m[start:] - x) ** 2 + (region.y_m[start:] - y) ** 2 >= gap * gap
    if not available.any():
        return None
    ring = np.flatnonzero(available & (np.abs(distance - wanted_m) <= RING_HALF_WIDTH_M))
    if ring.size:
        return start + int(ring[min(int(u * ring.size), ring.size - 1)])
    misses = np.where(available, np.abs(distance - wanted_m), math.inf)
    return start + int(np.argmin(misses))  # ties: the nearer cell


def _furniture_on_map(space: FrontierSpace, k: int, slot_anchor: list[int], positions: np.ndarray,
                      furniture_slot: np.ndarray, radius: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 3 on a map: (positions, straight metres from the room's position) of the pieces. Each walks from
    its room's cell (a frontier room's: its stand point's) toward the drawn direction and radius in
    ``RAY_STEP_M`` steps, and stops on the last point still on free floor of the room's region."""
    unseen_space = space.space
    width = unseen_space.shape[1]
    res = unseen_space.resolution_m
    slots = positions.shape[0]
    start = positions.copy()
    region = np.array([_slot_region(space, slot_anchor, s) for s in range(slots)], dtype=int)
    on_map = np.ones(slots, dtype=bool)
    for s in range(k):
        seed = unseen_space.seed_cells[region[s]]
        if seed is None:
            on_map[s] = False  # a frontier room off the map: the map-less placement
        else:
            start[s] = (unseen_space.origin[0] + (seed % width + 0.5) * res,
                        unseen_space.origin[1] + (seed // width + 0.5) * res)
    steps = int(math.ceil(float(radius.max()) / RAY_STEP_M)) if radius.size else 0
    along = np.minimum(np.arange(steps + 1)[None, :] * RAY_STEP_M, radius[:, None])  # (pieces, steps + 1)
    origin = start[furniture_slot]
    xs = origin[:, :1] + along * np.cos(angle)[:, None]
    ys = origin[:, 1:] + along * np.sin(angle)[:, None]
    cols = np.floor((xs - unseen_space.origin[0]) / res).astype(int)
    rows = np.floor((ys - unseen_space.origin[1]) / res).astype(int)
    height = unseen_space.shape[0]
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    owner = np.where(inside, unseen_space.owner.ravel()[np.where(inside, rows * width + cols, 0)], -1)
    keep = np.cumprod(owner == region[furniture_slot][:, None], axis=1).astype(bool)
    last = np.maximum(keep.sum(axis=1) - 1, 0)
    picked = np.arange(radius.size)
    out = np.column_stack([xs[picked, last], ys[picked, last]])
    free_walk = origin + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    out = np.where(on_map[furniture_slot][:, None], out, free_walk)
    rooms = positions[furniture_slot]
    return out, np.hypot(out[:, 0] - rooms[:, 0], out[:, 1] - rooms[:, 1])


def _check_inputs(k: int, frontier_positions: np.ndarray, known_room_rows: Sequence[int]) -> None:
    if frontier_positions.shape[0] != k:
        raise HallucinationError(f"{k} frontier rows but {frontier_positions.shape[0]} positions")
    if len(known_room_rows) < k:
        raise HallucinationError(f"known_room_rows ({len(known_room_rows)} rooms) is below the frontier size ({k})")


def _assemble(k: int, slot_parent: list[int], slot_row: list[int], offsets: np.ndarray, slot_anchor: list[int],
              positions: np.ndarray, furniture_slot: np.ndarray, columns: np.ndarray, furniture_pos: np.ndarray,
              furniture_offset: np.ndarray, slot_level: Sequence[int] | None = None,
              slot_relation: Sequence[int] | None = None) -> Completion:
    """The ``Completion`` arrays (hallucinated rooms first, in slot order, then furniture); in a
    building also each slot's floor level and relation to its parent."""
    slots = len(slot_row)
    rooms = slots - k
    rows = np.array(slot_row, dtype=int)
    anchors = np.array(slot_anchor, dtype=int)
    shared = np.zeros((slots + 1, slots + 1))
    if rooms:
        shared[k:slots, k:slots] = shared_offsets(slot_parent, offsets, k)
    room_slots = np.arange(k, slots)
    return Completion(
        is_room=np.arange(rooms + furniture_slot.size) < rooms,
        room_row=np.concatenate([rows[k:], rows[furniture_slot]]).astype(int),
        furniture_col=np.concatenate([np.full(rooms, -1), columns]).astype(int),
        anchor=np.concatenate([anchors[k:], anchors[furniture_slot]]).astype(int),
        offset=np.concatenate([offsets[k:], furniture_offset]),
        slot=np.concatenate([room_slots, furniture_slot]).astype(int),
        positions=np.vstack([positions[k:], furniture_pos]).reshape(-1, 2),
        slot_parent=np.array(slot_parent, dtype=int),
        slot_row=rows,
        slot_shared=shared,
        slot_level=None if slot_level is None else np.array(slot_level, dtype=int),
        slot_relation=None if slot_relation is None else np.array(slot_relation, dtype=int),
    )


_EMPTY_INT = np.zeros(0, dtype=int)
_EMPTY_INT.setflags(write=False)


# -- draws shared with the slow twins (``fitted_hallucination_reference``, ``fitted_floor_hallucination``) --


def _draw_index(probabilities: Sequence[float], u: float) -> int:
    """Index of the outcome a uniform ``u`` lands on, walking the cumulative sum."""
    total = sum(probabilities)
    running = 0.0
    for i, p in enumerate(probabilities):
        running += p / total
        if u < running:
            return i
    return len(probabilities) - 1


def _quantile_loop(quantiles: Sequence[float], u: float) -> float:
    position = u * (len(quantiles) - 1)
    low = int(position)
    if low >= len(quantiles) - 1:
        return float(quantiles[-1])
    return quantiles[low] + (quantiles[low + 1] - quantiles[low]) * (position - low)
