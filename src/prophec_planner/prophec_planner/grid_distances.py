"""Geodesic metres on the occupancy grid between scene-graph stand points, for PROPHE-C+'s
``Metric.GRID``: what the robot drives, through doorways, instead of straight lines through walls.

The grid is a graph of free cells, 8-connected (cardinal step 1 cell, diagonal sqrt(2) cells) with no
corner cutting (a diagonal step needs both orthogonal neighbours free): the moves and costs of the
simulator's A* (``prophec_sim.world.navigation``, which this package may not import), so the lengths
are the same optimal octile lengths. A point off the free space snaps to the nearest free cell within
``SNAP_RADIUS_M``; farther, or outside the grid, it has no cell (None) and callers fall back to
straight lines. Distance fields (Dijkstra from one cell to every cell, scipy) are computed on demand
and cached per grid (by identity, weakly) and per source cell, so each map's fields are computed
once however many decisions use them.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Sequence

import numpy as np
from prophec_msgs_py.occupancy_grid import Cell, OccupancyGrid
from prophec_msgs_py.scene_graph import Point

LOG = logging.getLogger(__name__)

#: Farthest a point off the free space (a stand point on a wall) is moved to a free cell (metres).
SNAP_RADIUS_M = 0.5
#: Smallest cell the geodesics are computed on (metres): finer grids are merged (``coarsen``).
MIN_CELL_M = 0.04
#: Slack on the cell-size ratio so that 0.04 / 0.02 merges 2 cells, not 3 (rounding).
_RATIO_TOLERANCE = 1e-9
_SQRT2 = math.sqrt(2.0)
_CARDINAL = ((0, 1), (1, 0))  # each undirected edge once: right, up
_DIAGONAL = ((1, 1), (1, -1))  # up-right, up-left


def grid_edges(free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(from, to, cost in cells) of every undirected move between free cells (flat indices)."""
    height, width = free.shape
    flat = np.arange(height * width).reshape(height, width)
    rows, cols, costs = [], [], []
    for (dr, dc), step in [(m, 1.0) for m in _CARDINAL] + [(m, _SQRT2) for m in _DIAGONAL]:
        r0, r1 = max(0, -dr), height - max(0, dr)
        c0, c1 = max(0, -dc), width - max(0, dc)
        here = free[r0:r1, c0:c1]
        there = free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        ok = here & there
        if dr and dc:  # no corner cutting: both orthogonal neighbours free
            ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        rows.append(flat[r0:r1, c0:c1][ok])
        cols.append(flat[r0 + dr:r1 + dr, c0 + dc:c1 + dc][ok])
        costs.append(np.full(int(ok.sum()), step))
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(costs)


def coarsen(occupied: np.ndarray, factor: int) -> np.ndarray:
    """Occupancy with ``factor`` x ``factor`` cells merged: a merged cell is free only if all its
    cells are (walls never open; a doorway narrows by less than one merged cell). Edge cells
    that do not fill a whole block count as occupied."""
    height, width = occupied.shape[0] // factor, occupied.shape[1] // factor
    blocks = occupied[: height * factor, : width * factor].reshape(height, factor, width, factor)
    return blocks.any(axis=(1, 3))


class GridGeodesics:
    """Octile shortest-path metres between points of one occupancy grid (see the module doc).

    Grids finer than ``MIN_CELL_M`` are first merged (``coarsen``) to cells of at least that size:
    a field on a data-set plan (800 x 800 cells of 0.02 m) takes 85 ms, on the merged one a quarter."""

    def __init__(self, grid: OccupancyGrid, min_cell_m: float = MIN_CELL_M) -> None:
        """``min_cell_m``: the smallest merged cell (metres); coarser is faster and less exact."""
        from scipy.sparse import coo_matrix

        self.grid = grid
        factor = max(1, math.ceil(min_cell_m / grid.resolution_m - _RATIO_TOLERANCE))
        self.factor = factor
        self.resolution_m = grid.resolution_m * factor
        free = ~coarsen(grid.occupied, factor)
        self._free = free
        rows, cols, costs = grid_edges(free)
        size = free.size
        self._adjacency = coo_matrix((costs * self.resolution_m, (rows, cols)), shape=(size, size)).tocsr()
        self._pairs: dict[tuple[int, int], float] = {}
        self._cells: dict[Point, Cell | None] = {}  # snapping scans every free cell: once per point
        self._free_rows, self._free_cols = np.nonzero(free)

    def cell(self, point: Point) -> Cell | None:
        """The free (merged) cell of ``point``, snapped within ``SNAP_RADIUS_M``; None if none."""
        grid, res = self.grid, self.resolution_m
        col = math.floor((point[0] - grid.origin[0]) / res)
        row = math.floor((point[1] - grid.origin[1]) / res)
        height, width = self._free.shape
        if 0 <= row < height and 0 <= col < width and self._free[row, col]:
            return (row, col)
        if self._free_rows.size == 0:
            return None
        centres_x = grid.origin[0] + (self._free_cols + 0.5) * res
        centres_y = grid.origin[1] + (self._free_rows + 0.5) * res
        gap = np.hypot(centres_x - point[0], centres_y - point[1])
        best = int(np.argmin(gap))  # ties: the lowest (row, col)
        if gap[best] > SNAP_RADIUS_M:
            return None
        return (int(self._free_rows[best]), int(self._free_cols[best]))

    def _ensure(self, cells: list[int]) -> None:
        """Fill the pair cache for every pair of ``cells`` (one Dijkstra per cell that lacks a pair)."""
        from scipy.sparse.csgraph import dijkstra

        pairs = self._pairs
        sources = []
        for i, a in enumerate(cells):
            if any((a, b) not in pairs for b in cells[i + 1:]) and a not in sources:
                sources.append(a)
                for b in cells:  # what this source's field will give
                    pairs.setdefault((a, b), math.nan)
                    pairs.setdefault((b, a), math.nan)
        if not sources:
            return
        fields = np.atleast_2d(dijkstra(self._adjacency, directed=False, indices=sources))
        for a, field in zip(sources, fields):
            for b in cells:
                pairs[(a, b)] = pairs[(b, a)] = float(field[b])

    def matrix(self, points: Sequence[Point]) -> np.ndarray:
        """(n, n) geodesic metres between ``points``; nan where a point has no cell, inf where no
        path joins two cells."""
        width = self._free.shape[1]
        cells = self._cells
        for point in points:
            if point not in cells:
                cells[point] = self.cell(point)
        flat = [None if c is None else c[0] * width + c[1] for c in (cells[p] for p in points)]
        placed = sorted({f for f in flat if f is not None})
        self._ensure(placed)
        out = np.full((len(points), len(points)), math.nan)
        for i, a in enumerate(flat):
            if a is None:
                continue
            for j, b in enumerate(flat):
                if b is not None:
                    out[i, j] = 0.0 if a == b else self._pairs[(a, b)]
        return out


_CACHE: weakref.WeakKeyDictionary[OccupancyGrid, GridGeodesics] = weakref.WeakKeyDictionary()


def geodesics_for(grid: OccupancyGrid) -> GridGeodesics:
    """The one ``GridGeodesics`` of ``grid`` (cached by identity while the grid lives)."""
    found = _CACHE.get(grid)
    if found is None:
        found = _CACHE[grid] = GridGeodesics(grid)
    return found
