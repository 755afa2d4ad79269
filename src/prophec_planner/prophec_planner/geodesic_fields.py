"""The one provider of grid geodesic fields: per (grid digest, merged cell), the free cells, the move
graph, the snapping rule and the Dijkstra fields computed so far.

Why one provider: the geodesic tables (the planners' grid metres), ``GridGeodesics`` and the unseen
space (where imagined rooms go) all measure shortest octile paths on merged occupancy cells. With one
provider they share one graph construction, one rule for a point off the free space
(``snap_cell``) and one cache of fields, so a map's field is computed once whoever asks.

The graph: free merged cells, 8-connected (cardinal step 1 cell, diagonal sqrt(2) cells), a diagonal
only when both orthogonal neighbours are free (no corner cutting): the moves and costs of the
simulator's A*. It is built straight into compressed rows, both directions stored, so scipy's
Dijkstra runs directed and never symmetrises per call. A field is the metres from one cell to
every cell (inf where unreachable); a bounded field stops at a given radius (``bounded``): every
cell within it has exactly the full field's value, the rest inf. The plain heapq Dijkstras of the
tests (``test_grid_distances.plain_dijkstra``, ``test_geodesic_tables.plain_distances``) are the
slow twins. Pure Python, no rclpy.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.sim_identity import grid_digest

#: Farthest a point off the free space (a stand point on a wall) is moved to a free cell (metres).
SNAP_RADIUS_M = 0.5
#: Smallest cell the planners' geodesics are computed on (metres): finer grids are merged
#: (``coarsen``; ``merge_factor``): a field on a data-set plan (800 x 800 cells of 0.02 m) costs a
#: quarter on the merged one.
MIN_CELL_M = 0.04
#: Slack on the cell-size ratio so that 0.04 / 0.02 merges 2 cells, not 3 (rounding).
_RATIO_TOLERANCE = 1e-9
#: Fields kept in memory over every provider, oldest used forgotten first (MiB): a data-set plan's
#: field is 1.3 MB at 0.04 m, a 200-room office floor's 3.4 MB; forgetting one costs only speed.
FIELD_CACHE_MIB = 192
#: Providers kept (one per grid and merged cell): the floors of the maps in flight and the unseen
#: space's coarser cells.
MAX_PROVIDERS = 16
_BYTES_PER_MIB = 1 << 20
_SQRT2 = math.sqrt(2.0)


def grid_edges(free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(from, to, cost in cells) of every undirected move between free cells (flat indices), each
    move once: the readable form of the graph ``FieldGrid`` builds in compressed rows."""
    height, width = free.shape
    flat = np.arange(height * width).reshape(height, width)
    rows, cols, costs = [], [], []
    for (dr, dc), step in (((0, 1), 1.0), ((1, 0), 1.0), ((1, 1), _SQRT2), ((1, -1), _SQRT2)):
        r0, r1 = max(0, -dr), height - max(0, dr)
        c0, c1 = max(0, -dc), width - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:  # no corner cutting: both orthogonal neighbours free
            ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        rows.append(flat[r0:r1, c0:c1][ok])
        cols.append(flat[r0 + dr:r1 + dr, c0 + dc:c1 + dc][ok])
        costs.append(np.full(int(ok.sum()), step))
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(costs)


#: The 8 moves in the order of their flat offset (row-major), so that each compressed row's columns
#: come out sorted: (d_row, d_col, cost in cells).
_MOVES = ((-1, -1, _SQRT2), (-1, 0, 1.0), (-1, 1, _SQRT2), (0, -1, 1.0),
          (0, 1, 1.0), (1, -1, _SQRT2), (1, 0, 1.0), (1, 1, _SQRT2))


