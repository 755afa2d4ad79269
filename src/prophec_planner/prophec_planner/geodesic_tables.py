"""Grid geodesics between stand points, computed when the map arrives and reused by every decision.

A ``GeodesicTable`` belongs to one ``PlannerMaps`` (by digest, ``tables_for``: one per map, reused by
every episode on it). It holds, per floor, the shortest octile metres between every pair of points
it was told about (``add_points``: known leaves' stand points, rooms' doorways, the robot; a
building's stairs and lifts from the start), on ``grid_distances``' graph of free cells (the moves and
costs of the simulator's A*). Each point costs one Dijkstra over its floor (scipy.sparse.csgraph, many
sources in one call), ever: a later point's field gives its distance to every earlier one (the grid
graph is undirected), so revealing leaves adds one field per leaf, never recomputes the others.

Floors: points on different floors (or on one floor through another) are joined through the
portals (``PlannerMaps.portals``: stairs and lifts with their transition costs): a small graph over
the portal ends, its edges the same-floor geodesics between them and the transitions, all-pairs
Dijkstra once per table; then d(a, b) = min over portal ends p of a's floor and q of b's floor of
d(a, p) + P(p, q) + d(q, b), and the direct same-floor length. This is exact: a route through the
layered grid splits at the portals it uses into single-floor pieces. ``plain_distance`` in the
tests (one heapq Dijkstra over every cell of every floor plus the portal links) is the slow twin.

Threads: the planner node fills a table in a worker thread when the map arrives and as leaves are
revealed; a decision reads it, and computes a field it still lacks itself (correctness first). The
Dijkstras run outside the lock, so a decision never waits for the worker's batch.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from collections.abc import Iterable, Sequence

import numpy as np
from prophec_msgs_py.scene_graph import NodeClass, Point, SceneGraph

from prophec_planner.grid_distances import MIN_CELL_M, GridGeodesics
from prophec_planner.planner_maps import PlannerMaps

LOG = logging.getLogger(__name__)

#: Tables kept (one per map digest; oldest forgotten first): the maps of the episodes in flight.
MAX_TABLES = 4

#: Sources per Dijkstra call at most: each returns a dense row of metres per cell (8 bytes a cell), so
#: 16 sources on a 400 x 400 data-set plan hold 20 MB at once, not hundreds.
MAX_BATCH_SOURCES = 16

#: A point a table measures from: (floor id, or ``SINGLE_FLOOR`` None; map-frame metres).
FloorPoint = tuple[str | None, Point]


class _FloorTable:
    """One floor's known cells (each with a computed field) and the metres between every two of them."""

    def __init__(self, geodesics: GridGeodesics) -> None:
        self.geodesics = geodesics
        self.slot: dict[int, int] = {}  # flat cell -> row/column of ``metres``
        self.cells: list[int] = []
        self.metres = np.zeros((0, 0))

    def grow(self, extra: int) -> None:
        size, wanted = self.metres.shape[0], len(self.cells) + extra
        if wanted > size:
            bigger = np.full((max(wanted, 2 * size), max(wanted, 2 * size)), math.nan)
            bigger[:size, :size] = self.metres
            self.metres = bigger


