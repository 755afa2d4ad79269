"""The household world: ground truth kept apart from what the robot has observed.

As in pomdp-py, the environment holds the true state (the ``House``) and hands out observations; the
planner only ever sees ``World.observed``, a ``SceneGraph`` made of the ground-truth ``Node`` objects
that have been revealed so far (rebuilt with ``dataclasses.replace`` only to set ``explored`` or, in
the partially observed scenario, to hide the contour and doorways of rooms not yet entered).

Revealing rules (the project's shared "world semantics"):

* fully known: the building, every room (contour, doorways), every furniture piece and every
  building->room, adjacent, room->furniture and near edge are known at the start; objects are not.
* partially observed: the building, the start room, and the neighbours through its doorways as
  unexplored room nodes (id, label, position only) with the start room's adjacent edges.
* the start room is explored at the start in both scenarios.
* every observed room carries an explicit ``furnished`` flag (its furniture is known): True in the
  fully known scenario and for entered rooms, False for rooms seen only through a doorway.
* entering a room for the first time reveals its furniture (+ near edges), its doorways (neighbour
  rooms appear as unexplored room nodes with adjacent and building->room edges) and the objects lying
  directly in it; checking a furniture piece reveals the objects on it, and enters its room first if
  the robot never was there (fully known scenario).
* a check's ``found`` = the target type is among the objects that this check revealed (perfect sensing).

Multi-floor buildings (floor nodes between the building and its rooms) add two rules, and nothing
changes for floor-less houses:

* a floor becomes known together with the first of its rooms that becomes known (the floor node,
  its building->floor edge and the floor->room edges of its known rooms); in the fully known
  scenario every floor is known at the start;
* ``stairs`` and ``lift`` edges are doorways to other floors: entering a stair hall reveals the stair
  halls above and below it, entering a lift lobby the lift lobbies of every other floor (as
  unexplored rooms, with their floors). The robot therefore discovers another floor only by going to
  its stair hall or lift lobby, as a person would.

Every check returns a ``Reveal`` holding exactly the added/updated nodes and the added edges, so a
ROS simulator can publish it as a delta: ``previous.with_changes(reveal.nodes, reveal.edges)`` is the
new observed graph.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass, replace

from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Scenario

LOG = logging.getLogger(__name__)


#: Lateral relations a robot in a room sees through: doorways, and stairs and lifts to other floors.
_DOORWAY_RELATIONS = frozenset({Relation.ADJACENT, Relation.STAIRS, Relation.LIFT})


class WorldError(ValueError):
    """Bad world set-up or an impossible check; the message names the id and why."""


@dataclass(frozen=True)
class Reveal:
    """What one check (or the initial observation) added to the observed graph."""

    checked: str
    found: bool
    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]

    @property
    def revealed_ids(self) -> tuple[str, ...]:
        """Ids of the nodes added or updated, in ``nodes`` order."""
        return tuple(node.id for node in self.nodes)


@dataclass(frozen=True)
class _RoomTruth:
    """A room's ground-truth neighbourhood, precomputed once per world."""

    furniture: tuple[str, ...]
    objects: tuple[str, ...]  # lying directly in the room
    contains_edges: tuple[Edge, ...]  # room -> furniture
    near_edges: tuple[Edge, ...]  # among this room's furniture
    object_edges: tuple[Edge, ...]  # room -> object
    adjacent: tuple[tuple[str, Edge], ...]  # (neighbour room, adjacent / stairs / lift edge)
    parent_edges: tuple[Edge, ...]  # building -> room, or floor -> room then building -> floor
    floor: str | None  # the floor node holding the room (None in a floor-less house)