def move_graph(free: np.ndarray, cell_m: float) -> object:
    """The scipy CSR matrix of every move between free cells of ``free``, both directions, in metres:
    each move's entries written straight to their place in the rows (a cell's moves in ``_MOVES``
    order, so columns come out sorted), no coordinate sort."""
    from scipy.sparse import csr_matrix

    height, width = free.shape
    size = free.size
    padded = np.zeros((height + 2, width + 2), dtype=bool)
    padded[1:-1, 1:-1] = free
    masks = []
    for dr, dc, _ in _MOVES:
        ok = free & padded[1 + dr:1 + dr + height, 1 + dc:1 + dc + width]
        if dr and dc:  # no corner cutting: both orthogonal neighbours free
            ok &= padded[1 + dr:1 + dr + height, 1:1 + width] & padded[1:1 + height, 1 + dc:1 + dc + width]
        masks.append(ok.ravel())
    degree = np.zeros(size, dtype=np.int64)
    earlier = []  # per move: how many of a cell's moves come before it in its row
    for mask in masks:
        earlier.append(degree.copy())
        degree += mask
    indptr = np.zeros(size + 1, dtype=np.int64)
    np.cumsum(degree, out=indptr[1:])
    indices = np.empty(int(indptr[-1]), dtype=np.int32)
    data = np.empty(int(indptr[-1]))
    for mask, before, (dr, dc, cost) in zip(masks, earlier, _MOVES):
        cells = np.flatnonzero(mask)
        place = indptr[cells] + before[cells]
        indices[place] = cells + (dr * width + dc)
        data[place] = cost * cell_m
    return csr_matrix((data, indices, indptr), shape=(size, size))


def coarsen(occupied: np.ndarray, factor: int) -> np.ndarray:
    """Occupancy with ``factor`` x ``factor`` cells merged: a merged cell is free only if all its
    cells are (walls never open; a doorway narrows by less than one merged cell). Edge cells
    that do not fill a whole block count as occupied."""
    height, width = occupied.shape[0] // factor, occupied.shape[1] // factor
    blocks = occupied[: height * factor, : width * factor].reshape(height, factor, width, factor)
    return blocks.any(axis=(1, 3))


def merge_factor(resolution_m: float, min_cell_m: float = MIN_CELL_M) -> int:
    """Cells merged per side so that a merged cell is at least ``min_cell_m`` (at least 1)."""
    return max(1, math.ceil(min_cell_m / resolution_m - _RATIO_TOLERANCE))


def snap_cell(free: np.ndarray, resolution_m: float, origin: Point, point: Point) -> int | None:
    """The one snapping rule: the flat free cell of ``point``, its own if free, else the nearest free
    cell centre within ``SNAP_RADIUS_M`` (ties: lowest flat index); None if there is none."""
    height, width = free.shape
    col = math.floor((point[0] - origin[0]) / resolution_m)
    row = math.floor((point[1] - origin[1]) / resolution_m)
    if 0 <= row < height and 0 <= col < width and free[row, col]:
        return row * width + col
    reach = int(math.ceil(SNAP_RADIUS_M / resolution_m)) + 1
    best: tuple[float, int] | None = None
    for r in range(max(0, row - reach), min(height, row + reach + 1)):
        for c in range(max(0, col - reach), min(width, col + reach + 1)):
            if free[r, c]:
                gap = math.hypot(origin[0] + (c + 0.5) * resolution_m - point[0],
                                 origin[1] + (r + 0.5) * resolution_m - point[1])
                if gap <= SNAP_RADIUS_M and (best is None or (gap, r * width + c) < best):
                    best = (gap, r * width + c)
    return None if best is None else best[1]


class _FieldCache:
    """Fields of every provider by (provider key, cell), forgotten oldest first beyond the budget."""

    def __init__(self, budget_bytes: int) -> None:
        self.budget = budget_bytes
        self.used = 0
        self.items: OrderedDict[tuple[tuple[str, int], int], np.ndarray] = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key: tuple[tuple[str, int], int]) -> np.ndarray | None:
        with self.lock:
            found = self.items.get(key)
            if found is not None:
                self.items.move_to_end(key)
            return found

    def put(self, key: tuple[tuple[str, int], int], field: np.ndarray) -> np.ndarray:
        with self.lock:
            found = self.items.get(key)
            if found is not None:
                return found
            field.setflags(write=False)
            self.items[key] = field
            self.used += field.nbytes
            while self.used > self.budget and len(self.items) > 1:
                _, old = self.items.popitem(last=False)
                self.used -= old.nbytes
            return field

    def clear(self) -> None:
        with self.lock:
            self.items.clear()
            self.used = 0


_FIELDS = _FieldCache(FIELD_CACHE_MIB * _BYTES_PER_MIB)


