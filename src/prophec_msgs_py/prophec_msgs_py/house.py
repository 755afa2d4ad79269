"""A household: the ground-truth scene graph with its floor plan.

Data-set houses (``prophec_msgs_py.dataset``) and generated houses (``prophec_sim.world.generator``)
are both ``House`` values, so every consumer treats them alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Mapping

from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph


@dataclass(frozen=True, eq=False)
class House:
    """Ground truth: every node (objects included), every edge, and the occupancy grid.

    ``grid`` is None for a house without a floor plan (imported from a Spark-DSG graph): travel is
    then measured on the scene graph.

    ``source`` says where it came from (a data-set file path, or ``generator:seed=N``); ``meta``
    carries provenance fields that are informative only.
    """

    id: str
    graph: SceneGraph
    grid: OccupancyGrid | None
    source: str
    meta: Mapping[str, object] = field(default_factory=dict)

    def rooms(self) -> tuple[str, ...]:
        return tuple(n.id for n in self.graph.of_class(NodeClass.ROOM))

    def object_types(self) -> tuple[str, ...]:
        return tuple(sorted({n.label for n in self.graph.of_class(NodeClass.OBJECT)}))
