"""The Spark-DSG floor rule on hand-built graphs: a two-floor graph exports with floor metadata and
stacked heights and imports back equal; a foreign graph gets its floors from room tags or room heights
(one storey stays floor-less); contradicting floor metadata fails naming the room, floor or edge."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pytest
import spark_dsg
from prophec_msgs_py.scene_graph import FLOOR_LABELS, Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.spark_dsg_convert import (
    BUILDINGS_LAYER,
    NOMINAL_Z_M,
    OBJECTS_LAYER,
    ROOMS_LAYER,
    DsgConvertError,
    from_spark_dsg,
    to_spark_dsg,
)
from prophec_msgs_py.spark_dsg_floors import FLOOR_GAP_M, FLOOR_HEIGHT_M

C, A, N = Relation.CONTAINS, Relation.ADJACENT, Relation.NEAR


def two_floor_graph() -> SceneGraph:
    """An office with a ground floor (hall, kitchen) and a first floor (landing, office); stairs join
    hall and landing, a lift joins kitchen and office; a desk with a stapler upstairs."""
    return SceneGraph(
        [
            Node("b", NodeClass.BUILDING, "office_building", (5.0, 5.0)),
            Node("f0", NodeClass.FLOOR, "ground_floor", (5.0, 5.0), explored=True),
            Node("hall0", NodeClass.ROOM, "stair_hall", (2.0, 2.0), explored=True, furnished=True),
            Node("kitchen0", NodeClass.ROOM, "kitchenette", (7.0, 2.0)),
            Node("f1", NodeClass.FLOOR, "first_floor", (5.5, 5.0)),
            Node("landing0", NodeClass.ROOM, "stair_hall", (2.0, 2.0)),
            Node("office0", NodeClass.ROOM, "office", (7.0, 2.0)),
            Node("desk0", NodeClass.FURNITURE, "desk", (7.5, 2.5)),
            Node("stapler0", NodeClass.OBJECT, "stapler", (7.6, 2.7)),
        ],
        [
            Edge("b", "f0", C), Edge("f0", "hall0", C), Edge("f0", "kitchen0", C), Edge("hall0", "kitchen0", A),
            Edge("b", "f1", C), Edge("f1", "landing0", C), Edge("f1", "office0", C),
            Edge("landing0", "office0", A), Edge("hall0", "landing0", Relation.STAIRS),
            Edge("kitchen0", "office0", Relation.LIFT), Edge("office0", "desk0", C), Edge("desk0", "stapler0", C),
        ],
    )


def _by_name(dsg: Any, name: str) -> Any:
    return next(n for n in dsg.nodes if n.attributes.name == name)


def _set_edge_meta(dsg: Any, source: int, target: int, meta: dict[str, Any]) -> None:
    """Replace an edge's metadata (Spark-DSG hands out edge copies: remove and insert it again)."""
    assert dsg.remove_edge(source, target)
    info = spark_dsg.EdgeAttributes()
    info.metadata.set(meta)
    assert dsg.insert_edge(source, target, info)


def _clear_room_edges(dsg: Any) -> None:
    for source, target in [(e.source, e.target) for e in dsg.get_layer(ROOMS_LAYER).edges]:
        _set_edge_meta(dsg, source, target, {})


