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
from prophec_msgs_py.messages.types import MapFloor
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import TRANSITION_RELATIONS, Point, SceneGraph, edge_weight_m
from prophec_msgs_py.sim_identity import MapBook, grid_digest

#: Key of the one plan of a floor-less house (``MapInfo.floor`` is None there).
SINGLE_FLOOR: str | None = None


@dataclass(frozen=True)
class Portal:
    """Stairs or a lift between two floors' plans: from ``point_a`` on ``floor_a`` to ``point_b`` on
    ``floor_b`` (the stand points of the rooms it joins) at ``cost_m`` metres-equivalent
    (``scene_graph.edge_weight_m``: plan-view length plus the transition cost), the cost the
    simulator's routes across floors (``prophec_sim.world.building_navigation``) charge."""

    floor_a: str
    point_a: Point
    floor_b: str
    point_b: Point
    cost_m: float


def portals_of(graph: SceneGraph) -> tuple[Portal, ...]:
    """Every stairs or lift edge of ``graph`` between rooms on floors, as a ``Portal`` (sorted, so the
    same building gives the same tuple whatever its edge order)."""
    found = []
    for edge in graph.edges:
        if edge.relation not in TRANSITION_RELATIONS:
            continue
        a, b = graph.node(edge.source), graph.node(edge.target)
        floor_a, floor_b = graph.floor_of(a.id), graph.floor_of(b.id)
        if floor_a is None or floor_b is None:
            continue
        found.append(Portal(floor_a, a.stand_point, floor_b, b.stand_point, edge_weight_m(a, b, edge.relation)))
    return tuple(sorted(found, key=lambda p: (p.floor_a, p.point_a, p.floor_b, p.point_b, p.cost_m)))


def skeleton_portals(floors: list[MapFloor]) -> tuple[Portal, ...]:
    """The portals of a building's announced floors (their stairs/lift skeletons, ``MapFloor``)."""
    nodes, edges = {}, {}
    for floor in floors:
        nodes.update({n.id: n for n in floor.nodes})
        edges.update({e.key: e for e in floor.edges})
    return portals_of(SceneGraph(list(nodes.values()), list(edges.values())))


@dataclass(frozen=True, eq=False)
class PlannerMaps:
    """One occupancy grid per floor id (``SINGLE_FLOOR`` for a floor-less house), and in a building the
    stairs and lifts joining the floors (``portals``). ``digest`` covers both."""

    grids: Mapping[str | None, OccupancyGrid]
    portals: tuple[Portal, ...] = ()
    digest: str = field(init=False)

    def __post_init__(self) -> None:
        if not self.grids:
            raise ValueError("PlannerMaps needs at least one grid")
        frozen = MappingProxyType(dict(self.grids))
        object.__setattr__(self, "grids", frozen)
        unplanned = sorted({f for p in self.portals for f in (p.floor_a, p.floor_b)} - set(frozen))
        if unplanned:
            raise ValueError(f"PlannerMaps: portals on floors {unplanned} that have no grid")
        combined = hashlib.sha256()
        for floor in sorted(frozen, key=lambda f: "" if f is None else f):
            combined.update(f"{floor}:{grid_digest(frozen[floor])};".encode())
        for portal in self.portals:
            combined.update(f"{portal.floor_a}{portal.point_a!r}>{portal.floor_b}{portal.point_b!r}"
                            f"={portal.cost_m!r};".encode())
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
            return cls(dict(house.floor_grids), portals_of(house.graph))
        if house.grid is not None:
            return cls({SINGLE_FLOOR: house.grid})
        return None


def maps_from_book(book: MapBook, instance: str, announced: bool,
                   previous: PlannerMaps | None = None) -> tuple[bool, PlannerMaps | None, str]:
    """The maps of sim ``instance`` from the grids and announcements ``book`` holds, as the planner
    node and bag verification assemble them: (ready, maps, what is missing when not ready).

    ``announced``: whether ``instance`` sent a ``MapInfo`` at all; a sim that announced none gives
    (True, None, '') (map-less decisions). A building's maps are whole only once every floor is
    announced and received (``MapBook.floors_for``), keyed by floor id like ``from_house``.
    ``previous`` is returned when it holds the very same grids (no re-hashing per decision)."""
    if not announced and not book.is_building(instance):
        return True, None, ""
    grids: dict[str | None, OccupancyGrid]
    if book.is_building(instance):
        floors, why = book.floors_for(instance)
        if why:
            return False, None, f"floor plans of sim instance {instance}: {why}"
        grids = {floor.floor_id: grid for floor, grid in floors}
        try:
            portals = skeleton_portals([floor for floor, _ in floors])
        except ValueError as exc:  # a skeleton that is no graph (hostile or corrupt announcements)
            return False, None, f"floor plans of sim instance {instance}: stairs/lift skeletons unusable: {exc}"
    else:
        grid = book.grid_for(instance)
        if grid is None:
            return False, None, f"the grid sim instance {instance} announced has not been received"
        grids, portals = {SINGLE_FLOOR: grid}, ()
    if previous is not None and previous.portals == portals and previous.grids.keys() == grids.keys() and all(
            previous.grids[f] is g for f, g in grids.items()):
        return True, previous, ""
    try:
        return True, PlannerMaps(grids, portals), ""
    except ValueError as exc:
        return False, None, f"floor plans of sim instance {instance}: {exc}"
