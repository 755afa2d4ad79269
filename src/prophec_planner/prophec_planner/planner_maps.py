"""The floor plans a decision may measure on, handed to every planner the same way.

Why one type: the runner, the planner node, the evaluation, ``prophec_bag verify`` and the demo
must give a planner the same maps for the same input, so that decisions agree everywhere. A
``PlannerMaps`` is map knowledge, not ground truth: the occupancy grid(s) the sim (or the Hydra
bridge) publishes, never the hidden scene graph. ``SearchState.maps`` carries it (None: no map, the
planners measure on the scene graph). Pure Python, no rclpy.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from prophec_msgs_py.house import House
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.sim_identity import grid_digest

#: Key of the one plan of a floor-less house (``MapInfo.floor`` is None there).
SINGLE_FLOOR: str | None = None


@dataclass(frozen=True, eq=False)
class PlannerMaps:
    """One occupancy grid per floor id (``SINGLE_FLOOR`` for a floor-less house)."""

    grids: Mapping[str | None, OccupancyGrid]
    digest: str = field(init=False)

    def __post_init__(self) -> None:
        if not self.grids:
            raise ValueError("PlannerMaps needs at least one grid")
        frozen = MappingProxyType(dict(self.grids))
        object.__setattr__(self, "grids", frozen)
        combined = hashlib.sha256()
        for floor in sorted(frozen, key=lambda f: "" if f is None else f):
            combined.update(f"{floor}:{grid_digest(frozen[floor])};".encode())
        object.__setattr__(self, "digest", combined.hexdigest())

    def grid(self, floor: str | None = SINGLE_FLOOR) -> OccupancyGrid | None:
        """The plan of ``floor`` (a floor-less house: its one plan whatever the key)."""
        if floor in self.grids:
            return self.grids[floor]
        if SINGLE_FLOOR in self.grids and len(self.grids) == 1:
            return self.grids[SINGLE_FLOOR]
        return None

    @classmethod
    def from_house(cls, house: House) -> PlannerMaps | None:
        """The maps a sim publishes for ``house`` (None: a house without a floor plan)."""
        if house.floor_grids:
            return cls(dict(house.floor_grids))
        if house.grid is not None:
            return cls({SINGLE_FLOOR: house.grid})
        return None
