"""Grid geodesics between stand points, computed when the map arrives and reused by every decision.

A ``GeodesicTable`` belongs to one ``PlannerMaps`` (by digest, ``tables_for``: one per map, reused by
every episode on it). It holds, per floor, the shortest octile metres between every pair of cells it
was told about (known leaves' stand points, rooms' doorways, the robot; a building's stairs and
lifts from the start), on the fields of ``geodesic_fields`` (one provider per grid and merged cell).

Two ways in. ``add_points`` (the planner node's worker, when the map arrives and as leaves are
revealed) computes each point's full field, so that it becomes a *hub*: the metres from any later
point to it are a look-up in its field (the grid graph is undirected). ``matrix`` (a decision) adds
the cells it lacks cheaply: the metres to a hub are looked up; to a known cell without a field, one
Dijkstra from the added cell bounded by the longest of those metres (an upper bound through a hub:
d(a, b) <= d(a, h) + d(h, b)), which inside its radius gives exactly the full field's values. So
right after a reveal a decision runs at most one small search per revealed leaf (the others in its
room), never a field over the whole plan; a search that would spread over most of the plan is
computed full instead and kept as a hub. Where no hub exists (the first decision on a map nobody
prepared) the first cell's full field is computed.

Floors: points on different floors (or on one floor through another) are joined through the
portals (``PlannerMaps.portals``: stairs and lifts with their transition costs): a small graph over
the portal ends, its edges the same-floor geodesics between them and the transitions, all-pairs
Dijkstra once per table; then d(a, b) = min over portal ends p of a's floor and q of b's floor of
d(a, p) + P(p, q) + d(q, b), and the direct same-floor length. This is exact: a route through the
layered grid splits at the portals it uses into single-floor pieces. ``plain_distance`` in the
tests (one heapq Dijkstra over every cell of every floor plus the portal links) is the slow twin.

Threads: the worker computes a field outside every lock and enters it under the table's lock (a
look-up per known cell); a decision adds its cells under that lock, so it waits at most for the
worker's entry, never for its Dijkstra.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from collections.abc import Iterable, Sequence

import numpy as np
from prophec_msgs_py.scene_graph import NodeClass, Point, SceneGraph

from prophec_planner.geodesic_fields import MIN_CELL_M, FieldGrid, field_grid, forget_fields, merge_factor
from prophec_planner.planner_maps import PlannerMaps

LOG = logging.getLogger(__name__)

#: Tables kept (one per map digest; oldest forgotten first): the maps of the episodes in flight.
MAX_TABLES = 4

#: Sources per Dijkstra call at most: each returns a dense row of metres per cell (8 bytes a cell), so
#: 16 sources on a 400 x 400 data-set plan hold 20 MB at once, not hundreds.
MAX_BATCH_SOURCES = 16

#: A bounded search whose radius reaches this share of the plan's extent (its diagonal, metres) is
#: computed full instead and kept as a hub: it would visit most cells anyway.
FULL_SEARCH_SHARE = 0.5
#: First radius of a bounded search: this many times the farthest straight line to a cell it must
#: reach, plus a margin (metres) for the way round a wall; doubled until every such cell is reached.
SEARCH_GUESS_FACTOR = 1.5
SEARCH_GUESS_MARGIN_M = 1.0
#: Relative slack on a bound through a hub: its two looked-up metres are summed in another order
#: than the search sums the same path, so the search's value may exceed it by rounding.
_BOUND_SLACK = 1e-9

#: A point a table measures from: (floor id, or ``SINGLE_FLOOR`` None; map-frame metres).
FloorPoint = tuple[str | None, Point]


class _FloorTable:
    """One floor's known cells and the metres between every two of them."""

    def __init__(self, fields: FieldGrid) -> None:
        self.fields = fields
        self.slot: dict[int, int] = {}  # flat cell -> row/column of ``metres``
        self.cells: list[int] = []
        self.metres = np.zeros((0, 0))

    def enter(self, cell: int, row: np.ndarray) -> None:
        """Add ``cell`` with its metres ``row`` to every known cell (in ``cells`` order)."""
        size, count = self.metres.shape[0], len(self.cells)
        if count + 1 > size:
            bigger = np.full((max(count + 1, 2 * size), max(count + 1, 2 * size)), math.nan)
            bigger[:size, :size] = self.metres
            self.metres = bigger
        self.slot[cell] = count
        self.cells.append(cell)
        self.metres[count, :count] = row
        self.metres[:count, count] = row
        self.metres[count, count] = 0.0