def _thaw(value: Any) -> Any:
    """Spark-DSG metadata as plain, editable dicts and lists (it hands out read-only mappings)."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_thaw(v) for v in value]
    return value


def _edit_meta(node: Any, change: Callable[[dict[str, Any]], None]) -> None:
    meta = _thaw(node.attributes.metadata.get())
    change(meta)
    node.attributes.metadata.set(meta)


def test_export_lists_floors_tags_rooms_and_stacks_heights() -> None:
    graph = two_floor_graph()
    dsg = to_spark_dsg(graph, "b1")
    assert {n.attributes.name for n in dsg.get_layer(ROOMS_LAYER).nodes} == {"hall0", "kitchen0", "landing0", "office0"}
    assert not any(n.attributes.name.startswith("f") for n in dsg.nodes)  # no floor node in Spark-DSG
    floors = _by_name(dsg, "b").attributes.metadata.get()["prophec"]["floors"]
    assert [(f["id"], f["label"], f["index"], f["elevation_m"]) for f in floors] == [
        ("f0", "ground_floor", 0, 0.0), ("f1", "first_floor", 1, FLOOR_HEIGHT_M)]
    assert _by_name(dsg, "office0").attributes.metadata.get()["prophec"]["floor"] == {
        "id": "f1", "label": "first_floor", "index": 1, "elevation_m": FLOOR_HEIGHT_M}
    for name, node_class, level in (("hall0", NodeClass.ROOM, 0), ("office0", NodeClass.ROOM, 1),
                                    ("desk0", NodeClass.FURNITURE, 1), ("stapler0", NodeClass.OBJECT, 1)):
        z = float(_by_name(dsg, name).attributes.position[2])
        assert z == pytest.approx(NOMINAL_Z_M[node_class] + level * FLOOR_HEIGHT_M), name
    building = _by_name(dsg, "b")
    assert sorted(dsg.get_node(c).attributes.name for c in building.children()) == [
        "hall0", "kitchen0", "landing0", "office0"]  # rooms hang off the building, as in Hydra
    kinds = {}
    for edge in dsg.get_layer(ROOMS_LAYER).edges:
        ends = sorted((dsg.get_node(edge.source).attributes.name, dsg.get_node(edge.target).attributes.name))
        kinds[tuple(ends)] = edge.info.metadata.get()["relation"]
    assert kinds == {("hall0", "kitchen0"): "adjacent", ("landing0", "office0"): "adjacent",
                     ("hall0", "landing0"): "stairs", ("kitchen0", "office0"): "lift"}


def test_a_two_floor_export_imports_back_equal_through_binary_and_json(tmp_path: Any) -> None:
    graph = two_floor_graph()
    dsg = to_spark_dsg(graph, "b1")
    for copy in (spark_dsg.DynamicSceneGraph.from_binary(dsg.to_binary()), _via_json(dsg, tmp_path)):
        imported = from_spark_dsg(copy)
        assert imported.exact and imported.graph == graph
        assert list(imported.graph.nodes) == list(graph.nodes) and imported.graph.edges == graph.edges
        assert imported.graph.floor_of("stapler0") == "f1" and imported.graph.node("f0").explored


def _via_json(dsg: Any, tmp_path: Any) -> Any:
    path = tmp_path / "g.json"
    dsg.save(str(path), include_mesh=False)
    return spark_dsg.DynamicSceneGraph.load(str(path))


def _foreign(dsg: Any) -> Any:
    """The export as a foreign graph: no prophec tag on the graph, so the import rules apply."""
    dsg.metadata.set({})
    return dsg


def test_a_foreign_graph_derives_floors_from_room_heights() -> None:
    graph = two_floor_graph()
    imported = from_spark_dsg(_foreign(to_spark_dsg(graph, "b1")))
    assert not imported.exact
    got = imported.graph
    floors = got.of_class(NodeClass.FLOOR)
    assert [(f.id, f.label) for f in floors] == [("floor0", FLOOR_LABELS[0]), ("floor1", FLOOR_LABELS[1])]
    room_at = {(r.position, got.floor_of(r.id)): r.id for r in got.of_class(NodeClass.ROOM)}
    hall, kitchen = room_at[((2.0, 2.0), "floor0")], room_at[((7.0, 2.0), "floor0")]
    landing, office = room_at[((2.0, 2.0), "floor1")], room_at[((7.0, 2.0), "floor1")]
    relations = {frozenset((e.source, e.target)): e.relation for e in got.edges if e.relation is not C}
    assert relations == {frozenset((hall, kitchen)): A, frozenset((landing, office)): A,
                         frozenset((hall, landing)): Relation.STAIRS, frozenset((kitchen, office)): Relation.LIFT}
    desk = next(n for n in got.of_class(NodeClass.FURNITURE))
    assert got.parent(desk.id) == office  # its room parent (the export's room -> object edge)
    assert [got.node(i).label for i in got.ancestors(got.children(desk.id)[0])] == [
        "stapler", "desk", "office", "first_floor", "house"]


def test_an_unmarked_edge_between_storeys_is_stairs_and_objects_go_to_their_storey() -> None:
    dsg = _foreign(to_spark_dsg(two_floor_graph(), "b1"))
    _clear_room_edges(dsg)  # Hydra marks no relation
    for edge in list(dsg.interlayer_edges):  # no room parents: objects placed by geometry
        if int(dsg.get_node(edge.target).layer.layer) == OBJECTS_LAYER:
            dsg.remove_edge(edge.source, edge.target)
    got = from_spark_dsg(dsg).graph
    transitions = [e.relation for e in got.edges if e.relation in (Relation.STAIRS, Relation.LIFT)]
    assert transitions == [Relation.STAIRS, Relation.STAIRS]
    desk = next(n for n in got.of_class(NodeClass.FURNITURE))
    assert got.floor_of(desk.id) == "floor1"  # x-y lies in both storeys' offices; z picks the upper one


def test_one_storey_stays_floor_less() -> None:
    dsg = _foreign(to_spark_dsg(two_floor_graph(), "b1"))
    for name in ("landing0", "office0"):  # bring the upper rooms down to within FLOOR_GAP_M
        node = _by_name(dsg, name)
        node.attributes.position = np.array([*list(node.attributes.position)[:2], NOMINAL_Z_M[NodeClass.ROOM]
                                             + 0.9 * FLOOR_GAP_M])
    _clear_room_edges(dsg)
    got = from_spark_dsg(dsg).graph
    assert not got.of_class(NodeClass.FLOOR)
    assert all(got.parent(r.id) == got.of_class(NodeClass.BUILDING)[0].id for r in got.of_class(NodeClass.ROOM))
    assert not [e for e in got.edges if e.relation in (Relation.STAIRS, Relation.LIFT)]


def test_foreign_rooms_can_name_their_floors() -> None:
    dsg = _foreign(to_spark_dsg(two_floor_graph(), "b1"))
    tags = {"hall0": "lobby", "kitchen0": "lobby", "landing0": "top", "office0": "top"}
    for name, floor in tags.items():
        node = _by_name(dsg, name)
        node.attributes.position = np.array([*list(node.attributes.position)[:2], 1.0])  # heights say nothing
        _edit_meta(node, lambda m, f=floor: m.update({"floor": {"id": f, "index": 0 if f == "lobby" else 1}}))
    got = from_spark_dsg(dsg).graph
    assert [(f.id, f.label) for f in got.of_class(NodeClass.FLOOR)] == [("lobby", "ground_floor"), ("top", "first_floor")]
    assert sorted(len(got.children(f.id)) for f in got.of_class(NodeClass.FLOOR)) == [2, 2]
    assert got.parent("lobby") == got.parent("top") == "B0"  # the buildings layer's node


# -- contradictions ------------------------------------------------------------------------------------


def _room_tag(field: str, value: Any) -> Callable[[dict[str, Any]], None]:
    return lambda meta: meta["prophec"]["floor"].update({field: value})


@pytest.mark.parametrize(("name", "change", "fault"), [
    ("office0", _room_tag("index", 0), "office0.*floor 'f1' index is 0 here but 1"),
    ("office0", _room_tag("label", "ground_floor"), "office0.*label"),
    ("office0", _room_tag("elevation_m", 0.0), "office0.*elevation_m"),
    ("office0", _room_tag("id", "f9"), "office0.*names floor 'f9'.*lacks"),
    ("office0", lambda m: m["prophec"].update({"floor": "f1"}), "office0.*must be a mapping"),
    ("office0", lambda m: m["prophec"].pop("floor"), "office0.*parent is floor 'f1'.*no 'floor' tag"),
    ("office0", lambda m: m["prophec"].update({"parent": "f0"}), "office0.*on floor 'f1' but its parent is 'f0'"),
    ("b", lambda m: m["prophec"]["floors"][1].update({"index": 0}), "floors 'f0' and 'f1' both have index 0"),
    ("b", lambda m: m["prophec"]["floors"][1].update({"id": "f0"}), "floor 'f0' is listed twice"),
    ("b", lambda m: m["prophec"]["floors"][0].pop("elevation_m"), "floor entry 0 lacks 'elevation_m'"),
    ("b", lambda m: m["prophec"]["floors"][0].update({"elevation_m": "high"}), "elevation_m must be a finite"),
    ("b", lambda m: m["prophec"].update({"floors": {"f0": 0}}), "'floors' must be a list"),
])
def test_an_export_with_contradicting_floor_metadata_names_what_is_wrong(
        name: str, change: Callable[[dict[str, Any]], None], fault: str) -> None:
    dsg = to_spark_dsg(two_floor_graph(), "b1")
    _edit_meta(_by_name(dsg, name), change)
    with pytest.raises(DsgConvertError, match=f"inconsistent floor metadata: .*{fault}"):
        from_spark_dsg(dsg)


def test_an_edge_naming_another_floor_is_refused() -> None:
    dsg = to_spark_dsg(two_floor_graph(), "b1")
    building, office = _by_name(dsg, "b"), _by_name(dsg, "office0")
    _set_edge_meta(dsg, building.id.value, office.id.value, {"relation": "contains", "order": 6, "floor": "f0"})
    with pytest.raises(DsgConvertError, match="names floor 'f0', but 'office0' is not on it"):
        from_spark_dsg(dsg)


def test_foreign_floor_tags_on_some_rooms_only_or_disagreeing_are_refused() -> None:
    dsg = _foreign(to_spark_dsg(two_floor_graph(), "b1"))
    _edit_meta(_by_name(dsg, "hall0"), lambda m: m.update({"floor": {"id": "lobby"}}))
    with pytest.raises(DsgConvertError, match="no 'floor' metadata while other rooms name their floor"):
        from_spark_dsg(dsg)
    for name, tag in (("kitchen0", {"id": "lobby", "index": 1}), ("landing0", {"id": "top"}),
                      ("office0", {"id": "top"})):
        _edit_meta(_by_name(dsg, name), lambda m, t=tag: m.update({"floor": t}))
    with pytest.raises(DsgConvertError, match="floor 'lobby' is .*index.* here but"):
        from_spark_dsg(dsg)


def test_a_foreign_stairs_edge_within_one_storey_is_refused() -> None:
    dsg = _foreign(to_spark_dsg(two_floor_graph(), "b1"))
    hall, kitchen = _by_name(dsg, "hall0"), _by_name(dsg, "kitchen0")
    _set_edge_meta(dsg, hall.id.value, kitchen.id.value, {"relation": "stairs"})
    with pytest.raises(DsgConvertError, match="marked stairs but both on floor 'floor0'"):
        from_spark_dsg(dsg)


def test_the_buildings_layer_holds_one_building() -> None:
    dsg = to_spark_dsg(two_floor_graph(), "b1")
    assert [n.attributes.name for n in dsg.get_layer(BUILDINGS_LAYER).nodes] == ["b"]
