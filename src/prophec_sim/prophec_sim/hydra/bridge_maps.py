"""The floor plans the ``dsg_bridge`` node serves for a live Spark-DSG graph: all-free grids, one per
floor, announced exactly as the sim announces a building's floors.

Hydra sends no occupancy map the bridge reads (places and mesh are not converted), so a floor's grid
is all free over the extent of that floor's nodes (positions and stand points) plus a margin: on a
floor the executor's A* drives the 8-connected shortest line. A graph with floors gets one such grid
per floor (``House.floor_grids``) and one ``MapFloor`` per floor from ``floor_maps.map_floors``, the
function the sim uses, so the executor routes across floors with ``building_navigation.plan_route``
and counts stairs and lifts exactly as for the sim. Why per floor and not one grid for all: the
storeys share one x-y frame, so a single grid lets the robot drive straight through the ceiling and
the executor's distances miss every stairs and lift cost. A floor-less graph keeps its one grid over
every node. Pure Python, no rclpy.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from prophec_msgs_py.floor_maps import map_floors
from prophec_msgs_py.house import House
from prophec_msgs_py.messages.types import MapFloor
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, Point, SceneGraph

#: ``House.source`` of the bridge's routing house (says the grids are not measured occupancy).
SOURCE = "dsg_bridge: all-free grids over the graph's extent"
#: Floor ids the bridge can publish: each names a topic ``map/<floor_id>``, so a ROS name token
#: (a letter or underscore, then letters, digits, underscores).
FLOOR_ID_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class BridgeMapError(ValueError):
    """A live graph whose floor plans cannot be published; the message names the floor."""


@dataclass(frozen=True)
class FloorPlan:
    """One grid the bridge publishes: ``floor`` None for a floor-less graph's one map on ``map``,
    else its announcement on ``map/<floor_id>``."""

    floor: MapFloor | None
    grid: OccupancyGrid

    @property
    def key(self) -> str | None:
        """The floor id (None: the floor-less map): what a newer plan replaces."""
        return None if self.floor is None else self.floor.floor_id


def free_grid(points: Iterable[Point], resolution_m: float, margin_m: float) -> OccupancyGrid:
    """An all-free grid covering ``points`` plus ``margin_m`` on every side (ValueError: no point)."""
    xs, ys = [], []
    for x, y in points:
        xs.append(x)
        ys.append(y)
    if not xs:
        raise ValueError("an all-free grid needs at least one point to cover")
    low_x, low_y = min(xs) - margin_m, min(ys) - margin_m
    width = int(np.ceil((max(xs) + margin_m - low_x) / resolution_m)) + 1
    height = int(np.ceil((max(ys) + margin_m - low_y) / resolution_m)) + 1
    return OccupancyGrid(np.zeros((height, width), dtype=bool), resolution_m, (low_x, low_y))


def _points(graph: SceneGraph, node_ids: Iterable[str]) -> list[Point]:
    return [p for i in node_ids for p in (graph.node(i).position, graph.node(i).stand_point)]


def bridge_house(house_id: str, graph: SceneGraph, resolution_m: float, margin_m: float) -> House:
    """``graph`` with all-free floor plans: one grid per floor over that floor's nodes (the building
    node, on no floor, is left out), or for a floor-less graph one grid over every node.
    ``BridgeMapError``: a floor id that cannot name its map topic."""
    floors = [n.id for n in graph.of_class(NodeClass.FLOOR)]
    for floor in floors:
        if not FLOOR_ID_PATTERN.fullmatch(floor):
            raise BridgeMapError(f"floor id {floor!r} cannot name a map topic (map/<floor_id> needs letters, "
                                 "digits and underscores, not starting with a digit)")
    if not floors:
        return House(house_id, graph, free_grid(_points(graph, (n.id for n in graph)), resolution_m, margin_m), SOURCE)
    members: dict[str, list[str]] = {f: [] for f in floors}
    for node in graph:
        floor = graph.floor_of(node.id)
        if floor is not None:
            members[floor].append(node.id)  # the floor node itself included: a floor is never empty
    grids = {f: free_grid(_points(graph, ids), resolution_m, margin_m) for f, ids in members.items()}
    return House(house_id, graph, grids[floors[0]], SOURCE, floor_grids=grids)


def floor_plans(house: House) -> tuple[FloorPlan, ...]:
    """What to publish for ``house``: its floors bottom to top with their announcements
    (``map_floors``, as the sim), or the one grid of a floor-less house."""
    floors = map_floors(house)
    if not floors:
        return (FloorPlan(None, house.grid),)
    return tuple(FloorPlan(f, house.floor_grids[f.floor_id]) for f in floors)


def _covers(old: OccupancyGrid, new: OccupancyGrid) -> bool:
    """Whether ``old`` spans all of ``new``'s extent (same resolution): then ``old`` still serves."""
    (ox, oy), (nx, ny) = old.origin, new.origin
    tol = old.resolution_m * 1e-6  # float slack of the extents' arithmetic, far below a cell
    return (math.isclose(old.resolution_m, new.resolution_m) and ox <= nx + tol and oy <= ny + tol
            and ox + old.width * old.resolution_m >= nx + new.width * new.resolution_m - tol
            and oy + old.height * old.resolution_m >= ny + new.height * new.resolution_m - tol)


class PublishedPlans:
    """The plans the bridge has published; ``update`` says which of a new graph's plans go out.

    A floor's grid is replaced only when the graph grew beyond it (a larger grid), so a graph that
    changes inside the mapped extent sends nothing; a floor is re-announced when its ``MapFloor``
    changed (a new floor changes every floor's count; a new stair hall changes its floor's skeleton).
    """

    def __init__(self) -> None:
        self._plans: dict[str | None, FloorPlan] = {}

    def update(self, plans: Iterable[FloorPlan]) -> list[FloorPlan]:
        """Record ``plans`` and return those to publish now (kept grids where they still cover)."""
        out = []
        for plan in plans:
            old = self._plans.get(plan.key)
            if old is not None and _covers(old.grid, plan.grid):
                if old.floor == plan.floor:
                    continue
                plan = FloorPlan(plan.floor, old.grid)  # re-announce the floor with its published grid
            self._plans[plan.key] = plan
            out.append(plan)
        return out
