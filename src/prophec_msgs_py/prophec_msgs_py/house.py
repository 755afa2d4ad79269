"""A household or a multi-floor building: the ground-truth scene graph with its floor plans.

Data-set houses (``prophec_msgs_py.dataset``), generated houses (``prophec_sim.world.generator``) and
generated multi-floor buildings (``prophec_sim.world.building_generator``) are all ``House`` values,
so every consumer treats them alike. Why one type rather than a ``Building`` beside ``House``: a
floor-less house is a one-floor building whose only grid is ``grid``; consumers that know about
floors ask ``grid_of(node)`` (which works for both), the others keep reading ``grid``, which for a
building is the ground floor's plan.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph


class HouseError(ValueError):
    """A house's floor plans do not match its scene graph; the message names the floor."""


@dataclass(frozen=True, eq=False)
class House:
    """Ground truth: every node (objects included), every edge, and the occupancy grid(s).

    ``grid`` is None for a house without a floor plan (imported from a Spark-DSG graph): travel is
    then measured on the scene graph.

    ``source`` says where it came from (a data-set file path, or ``generator:seed=N``); ``meta``
    carries provenance fields that are informative only. ``floor_grids`` maps every floor node id to
    its plan (empty for a floor-less house); ``grid`` is then the first floor's plan.
    """

    id: str
    graph: SceneGraph
    grid: OccupancyGrid | None
    source: str
    meta: Mapping[str, object] = field(default_factory=dict)
    floor_grids: Mapping[str, OccupancyGrid] = field(default_factory=dict)

    def __post_init__(self) -> None:
        floors = tuple(n.id for n in self.graph.of_class(NodeClass.FLOOR))
        grid_less = self.grid is None and not self.floor_grids  # e.g. from Spark-DSG: travel on the graph
        if not grid_less and set(floors) != set(self.floor_grids):
            raise HouseError(
                f"house {self.id!r}: floor nodes {sorted(floors)} but plans for {sorted(self.floor_grids)}"
            )
        if floors and not grid_less and self.grid is not self.floor_grids[floors[0]]:
            raise HouseError(f"house {self.id!r}: grid must be the plan of the first floor {floors[0]!r}")
        object.__setattr__(self, "floor_grids", MappingProxyType(dict(self.floor_grids)))

    def rooms(self) -> tuple[str, ...]:
        return tuple(n.id for n in self.graph.of_class(NodeClass.ROOM))

    def floors(self) -> tuple[str, ...]:
        """Floor node ids in graph order (the generator's order is bottom to top); () when floor-less."""
        return tuple(n.id for n in self.graph.of_class(NodeClass.FLOOR))

    @property
    def is_multi_floor(self) -> bool:
        return bool(self.floor_grids)

    def grid_of(self, node_id: str) -> OccupancyGrid:
        """The plan of the floor holding ``node_id`` (``grid`` in a floor-less house)."""
        floor = self.graph.floor_of(node_id)
        if floor is None:
            if self.floor_grids:
                raise HouseError(f"house {self.id!r}: node {node_id!r} lies on no floor")
            return self.grid
        return self.floor_grids[floor]

    def object_types(self) -> tuple[str, ...]:
        return tuple(sorted({n.label for n in self.graph.of_class(NodeClass.OBJECT)}))