class World:
    """One search episode's environment: a house, a scenario, a start room and a target type."""

    def __init__(self, house: House, scenario: Scenario | str, start_room: str, target: str) -> None:
        try:
            self._scenario = Scenario(scenario)
        except ValueError:
            known = ", ".join(s.value for s in Scenario)
            raise WorldError(f"unknown scenario {scenario!r}; known: {known}") from None
        truth = house.graph
        if start_room not in truth or truth.node(start_room).node_class is not NodeClass.ROOM:
            raise WorldError(
                f"start room {start_room!r} is not a room of house {house.id!r}; rooms: {list(house.rooms())}"
            )
        if not isinstance(target, str) or not target.strip():
            raise WorldError(f"target must be a non-empty object type word, got {target!r}")
        self._house = house
        self._truth = truth
        self._target = target.strip()
        self._start_room = start_room
        self._rooms = self._index_rooms(truth)
        self._furniture_objects = self._index_furniture(truth)
        if self._target not in {n.label for n in truth.of_class(NodeClass.OBJECT)}:
            LOG.info("target %r does not occur in house %s: the episode will end exhausted", self._target, house.id)

        self._entered: set[str] = set()
        self._robot_node = start_room
        self._checked: list[str] = []
        self._observed = SceneGraph(())
        initial = self._initial_changes()
        self._observed = SceneGraph(initial.nodes, initial.edges)
        self._initial = initial
        self._found = initial.found
        if initial.found:
            LOG.info("target %r is visible in start room %s at the start", self._target, start_room)

    # -- ground-truth indexes (built once) -------------------------------------------------------

    @staticmethod
    def _index_rooms(truth: SceneGraph) -> dict[str, _RoomTruth]:
        furniture_room: dict[str, str] = {}
        for node in truth.of_class(NodeClass.FURNITURE):
            room = truth.parent(node.id)
            if room is not None:
                furniture_room[node.id] = room
        contains: dict[str, list[Edge]] = {}
        objects: dict[str, list[Edge]] = {}
        near: dict[str, list[Edge]] = {}
        adjacent: dict[str, list[tuple[str, Edge]]] = {}
        building: dict[str, Edge] = {}
        floor_edge: dict[str, Edge] = {}
        for edge in truth.edges:
            src, dst = truth.node(edge.source), truth.node(edge.target)
            if edge.relation is Relation.CONTAINS:
                if src.node_class is NodeClass.BUILDING:
                    building[dst.id] = edge
                elif src.node_class is NodeClass.FLOOR:
                    floor_edge[dst.id] = edge
                elif src.node_class is NodeClass.ROOM and dst.node_class is NodeClass.FURNITURE:
                    contains.setdefault(src.id, []).append(edge)
                elif src.node_class is NodeClass.ROOM and dst.node_class is NodeClass.OBJECT:
                    objects.setdefault(src.id, []).append(edge)
            elif edge.relation in _DOORWAY_RELATIONS:
                adjacent.setdefault(edge.source, []).append((edge.target, edge))
                adjacent.setdefault(edge.target, []).append((edge.source, edge))
            elif edge.relation is Relation.NEAR:
                room = furniture_room.get(edge.source)
                if room is not None:
                    near.setdefault(room, []).append(edge)
        rooms: dict[str, _RoomTruth] = {}
        for node in truth.of_class(NodeClass.ROOM):
            rid = node.id
            on_floor = floor_edge.get(rid)
            if on_floor is not None:
                up = building.get(on_floor.source)
                parent_edges: tuple[Edge, ...] = (on_floor,) if up is None else (on_floor, up)
            else:
                parent_edges = (building[rid],) if rid in building else ()
            rooms[rid] = _RoomTruth(
                furniture=tuple(e.target for e in contains.get(rid, ())),
                objects=tuple(e.target for e in objects.get(rid, ())),
                contains_edges=tuple(contains.get(rid, ())),
                near_edges=tuple(near.get(rid, ())),
                object_edges=tuple(objects.get(rid, ())),
                adjacent=tuple(adjacent.get(rid, ())),
                parent_edges=parent_edges,
                floor=on_floor.source if on_floor is not None else None,
            )
        return rooms

    @staticmethod
    def _index_furniture(truth: SceneGraph) -> dict[str, tuple[Edge, ...]]:
        """Per furniture piece, its furniture -> object edges."""
        found: dict[str, list[Edge]] = {}
        for edge in truth.edges:
            if edge.relation is Relation.CONTAINS and truth.node(edge.source).node_class is NodeClass.FURNITURE:
                found.setdefault(edge.source, []).append(edge)
        return {fid: tuple(edges) for fid, edges in found.items()}

    # -- node views of ground truth ----------------------------------------------------------------

    def _as_known(self, node_id: str, explored: bool) -> Node:
        """The ground-truth node with the given explored flag, as the robot may know it.

        Rooms not yet entered in the partially observed scenario lose contour and doorways: those
        are only seen from inside. Every room says explicitly whether its furniture is known
        (``furnished``): in the fully known scenario always, else once entered.
        """
        node = self._truth.node(node_id)
        if node.node_class is NodeClass.ROOM:
            furnished = explored or self._scenario is Scenario.FULLY_KNOWN
            if not furnished and (node.contour or node.doorways):
                return replace(node, explored=False, contour=(), doorways=(), furnished=False)
            if node.explored != explored or node.furnished is not furnished:
                return replace(node, explored=explored, furnished=furnished)
            return node
        if node.is_container and node.explored != explored:
            return replace(node, explored=explored)
        return node

    # -- revealing -------------------------------------------------------------------------------

    def _initial_changes(self) -> Reveal:
        nodes: dict[str, Node] = {}
        edges: list[Edge] = []
        root = self._truth.root
        if root is not None:
            nodes[root] = self._truth.node(root)
        if self._scenario is Scenario.FULLY_KNOWN:
            for floor in self._truth.of_class(NodeClass.FLOOR):
                nodes[floor.id] = floor
            for rid, room in self._rooms.items():
                nodes[rid] = self._as_known(rid, explored=False)
                for fid in room.furniture:
                    nodes[fid] = self._as_known(fid, explored=False)
            objects = {n.id for n in self._truth.of_class(NodeClass.OBJECT)}
            edges.extend(
                e for e in self._truth.edges if e.source not in objects and e.target not in objects
                and e.source in nodes and e.target in nodes
            )
        edge_keys = {edge.key for edge in edges}
        start_nodes, start_edges, found = self._enter_room(self._start_room, nodes, edge_keys)
        nodes.update((n.id, n) for n in start_nodes)
        edges.extend(start_edges)
        return Reveal(self._start_room, found, tuple(nodes.values()), tuple(edges))

    def _enter_room(
        self, room_id: str, pending: dict[str, Node], pending_edge_keys: set[tuple[str, str, Relation]]
    ) -> tuple[list[Node], list[Edge], bool]:
        """Nodes/edges revealed by entering ``room_id``, beyond those observed or already pending.

        Marks the room entered. Returns (nodes, edges, found among the revealed in-room objects).
        """
        room = self._rooms[room_id]
        self._entered.add(room_id)
        observed = self._observed
        known_edges = {edge.key for edge in observed.edges} | pending_edge_keys
        nodes: dict[str, Node] = {room_id: self._as_known(room_id, explored=True)}
        edges: list[Edge] = []

        def unknown(node_id: str) -> bool:
            return node_id not in observed and node_id not in pending and node_id not in nodes

        def add_edge(edge: Edge | None) -> None:
            if edge is not None and edge.key not in known_edges:
                known_edges.add(edge.key)
                edges.append(edge)

        def add_parents(of: _RoomTruth) -> None:
            if of.floor is not None and unknown(of.floor):
                nodes[of.floor] = self._truth.node(of.floor)
            for parent_edge in of.parent_edges:
                add_edge(parent_edge)

        add_parents(room)
        for fid in room.furniture:
            if unknown(fid):
                nodes[fid] = self._as_known(fid, explored=False)
        for edge in (*room.contains_edges, *room.near_edges):
            add_edge(edge)
        for neighbour, edge in room.adjacent:
            if unknown(neighbour):
                nodes[neighbour] = self._as_known(neighbour, explored=False)
                add_parents(self._rooms[neighbour])
            add_edge(edge)
        found = False
        for oid in room.objects:
            if unknown(oid):
                obj = self._truth.node(oid)
                nodes[oid] = obj
                found = found or obj.label == self._target
        for edge in room.object_edges:
            add_edge(edge)
        return list(nodes.values()), edges, found

    def check(self, leaf_id: str) -> Reveal:
        """Move to ``leaf_id`` (an unexplored container of the observed graph) and look.

        Raises ``WorldError`` for ids the robot does not know, non-containers and explored containers.
        """
        if not isinstance(leaf_id, str) or leaf_id not in self._observed:
            raise WorldError(
                f"cannot check {leaf_id!r}: it is not a node of the observed graph "
                "(unknown or hallucinated ids are not executable)"
            )
        node = self._observed.node(leaf_id)
        if not node.is_container:
            raise WorldError(f"cannot check {leaf_id!r}: a {node.node_class.value} node is not a container")
        if node.explored:
            raise WorldError(f"cannot check {leaf_id!r}: it is already explored (checked before or seen from inside)")

        pending: dict[str, Node] = {}
        edges: list[Edge] = []
        found = False
        if node.node_class is NodeClass.ROOM:
            room_nodes, room_edges, found = self._enter_room(leaf_id, pending, set())
            pending.update((n.id, n) for n in room_nodes)
            edges.extend(room_edges)
        else:
            room_id = self._truth.parent(leaf_id)
            if room_id is not None and room_id not in self._entered:
                room_nodes, room_edges, found = self._enter_room(room_id, pending, set())
                pending.update((n.id, n) for n in room_nodes)
                edges.extend(room_edges)
            pending[leaf_id] = self._as_known(leaf_id, explored=True)
            for edge in self._furniture_objects.get(leaf_id, ()):
                obj = self._truth.node(edge.target)
                pending[obj.id] = obj
                edges.append(edge)
                found = found or obj.label == self._target

        reveal = Reveal(leaf_id, found, tuple(pending.values()), tuple(edges))
        self._observed = self._observed.with_changes(reveal.nodes, reveal.edges)
        self._robot_node = leaf_id
        self._checked.append(leaf_id)
        self._found = self._found or found
        LOG.debug(
            "checked %s: %d nodes, %d edges revealed, found=%s", leaf_id, len(reveal.nodes), len(reveal.edges), found
        )
        return reveal

    # -- read-only views -------------------------------------------------------------------------

    @property
    def observed(self) -> SceneGraph:
        """What the robot knows now (never more of the ground truth than has been revealed)."""
        return self._observed

    @property
    def robot_node(self) -> str:
        """Where the robot stands: the start room, then the last checked container."""
        return self._robot_node

    @property
    def found(self) -> bool:
        """True once any observation (the initial one included) revealed an object of the target type."""
        return self._found

    @property
    def checked(self) -> tuple[str, ...]:
        """Containers checked so far, in order."""
        return tuple(self._checked)

    @property
    def exhausted(self) -> bool:
        """No unexplored container is left to check."""
        return not self._observed.candidate_leaves()

    @property
    def target(self) -> str:
        return self._target

    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def start_room(self) -> str:
        return self._start_room

    @property
    def house(self) -> House:
        """Ground truth (for evaluation and drawing only, never for the planner)."""
        return self._house

    def initial_reveal(self) -> Reveal:
        """The whole initial observed graph as one ``Reveal`` (``checked`` = the start room): a snapshot."""
        return self._initial

    def target_containers(self) -> tuple[str, ...]:
        """Ground truth: the containers (furniture, or the room for in-room objects) holding the target."""
        containers: dict[str, None] = {}
        for node in self._truth.of_class(NodeClass.OBJECT):
            if node.label == self._target:
                parent = self._truth.parent(node.id)
                if parent is not None:
                    containers[parent] = None
        return tuple(containers)


def apply_reveals(graph: SceneGraph, reveals: Iterable[Reveal]) -> SceneGraph:
    """Replay reveals onto a graph (what a subscriber to the delta stream reconstructs)."""
    for reveal in reveals:
        graph = graph.with_changes(reveal.nodes, reveal.edges)
    return graph