class FieldGrid:
    """Geodesic fields on one grid merged by ``factor`` (see the module doc). Safe from any thread:
    a Dijkstra runs outside every lock; two threads asking for one field may both compute it."""

    def __init__(self, grid: OccupancyGrid, factor: int, digest: str | None = None) -> None:
        self.key = (digest or grid_digest(grid), factor)
        self.factor = factor
        self.resolution_m = grid.resolution_m * factor
        self.origin: Point = (float(grid.origin[0]), float(grid.origin[1]))
        self.free = ~coarsen(grid.occupied, factor)
        self.free.setflags(write=False)
        self.adjacency = move_graph(self.free, self.resolution_m)
        self.free_rows, self.free_cols = np.nonzero(self.free)
        self._snapped: dict[Point, int | None] = {}
        #: Dijkstra runs on this grid (full and bounded): what the benchmarks and tests count.
        self.runs = 0

    @property
    def width(self) -> int:
        return int(self.free.shape[1])

    @property
    def extent_m(self) -> float:
        """The plan's diagonal (metres): how far a search may have to spread."""
        return math.hypot(*self.free.shape) * self.resolution_m

    def snap(self, point: Point) -> int | None:
        """``snap_cell`` of ``point`` on the merged cells (remembered per point)."""
        key = (float(point[0]), float(point[1]))
        if key not in self._snapped:
            self._snapped[key] = snap_cell(self.free, self.resolution_m, self.origin, key)
        return self._snapped[key]

    def cached(self, cell: int) -> np.ndarray | None:
        """The full field of ``cell`` if one is in memory."""
        return _FIELDS.get((self.key, cell))

    def fields(self, cells: Sequence[int]) -> list[np.ndarray]:
        """The full fields of ``cells`` (the missing ones in one multi-source Dijkstra call)."""
        from scipy.sparse.csgraph import dijkstra

        found = [self.cached(c) for c in cells]
        missing = sorted({c for c, f in zip(cells, found) if f is None})
        if missing:
            computed = np.atleast_2d(dijkstra(self.adjacency, directed=True, indices=missing))
            self.runs += len(missing)
            made = {c: _FIELDS.put((self.key, c), row) for c, row in zip(missing, computed)}
            found = [made[c] if f is None else f for c, f in zip(cells, found)]
        return found  # type: ignore[return-value]

    def field(self, cell: int) -> np.ndarray:
        """The full field of ``cell``."""
        return self.fields([cell])[0]

    def bounded(self, cell: int, limit_m: float) -> np.ndarray:
        """Metres from ``cell`` to every cell within ``limit_m`` (exactly the full field's values),
        inf beyond: a search that stops at the radius, not kept."""
        from scipy.sparse.csgraph import dijkstra

        self.runs += 1
        return dijkstra(self.adjacency, directed=True, indices=cell, limit=limit_m)


_PROVIDERS: OrderedDict[tuple[str, int], FieldGrid] = OrderedDict()
_PROVIDERS_LOCK = threading.Lock()
_DIGESTS: weakref.WeakKeyDictionary[OccupancyGrid, str] = weakref.WeakKeyDictionary()


def digest_of(grid: OccupancyGrid) -> str:
    """``grid_digest`` of ``grid``, hashed once per grid object."""
    found = _DIGESTS.get(grid)
    if found is None:
        found = _DIGESTS[grid] = grid_digest(grid)
    return found


def field_grid(grid: OccupancyGrid, factor: int) -> FieldGrid:
    """The one provider of (``grid``'s digest, ``factor``), built on first use."""
    key = (digest_of(grid), factor)
    with _PROVIDERS_LOCK:
        found = _PROVIDERS.get(key)
        if found is not None:
            _PROVIDERS.move_to_end(key)
            return found
    built = FieldGrid(grid, factor, key[0])  # outside the lock: a large plan's graph takes a while
    with _PROVIDERS_LOCK:
        found = _PROVIDERS.setdefault(key, built)
        _PROVIDERS.move_to_end(key)
        while len(_PROVIDERS) > MAX_PROVIDERS:
            _PROVIDERS.popitem(last=False)
    return found


def forget_fields() -> None:
    """Forget every provider and field (a process that never saw a map: benchmarks)."""
    with _PROVIDERS_LOCK:
        _PROVIDERS.clear()
    _FIELDS.clear()