class GeodesicTable:
    """Geodesic metres between stand points of one ``PlannerMaps`` (see the module doc)."""

    def __init__(self, maps: PlannerMaps, min_cell_m: float = MIN_CELL_M) -> None:
        """``min_cell_m``: the merged cell the fields are computed on (``geodesic_fields.merge_factor``;
        the benchmark measures coarser cells)."""
        self.digest = maps.digest
        self.floors: dict[str | None, _FloorTable] = {
            f: _FloorTable(field_grid(g, merge_factor(g.resolution_m, min_cell_m))) for f, g in maps.grids.items()}
        self._lock = threading.RLock()
        #: Dijkstra searches run for this table (full fields and bounded searches; the benchmark reports it).
        self.fields_computed = 0
        self._portal_ends: list[tuple[str, int]] = []  # (floor, cell) of every placed portal end
        self._portal_metres = np.zeros((0, 0))
        if maps.portals:
            self._build_portals(maps)

    # -- cells -----------------------------------------------------------------------------------

    def floor_key(self, floor: str | None) -> str | None:
        """The table floor of a scene-graph floor id: a floor-less plan (``SINGLE_FLOOR``) serves every
        floor id of a one-floor house (as ``PlannerMaps.grid``)."""
        if floor not in self.floors and len(self.floors) == 1 and None in self.floors:
            return None
        return floor

    def cell(self, floor: str | None, point: Point) -> int | None:
        """The flat free cell of ``point`` on ``floor`` (``geodesic_fields.snap_cell``); None if the
        floor has no grid or the point no free cell near it."""
        table = self.floors.get(self.floor_key(floor))
        return None if table is None else table.fields.snap(point)

    # -- fields ----------------------------------------------------------------------------------

    def _reach(self, fields: FieldGrid, cell: int, lacking: list[int],
               hubs: dict[int, np.ndarray]) -> tuple[np.ndarray, int]:
        """Metres from ``cell`` to at least every cell of ``lacking`` (exact): a search bounded by a
        guess from the straight lines (a lower bound of the metres) and by the bound through a hub,
        widened until every lacking cell is reached; full (and kept) once it would spread over
        ``FULL_SEARCH_SHARE`` of the plan. Returns (metres, searches run)."""
        width, res = fields.width, fields.resolution_m
        row, col = divmod(cell, width)
        far = max(math.hypot(row - r, col - c) for r, c in (divmod(k, width) for k in lacking)) * res
        through = max(min(f[cell] + f[k] for f in hubs.values()) for k in lacking) if hubs else math.inf
        limit = min(SEARCH_GUESS_FACTOR * far + SEARCH_GUESS_MARGIN_M, through * (1.0 + _BOUND_SLACK) + _BOUND_SLACK)
        full_at = FULL_SEARCH_SHARE * fields.extent_m
        searches = 0
        while limit < full_at:
            reached = fields.bounded(cell, limit)
            searches += 1
            if np.isfinite(reached[np.array(lacking)]).all():
                return reached, searches
            limit = min(2.0 * limit, through * (1.0 + _BOUND_SLACK) + _BOUND_SLACK)
        return fields.field(cell), searches + 1

    def _place(self, floor: str | None, cells: Sequence[int]) -> int:
        """Enter every cell of ``cells`` not known yet, cheaply (module doc); returns the searches run."""
        table = self.floors[floor]
        fields = table.fields
        runs = 0
        with self._lock:
            for cell in sorted(set(cells) - set(table.slot)):
                known = table.cells
                own = fields.cached(cell)
                hubs = {k: f for k in known if (f := fields.cached(k)) is not None} if own is None else {}
                lacking = [k for k in known if k not in hubs] if own is None else []
                if own is None and lacking:
                    own, searches = self._reach(fields, cell, lacking, hubs)
                    runs += searches
                elif own is None and not known:
                    own = fields.field(cell)  # the first cell of a floor: the hub of the next ones
                    runs += 1
                row = np.array([hubs[k][cell] if k in hubs else own[k] for k in known]) if known else np.zeros(0)
                table.enter(cell, row)
            self.fields_computed += runs
        return runs

    def _prepare(self, floor: str | None, cells: Sequence[int]) -> int:
        """Give every cell of ``cells`` a full field (one Dijkstra call for those without, outside the
        lock) and enter the unknown ones by look-ups in it; returns how many fields were computed."""
        table = self.floors[floor]
        fields = table.fields
        missing = sorted({c for c in cells if fields.cached(c) is None})
        if missing:
            fields.fields(missing)
        with self._lock:
            for cell in sorted(set(cells) - set(table.slot)):
                own = fields.cached(cell)
                if own is None:  # forgotten already (a small field budget): enter it the cheap way
                    self._place(floor, [cell])
                    continue
                table.enter(cell, own[np.array(table.cells, dtype=np.int64)] if table.cells else np.zeros(0))
            self.fields_computed += len(missing)
        return len(missing)

    def add_points(self, points: Iterable[FloorPoint], batch: int | None = None) -> int:
        """Make every point of ``points``, and every known cell of their floors, a hub (its full
        field computed, ``batch`` sources per Dijkstra call at most, ``MAX_BATCH_SOURCES``: a worker
        thread passes 1 so that no call holds the interpreter long); returns how many fields were
        computed. Safe from any thread."""
        by_floor: dict[str | None, list[int]] = {}
        for floor, point in points:
            flat = self.cell(floor, point)
            if flat is not None:
                by_floor.setdefault(self.floor_key(floor), []).append(flat)
        added = 0
        for floor, cells in by_floor.items():
            with self._lock:
                known = list(self.floors[floor].cells)
            wanted = list(dict.fromkeys(cells + known))
            step = max(1, min(MAX_BATCH_SOURCES, len(wanted) if batch is None else batch))
            for start in range(0, len(wanted), step):
                added += self._prepare(floor, wanted[start:start + step])
        return added

    # -- floors ----------------------------------------------------------------------------------

    def _build_portals(self, maps: PlannerMaps) -> None:
        """Portal ends' fields and the all-pairs metres of the portal graph (see the module doc)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        ends: dict[tuple[str, int], int] = {}
        links: list[tuple[int, int, float]] = []
        for portal in maps.portals:
            a = self.cell(portal.floor_a, portal.point_a)
            b = self.cell(portal.floor_b, portal.point_b)
            if a is None or b is None:
                LOG.warning("portal %s %s -> %s %s has an end off the free space: not used",
                            portal.floor_a, portal.point_a, portal.floor_b, portal.point_b)
                continue
            ia = ends.setdefault((portal.floor_a, a), len(ends))
            ib = ends.setdefault((portal.floor_b, b), len(ends))
            links.append((ia, ib, portal.cost_m))
        self._portal_ends = list(ends)
        for floor in sorted({f for f, _ in self._portal_ends}):  # one field per floor, the other ends looked up
            self._place(floor, [c for f, c in self._portal_ends if f == floor])
        size = len(self._portal_ends)
        edges: dict[tuple[int, int], float] = {}  # the cheapest edge per pair (a sparse matrix sums duplicates)

        def edge(i: int, j: int, metres: float) -> None:
            key = (min(i, j), max(i, j))
            edges[key] = min(edges.get(key, math.inf), max(metres, _TINY_M))

        for i, (fi, ci) in enumerate(self._portal_ends):
            for j, (fj, cj) in enumerate(self._portal_ends):
                if i < j and fi == fj:
                    table = self.floors[fi]
                    d = float(table.metres[table.slot[ci], table.slot[cj]])
                    if math.isfinite(d):
                        edge(i, j, d)
        for i, j, cost in links:
            if i != j:
                edge(i, j, cost)
        rows = [i for i, _ in edges]
        cols = [j for _, j in edges]
        costs = list(edges.values())
        graph = coo_matrix((costs, (rows, cols)), shape=(size, size)).tocsr()
        self._portal_metres = np.atleast_2d(dijkstra(graph, directed=False)) if size else np.zeros((0, 0))

    # -- distances -------------------------------------------------------------------------------

    def matrix(self, points: Sequence[FloorPoint]) -> np.ndarray:
        """(n, n) geodesic metres between ``points``: nan where a point has no cell (no grid for its
        floor, off the free space), inf where no path joins two. Cells still missing are entered the
        cheap way here (a decision that comes before the worker, module doc)."""
        points = [(self.floor_key(f), p) for f, p in points]
        wanted: dict[str | None, list[int]] = {}
        for floor, point in points:
            flat = self.cell(floor, point)
            if flat is not None:
                wanted.setdefault(floor, []).append(flat)
        for floor, floor_cells in wanted.items():
            self._place(floor, floor_cells)
        count = len(points)
        cells = [self.cell(f, p) for f, p in points]
        out = np.full((count, count), math.nan)
        placed = [i for i in range(count) if cells[i] is not None]
        with self._lock:
            slots = {i: self.floors[points[i][0]].slot[cells[i]] for i in placed}  # type: ignore[index]
            by_floor: dict[str | None, list[int]] = {}
            for i in placed:
                by_floor.setdefault(points[i][0], []).append(i)
            for floor, members in by_floor.items():
                metres = self.floors[floor].metres
                idx = np.array([slots[i] for i in members])
                out[np.ix_(members, members)] = metres[np.ix_(idx, idx)]
            if placed:
                rows = np.array(placed)
                cross = np.full((len(placed), len(placed)), math.inf)
                mask = np.array([[points[i][0] == points[j][0] for j in placed] for i in placed])
                cross[mask] = out[np.ix_(rows, rows)][mask]
                if self._portal_ends:
                    cross = np.minimum(cross, self._via_portals([points[i][0] for i in placed],
                                                                [slots[i] for i in placed]))
                out[np.ix_(rows, rows)] = cross
                out[rows, rows] = 0.0
        return out

    def _via_portals(self, floors: list[str | None], slots: list[int]) -> np.ndarray:
        """(m, m) metres between placed points through at least one portal (caller holds the lock)."""
        ends = self._portal_ends
        to_end = np.full((len(floors), len(ends)), math.inf)  # point -> portal end, on the point's floor
        for e, (floor, cell) in enumerate(ends):
            table = self.floors[floor]
            end_slot = table.slot[cell]
            for i, f in enumerate(floors):
                if f == floor:
                    to_end[i, e] = table.metres[slots[i], end_slot]
        to_end = np.where(np.isnan(to_end), math.inf, to_end)
        # through[i, q] = min_p to_end[i, p] + portal_metres[p, q]; then min_q through[i, q] + to_end[j, q]
        through = (to_end[:, :, None] + self._portal_metres[None, :, :]).min(axis=1)
        return (through[:, None, :] + to_end[None, :, :]).min(axis=2)


#: Smallest edge weight of the portal graph (metres): a zero weight would vanish from a sparse matrix.
_TINY_M = 1e-9


def stand_points(graph: SceneGraph, robot_node: str | None, leaves: Iterable[str]) -> list[FloorPoint]:
    """The points a decision on ``graph`` may measure from: ``leaves``' stand points, every room's
    doorways, the robot's node (each on its node's floor; None: no robot point)."""
    nodes = graph.nodes
    points: list[FloorPoint] = [(graph.floor_of(n), nodes[n].stand_point) for n in leaves]
    for room in graph.of_class(NodeClass.ROOM):
        floor = graph.floor_of(room.id)
        points.extend((floor, d) for d in room.doorways)
    if robot_node is not None:
        points.append((graph.floor_of(robot_node), nodes[robot_node].stand_point))
    return points


_TABLES: OrderedDict[str, GeodesicTable] = OrderedDict()
_TABLES_LOCK = threading.Lock()
#: The merged cell (metres) tables are built on; ``configure_tables`` changes it.
_table_cell_m = MIN_CELL_M


def configure_tables(min_cell_m: float = MIN_CELL_M) -> None:
    """Build later tables on merged cells of ``min_cell_m`` and forget the built ones and every
    field (benchmarks compare cell sizes; a process that never saw a map starts like this)."""
    global _table_cell_m
    if not (math.isfinite(min_cell_m) and min_cell_m > 0):
        raise ValueError(f"min_cell_m: {min_cell_m} must be a finite number of metres > 0")
    with _TABLES_LOCK:
        _table_cell_m = min_cell_m
        _TABLES.clear()
    forget_fields()


def tables_for(maps: PlannerMaps) -> GeodesicTable:
    """The one table of ``maps`` (by digest; the last ``MAX_TABLES`` maps are kept), built on first use."""
    with _TABLES_LOCK:
        table = _TABLES.get(maps.digest)
        if table is not None:
            _TABLES.move_to_end(maps.digest)
            return table
    built = GeodesicTable(maps, _table_cell_m)  # outside the lock: a building's portals take a while
    with _TABLES_LOCK:
        table = _TABLES.setdefault(maps.digest, built)
        _TABLES.move_to_end(maps.digest)
        while len(_TABLES) > MAX_TABLES:
            _TABLES.popitem(last=False)
    return table
