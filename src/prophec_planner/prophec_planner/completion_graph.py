"""A hallucinated completion as a real ``SceneGraph``: the observed graph plus the imagined rooms,
furniture and floors, with the node ids the planners report them by.

Why apart from ``hallucination``: the planners never build this graph while planning (the array
overlays of ``Completion`` are what they score); the reference planner, pictures and the tests that
check the array arithmetic against ``SceneGraph.distance_matrix`` and the priors do.
"""

from __future__ import annotations

from collections.abc import Sequence

from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph

from prophec_planner.hallucination import RELATION_CODES, Completion, FloorLayout, HallucinationTables


def hallucinated_ids(completion: Completion) -> list[str]:
    """Node ids ``to_scene_graph`` gives the hallucinated nodes, in completion order."""
    ids = []
    per_slot: dict[int, int] = {}
    for is_room, slot in zip(completion.is_room.tolist(), completion.slot.tolist()):
        if is_room:
            ids.append(f"hallucinated/room{slot}")
        else:
            k = per_slot.get(slot, 0)
            per_slot[slot] = k + 1
            ids.append(f"hallucinated/room{slot}/furniture{k}")
    return ids


def to_scene_graph(
    observed: SceneGraph, frontier: Sequence[str], completion: Completion, tables: HallucinationTables,
    floors: FloorLayout | None = None,
) -> SceneGraph:
    """The completion as a validated ``SceneGraph`` (observed graph + hallucinated nodes and edges).

    Not used while planning (too slow for the hot loop); for visualisation and for tests that check
    the array arithmetic against ``SceneGraph.distance_matrix`` and the priors. Hallucinated rooms
    join their parent room with an ``adjacent`` edge (an unseen floor's entry: ``stairs`` / ``lift``)
    and the building with a ``contains`` edge (in a building: their floor, an unseen floor a
    ``hallucinated/floor<level>`` node of the building); hallucinated furniture of one room form a
    ``near`` clique. ``floors``: the ``FloorLayout`` the completion was drawn with.
    """
    ids = hallucinated_ids(completion)
    slot_id = list(frontier) + [f"hallucinated/room{s}" for s in range(len(frontier), completion.slot_parent.size)]
    root = observed.root
    nodes: list[Node] = []
    edges: list[Edge] = []
    by_slot: dict[int, list[str]] = {}
    floor_ids: dict[int, str] = dict(floors.floor_ids) if floors is not None else {}
    labels = tables.link_model.floor_labels or ()
    for i, node_id in enumerate(ids):
        position = (float(completion.positions[i, 0]), float(completion.positions[i, 1]))
        slot = int(completion.slot[i])
        if completion.is_room[i]:
            nodes.append(Node(node_id, NodeClass.ROOM, tables.room_labels[int(completion.room_row[i])], position))
            relation = Relation.ADJACENT
            holder = root
            if completion.slot_level is not None and completion.slot_relation is not None:
                relation = RELATION_CODES[int(completion.slot_relation[slot])]
                level = int(completion.slot_level[slot])
                if level not in floor_ids:
                    floor_ids[level] = f"hallucinated/floor{level}"
                    centre = observed.nodes[root].position if root is not None else position
                    nodes.append(Node(floor_ids[level], NodeClass.FLOOR, labels[level], centre))
                    if root is not None:
                        edges.append(Edge(root, floor_ids[level], Relation.CONTAINS))
                holder = floor_ids[level]
            edges.append(Edge(slot_id[int(completion.slot_parent[slot])], node_id, relation))
            if holder is not None:
                edges.append(Edge(holder, node_id, Relation.CONTAINS))
        else:
            label = tables.furniture_labels[int(completion.furniture_col[i])]
            nodes.append(Node(node_id, NodeClass.FURNITURE, label, position))
            edges.append(Edge(slot_id[slot], node_id, Relation.CONTAINS))
            by_slot.setdefault(slot, []).append(node_id)
    for members in by_slot.values():
        edges.extend(Edge(a, b, Relation.NEAR) for j, a in enumerate(members) for b in members[j + 1 :])
    return observed.with_changes(nodes, edges)
