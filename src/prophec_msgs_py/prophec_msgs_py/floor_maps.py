"""A multi-floor building's floor plans on the wire, both ends: what each floor's ``MapInfo``
carries, and the ``House`` a receiver rebuilds from them to route across floors.

Why a travel skeleton beside the grids: a route between floors (``world.building_navigation``) runs
over the ground truth's stairs and lifts, but the executor only holds the *observed* graph, which
names a stair hall or lift lobby only once the robot has been near one. The stairs, lifts and the
rooms they join are the building's structure, map knowledge like the occupancy grid, so the sim
announces them with the grids (``MapFloor``: the building and floor nodes, the floor's stairs and
lift rooms, their containment and transition edges). The receiver adds the skeleton to its
observed graph and gets a ``House`` whose routes equal the runner's on the ground truth: the same
grids, the same transition edges between the same stand points. Pure Python, no rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence

from prophec_msgs_py.house import House
from prophec_msgs_py.messages.types import MapFloor
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import TRANSITION_RELATIONS, Edge, NodeClass, Relation, SceneGraph


class FloorMapError(ValueError):
    """Announced floors that do not make a building (missing floors, a skeleton that does not fit)."""


def map_floors(house: House) -> tuple[MapFloor, ...]:
    """One ``MapFloor`` per floor of ``house`` (bottom to top; () for a floor-less house)."""
    graph = house.graph
    floors = house.floors()
    transitions = [e for e in graph.edges if e.relation in TRANSITION_RELATIONS]
    result = []
    for index, floor_id in enumerate(floors):
        portals = sorted({room for e in transitions for room in (e.source, e.target)
                          if graph.floor_of(room) == floor_id})
        ids = [*reversed(graph.ancestors(floor_id)), *portals]  # building ... floor, then its portal rooms
        containment = [Edge(parent, child, Relation.CONTAINS) for child in ids
                       if (parent := graph.parent(child)) is not None]
        touching = [e for e in transitions if e.source in portals or e.target in portals]
        result.append(MapFloor(floor_id=floor_id, index=index, count=len(floors),
                               nodes=tuple(graph.node(i) for i in ids), edges=(*containment, *touching)))
    return tuple(result)


def missing_floors(floors: Sequence[MapFloor]) -> str:
    """Why ``floors`` are not one whole building ('' = they are): counts that disagree, indices absent."""
    if not floors:
        return "no floor announced"
    counts = {f.count for f in floors}
    if len(counts) != 1:
        return f"floors announced with different floor counts {sorted(counts)}"
    (count,) = counts
    have = {f.index for f in floors}
    absent = [i for i in range(count) if i not in have]
    return f"floor indices {absent} of {count} not announced" if absent else ""


def navigation_house(house_id: str, observed: SceneGraph,
                     floors: Sequence[tuple[MapFloor, OccupancyGrid]]) -> House:
    """The ``House`` to route on: ``observed`` plus every floor's skeleton, with every floor's grid.

    Nodes and edges the observed graph has already stay as observed; ``FloorMapError`` names what
    does not fit (a floor missing, a skeleton edge to an unknown node, a floor without its grid)."""
    why = missing_floors([f for f, _ in floors])
    if why:
        raise FloorMapError(f"house {house_id}: {why}")
    nodes: dict[str, object] = {}
    edges: dict[tuple[str, str, Relation], Edge] = {}
    known_edges = {e.key for e in observed.edges}
    for floor, _ in sorted(floors, key=lambda item: item[0].index):
        for node in floor.nodes:
            if node.id not in observed and node.id not in nodes:
                nodes[node.id] = node
        for edge in floor.edges:
            if edge.key not in known_edges:
                edges.setdefault(edge.key, edge)
    try:
        graph = observed.with_changes(nodes.values(), edges.values())  # type: ignore[arg-type]
    except ValueError as exc:
        raise FloorMapError(f"house {house_id}: the floors' skeletons do not fit the observed graph: {exc}") from None
    grids = {floor.floor_id: grid for floor, grid in floors}
    floor_ids = [n.id for n in graph.of_class(NodeClass.FLOOR)]
    unplanned = sorted(set(floor_ids) - set(grids))
    if unplanned or not floor_ids:
        raise FloorMapError(f"house {house_id}: floors {unplanned or '(none)'} of the graph have no announced grid")
    try:
        return House(house_id, graph, grids[floor_ids[0]], "announced floor plans",
                     floor_grids={f: grids[f] for f in floor_ids})
    except ValueError as exc:
        raise FloorMapError(str(exc)) from None
