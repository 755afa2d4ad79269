"""Geodesic metres on one occupancy grid between scene-graph stand points, for PROPHE-C+'s
``Metric.GRID`` given a grid rather than maps: what the robot drives, through doorways, instead of
straight lines through walls.

A ``GridGeodesics`` is the single-floor ``geodesic_tables.GeodesicTable`` of its grid (the same
provider, snapping rule and fields, ``geodesic_fields``), so that a planner given one grid measures
exactly as one given the maps of that grid. A point off the free space snaps to the nearest free
cell within ``SNAP_RADIUS_M``; farther, or outside the grid, it has no cell (nan) and callers fall
back to straight lines. The moves, costs and merging live in ``geodesic_fields`` (re-exported here).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Point

from prophec_planner.geodesic_fields import MIN_CELL_M, SNAP_RADIUS_M, coarsen, grid_edges, merge_factor
from prophec_planner.geodesic_tables import GeodesicTable
from prophec_planner.planner_maps import SINGLE_FLOOR, PlannerMaps

__all__ = ["MIN_CELL_M", "SNAP_RADIUS_M", "GridGeodesics", "coarsen", "geodesics_for", "grid_edges"]


class GridGeodesics:
    """Octile shortest-path metres between points of one occupancy grid (see the module doc).

    Grids finer than ``MIN_CELL_M`` are first merged (``coarsen``) to cells of at least that size."""

    def __init__(self, grid: OccupancyGrid, min_cell_m: float = MIN_CELL_M) -> None:
        """``min_cell_m``: the smallest merged cell (metres); coarser is faster and less exact."""
        self.grid = grid
        self.factor = merge_factor(grid.resolution_m, min_cell_m)
        self.resolution_m = grid.resolution_m * self.factor
        self.table = GeodesicTable(PlannerMaps({SINGLE_FLOOR: grid}), min_cell_m)

    def cell(self, point: Point) -> tuple[int, int] | None:
        """The free (merged) (row, col) of ``point``, snapped within ``SNAP_RADIUS_M``; None if none."""
        flat = self.table.cell(SINGLE_FLOOR, point)
        return None if flat is None else divmod(flat, self.table.floors[SINGLE_FLOOR].fields.width)

    def matrix(self, points: Sequence[Point]) -> np.ndarray:
        """(n, n) geodesic metres between ``points``; nan where a point has no cell, inf where no
        path joins two cells."""
        return self.table.matrix([(SINGLE_FLOOR, p) for p in points])


_CACHE: weakref.WeakKeyDictionary[OccupancyGrid, GridGeodesics] = weakref.WeakKeyDictionary()


def geodesics_for(grid: OccupancyGrid) -> GridGeodesics:
    """The one ``GridGeodesics`` of ``grid`` (cached by identity while the grid lives)."""
    found = _CACHE.get(grid)
    if found is None:
        found = _CACHE[grid] = GridGeodesics(grid)
    return found