class GeodesicTable:
    """Geodesic metres between stand points of one ``PlannerMaps`` (see the module doc)."""

    def __init__(self, maps: PlannerMaps, min_cell_m: float = MIN_CELL_M) -> None:
        """``min_cell_m``: the merged cell the fields are computed on (``GridGeodesics``; the
        benchmark measures coarser cells)."""
        self.digest = maps.digest
        self.floors: dict[str | None, _FloorTable] = {
            f: _FloorTable(GridGeodesics(g, min_cell_m)) for f, g in maps.grids.items()}
        self._lock = threading.Lock()
        self._cells: dict[FloorPoint, int | None] = {}
        #: (floor, cell) -> set once the thread computing its field has stored it.
        self._inflight: dict[tuple[str | None, int], threading.Event] = {}
        #: Dijkstra fields computed so far (one per distinct stand cell; the benchmark reports it).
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
        """The flat free cell of ``point`` on ``floor`` (snapped as ``GridGeodesics.cell``); None if
        the floor has no grid or the point no free cell near it."""
        floor = self.floor_key(floor)
        key = (floor, (float(point[0]), float(point[1])))
        if key in self._cells:
            return self._cells[key]
        table = self.floors.get(floor)
        found = None if table is None else table.geodesics.cell(key[1])
        flat = None if found is None else found[0] * table.geodesics._free.shape[1] + found[1]  # type: ignore[union-attr]
        self._cells[key] = flat
        return flat

    # -- fields ----------------------------------------------------------------------------------

    def _fill(self, floor: str | None, cells: Sequence[int]) -> int:
        """Give every cell of ``cells`` a row of metres to every known cell of ``floor`` (one
        multi-source Dijkstra for the cells nobody computes yet, outside the lock; a cell another
        thread is computing is waited for, not computed twice); returns how many fields this call
        computed."""
        from scipy.sparse.csgraph import dijkstra

        table = self.floors[floor]
        with self._lock:
            wanted = {c for c in cells if c not in table.slot}
            theirs = [self._inflight[(floor, c)] for c in wanted if (floor, c) in self._inflight]
            mine = sorted(c for c in wanted if (floor, c) not in self._inflight)
            done = threading.Event()
            for c in mine:
                self._inflight[(floor, c)] = done
        added = 0
        try:
            if mine:
                fields = np.atleast_2d(dijkstra(table.geodesics._adjacency, directed=False, indices=mine))
                with self._lock:
                    table.grow(len(mine))
                    for cell in mine:
                        table.slot[cell] = len(table.cells)
                        table.cells.append(cell)
                    known = np.array(table.cells)
                    count = len(table.cells)
                    for cell, values in zip(mine, fields):
                        row = values[known]
                        slot = table.slot[cell]
                        table.metres[slot, :count] = row
                        table.metres[:count, slot] = row
                    added = len(mine)
                    self.fields_computed += added
        finally:
            with self._lock:
                for c in mine:
                    self._inflight.pop((floor, c), None)
            done.set()
        for event in theirs:
            event.wait()
        return added

    def add_points(self, points: Iterable[FloorPoint], batch: int | None = None) -> int:
        """Compute the fields of ``points`` not known yet (one Dijkstra call per ``batch`` sources of a
        floor, at most ``MAX_BATCH_SOURCES``: a worker thread passes 1 so that no call holds the
        interpreter long); returns how many fields were computed. Safe from any thread."""
        by_floor: dict[str | None, list[int]] = {}
        for floor, point in points:
            flat = self.cell(floor, point)
            if flat is not None:
                by_floor.setdefault(self.floor_key(floor), []).append(flat)
        added = 0
        for floor, cells in by_floor.items():
            step = max(1, min(MAX_BATCH_SOURCES, len(cells) if batch is None else batch))
            for start in range(0, len(cells), step):
                added += self._fill(floor, cells[start:start + step])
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
        for floor in sorted({f for f, _ in self._portal_ends}):
            self._fill(floor, [c for f, c in self._portal_ends if f == floor])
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
        floor, off the free space), inf where no path joins two. Fields still missing are computed
        here (a decision that comes before the worker)."""
        points = [(self.floor_key(f), p) for f, p in points]
        self.add_points(points)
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
#: The merged cell (metres) tables are built on (``GridGeodesics``); ``configure_tables`` changes it.
_table_cell_m = MIN_CELL_M


def configure_tables(min_cell_m: float = MIN_CELL_M) -> None:
    """Build later tables on merged cells of ``min_cell_m`` and forget the built ones (benchmarks
    compare cell sizes; a process that never saw a map starts like this)."""
    global _table_cell_m
    if not (math.isfinite(min_cell_m) and min_cell_m > 0):
        raise ValueError(f"min_cell_m: {min_cell_m} must be a finite number of metres > 0")
    with _TABLES_LOCK:
        _table_cell_m = min_cell_m
        _TABLES.clear()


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
