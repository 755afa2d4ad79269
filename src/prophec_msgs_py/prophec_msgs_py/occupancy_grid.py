"""The floor plan as an occupancy grid, and the one place that converts cells to map metres.

Layout matches ``nav_msgs/OccupancyGrid``: ``occupied[row, col]``, row 0 at the lowest y, and the
centre of cell (row, col) at ``origin + ((col + 0.5) * resolution, (row + 0.5) * resolution)``
where ``origin`` is the map-frame position of the outer corner of cell (0, 0). Images (PNG floor
plans, drawings) have row 0 at the top: ``from_image``/``to_image`` flip between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from prophec_msgs_py.scene_graph import Point

Cell = tuple[int, int]  # (row, col)

#: Cells at or above this occupancy (or unknown, -1) are obstacles when a map message is read.
GRID_OCCUPIED_THRESHOLD = 50
#: Significant digits kept when reading nav_msgs' float32 resolution back: float32 holds ~7.2 decimal
#: digits, so a resolution written as a short decimal (0.05, 0.02) is recovered exactly and A* on the
#: received map matches A* on the original grid cell for cell.
FLOAT32_DIGITS = 7


class GridError(ValueError):
    """A grid is malformed or a point lies outside it."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Boolean occupancy (True = wall or outside) with a metric frame."""

    occupied: np.ndarray
    resolution_m: float
    origin: Point = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.occupied.ndim != 2 or self.occupied.dtype != np.bool_:
            raise GridError(f"occupied must be a 2-D bool array, got {self.occupied.dtype} {self.occupied.shape}")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise GridError(f"resolution_m must be a positive finite number, got {self.resolution_m!r}")
        if len(self.origin) != 2 or not all(math.isfinite(v) for v in self.origin):
            raise GridError(f"origin must be two finite numbers (metres), got {self.origin!r}")
        self.occupied.setflags(write=False)

    @classmethod
    def from_image(cls, occupied_image: np.ndarray, resolution_m: float, origin: Point = (0.0, 0.0)) -> OccupancyGrid:
        """Build from an image-oriented array (row 0 at the top)."""
        return cls(np.ascontiguousarray(np.flipud(occupied_image).astype(bool)), resolution_m, origin)

    def to_image(self) -> np.ndarray:
        """Image-oriented view (row 0 at the top), for drawing."""
        return np.flipud(self.occupied)

    @property
    def height(self) -> int:
        return int(self.occupied.shape[0])

    @property
    def width(self) -> int:
        return int(self.occupied.shape[1])

    def cell_of(self, point: Point) -> Cell:
        """The cell containing a map-frame point; raises ``GridError`` outside the grid."""
        col = math.floor((point[0] - self.origin[0]) / self.resolution_m)
        row = math.floor((point[1] - self.origin[1]) / self.resolution_m)
        if not (0 <= row < self.height and 0 <= col < self.width):
            raise GridError(f"point ({point[0]:.3f}, {point[1]:.3f}) m lies outside the {self.width}x{self.height} grid")
        return (row, col)

    def centre_of(self, cell: Cell) -> Point:
        row, col = cell
        return (
            self.origin[0] + (col + 0.5) * self.resolution_m,
            self.origin[1] + (row + 0.5) * self.resolution_m,
        )

    def is_free(self, cell: Cell) -> bool:
        row, col = cell
        return 0 <= row < self.height and 0 <= col < self.width and not bool(self.occupied[row, col])


def grid_of_map_message(msg: Any) -> OccupancyGrid:
    """A ``nav_msgs/OccupancyGrid`` (rclpy's, or a bag reader's decoded message: the same fields) ->
    our grid; unknown (-1) and >= ``GRID_OCCUPIED_THRESHOLD`` are obstacles.

    Why here and not in the ROS layer: bag verification rebuilds the planner's maps from recorded
    map messages without rclpy, and must read them exactly as the nodes do. Raises ``ValueError``
    when the data length does not match width x height.
    """
    width, height = int(msg.info.width), int(msg.info.height)
    data = np.frombuffer(bytes(np.asarray(msg.data, dtype=np.int8).tobytes()), dtype=np.int8)
    if data.size != width * height or width == 0 or height == 0:
        raise ValueError(f"map data has {data.size} cells, expected {width} x {height}")
    cells = data.reshape(height, width)
    occupied = (cells < 0) | (cells >= GRID_OCCUPIED_THRESHOLD)
    origin = (float(msg.info.origin.position.x), float(msg.info.origin.position.y))
    resolution_m = float(f"{float(msg.info.resolution):.{FLOAT32_DIGITS}g}")
    return OccupancyGrid(np.ascontiguousarray(occupied), resolution_m, origin)
