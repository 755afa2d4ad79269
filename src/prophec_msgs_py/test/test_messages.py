"""Tests of the JSON message contract: round trips, golden samples, malformed input, receiver rules."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prophec_msgs_py import messages as msgs
from prophec_msgs_py.messages import codec
from prophec_msgs_py.messages import (
    MAX_DEPTH,
    MAX_EXCERPT_CHARS,
    MAX_ID_LENGTH,
    MAX_NODES,
    MAX_PAYLOAD_BYTES,
    MAX_STRING_LENGTH,
    MESSAGE_TYPES,
    Arrival,
    CancelRequest,
    EpisodeStatus,
    ErrorReport,
    GoalAck,
    LeafGoal,
    MapInfo,
    Message,
    MessageError,
    Observation,
    SceneGraphReceiver,
    SceneGraphUpdate,
    SearchRequest,
    SequenceGapError,
    SnapshotRequest,
    UpdateKind,
    apply_update,
    decode,
    delta_between,
    describe,
    encode,
    snapshot_of,
    to_wire,
)
from prophec_msgs_py.scene_graph import Edge, LeafRule, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import (
    FLOOR_HALLUCINATION_DEFAULT,
    HALLUCINATION_MODEL_DEFAULT,
    UNSEEN_FLOOR_ROOMS_DEFAULT,
    EpisodeState,
    FloorHallucination,
    HallucinationModel,
    Metric,
    Method,
    PlannerConfig,
    Scenario,
)

GOLDEN_DIR = Path(__file__).parent / "golden"

#: Modest, derandomised hypothesis runs: the file stays at a few seconds and reproduces exactly.
FAST = settings(
    max_examples=100, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)


# -- sample data ----------------------------------------------------------------------------------


def small_house() -> SceneGraph:
    """Building, two rooms (kitchen explored), furniture with near edge, one object."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (7.0, 7.0)),
        Node(
            "kitchen0", NodeClass.ROOM, "kitchen", (3.5, 4.25), approach=(3.5, 4.0), explored=True,
            contour=((1.0, 1.0), (6.0, 1.0), (6.0, 7.5), (1.0, 7.5)), doorways=((6.0, 4.0),),
        ),
        Node("bedroom0", NodeClass.ROOM, "bedroom", (9.0, 4.0)),
        Node("fridge0", NodeClass.FURNITURE, "fridge", (2.0, 2.0), approach=(2.5, 2.0)),
        Node("counter0", NodeClass.FURNITURE, "counter", (4.0, 1.5), approach=(4.0, 2.0), explored=True),
        Node("mug3", NodeClass.OBJECT, "mug", (4.125, 1.25)),
    ]
    edges = [
        Edge("house", "kitchen0", Relation.CONTAINS),
        Edge("house", "bedroom0", Relation.CONTAINS),
        Edge("kitchen0", "bedroom0", Relation.ADJACENT),
        Edge("kitchen0", "fridge0", Relation.CONTAINS),
        Edge("kitchen0", "counter0", Relation.CONTAINS),
        Edge("fridge0", "counter0", Relation.NEAR),
        Edge("counter0", "mug3", Relation.CONTAINS),
    ]
    return SceneGraph(nodes, edges)


def small_house_after_bedroom() -> SceneGraph:
    """``small_house`` after the robot entered the bedroom: explored, contour, one bed revealed."""
    graph = small_house()
    bedroom = replace(
        graph.node("bedroom0"), explored=True, contour=((6.5, 1.0), (11.0, 1.0), (11.0, 7.0), (6.5, 7.0)),
        doorways=((6.0, 4.0),), furnished=True,
    )
    bed = Node("bed0", NodeClass.FURNITURE, "bed", (9.5, 5.0), approach=(9.0, 5.0))
    return graph.with_changes([bedroom, bed], [Edge("bedroom0", "bed0", Relation.CONTAINS)])


GOLDEN: dict[str, Message] = {
    "scene_graph_update_snapshot": snapshot_of(small_house(), seq=4, house_id="house0007", episode_id="ep-0007-laptop",
                                               sim_instance="house0007@4242-18a2b3c4d5e6f708"),
    "scene_graph_update_delta": delta_between(
        small_house(), small_house_after_bedroom(), seq=5, house_id="house0007", episode_id="ep-0007-laptop"
    ),
    "search_request": SearchRequest(
        episode_id="ep-0007-laptop", target="laptop", method=Method.PROPHEC_MINILM, scenario=Scenario.PARTIALLY_OBSERVED,
        start_room="kitchen0",
        planner=PlannerConfig(  # every field explicit: the golden file must not follow default changes
            horizon=3, trajectories=50, hallucinations=3, eta_per_m=0.05, temperature=0.5, similarity_scale=10.0,
            max_rooms=6, max_furniture_per_room=6, max_decisions=200, seed=42, leaf_rule=LeafRule.PAPER,
            floor_hallucination=FloorHallucination.UNSEEN_FLOORS, unseen_floor_rooms=3,
            hallucination_model=HallucinationModel.FITTED, metric=Metric.GRID,
        ),
    ),
    "leaf_goal": LeafGoal(
        episode_id="ep-0007-laptop", decision_index=1, node_id="bedroom0", position=(9.0, 4.0),
        method=Method.PROPHEC_MINILM, belief={"bedroom0": 0.625, "fridge0": 0.375},
        first_actions=("bedroom0", "bedroom0", "fridge0"), best_values=(0.5, 0.4375, 0.25),
        planning_time_s=0.125, seed=1234567890123, map_digest="5e" * 32,
    ),
    "observation": Observation(
        episode_id="ep-0007-laptop", decision_index=1, node_reached="bedroom0", found=False,
        revealed_node_ids=("bedroom0", "bed0"), path_length_m=6.75, reached=True, reason="", graph_seq=5,
        sim_instance="house0007@4242-18a2b3c4d5e6f708", house_id="house0007",
    ),
    "goal_ack": GoalAck(
        episode_id="ep-0007-laptop", decision_index=1, node_id="bedroom0", path_length_m=6.75, expected_s=6.75,
    ),
    "map_info": MapInfo(
        sim_instance="house0007@4242-18a2b3c4d5e6f708", house_id="house0007",
        digest="9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08", width=800, height=800,
        resolution_m=0.02,
    ),
    "map_info_floor": MapInfo(
        sim_instance="office36-s0@4242-18a2b3c4d5e6f708", house_id="office36-s0",
        digest="9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08", width=300, height=300,
        resolution_m=0.05, floor=msgs.MapFloor(
            floor_id="floor1", index=1, count=3,
            nodes=(Node("building", NodeClass.BUILDING, "office_building", (7.9, 9.7)),
                   Node("floor1", NodeClass.FLOOR, "first_floor", (7.9, 9.7)),
                   Node("stair_hall1", NodeClass.ROOM, "stair_hall", (5.1, 9.7))),
            edges=(Edge("building", "floor1", Relation.CONTAINS), Edge("floor1", "stair_hall1", Relation.CONTAINS),
                   Edge("stair_hall0", "stair_hall1", Relation.STAIRS)),
        ),
    ),
    "observation_unreached": Observation(
        episode_id="ep-0007-laptop", decision_index=2, node_reached="bed0", found=False, path_length_m=0.0,
        reached=False, reason="goal cell (120, 455) is occupied", graph_seq=5,
    ),
    "arrival": Arrival(
        episode_id="ep-0007-laptop", decision_index=1, node_id="bedroom0", path_length_m=6.75, reached=True, reason="",
    ),
    "arrival_unreached": Arrival(
        episode_id="ep-0007-laptop", decision_index=2, node_id="bed0", path_length_m=0.0, reached=False,
        reason="unreachable: goal cell (120, 455) is occupied",
    ),
    "episode_status": EpisodeStatus(
        episode_id="ep-0007-laptop", state=EpisodeState.FOUND, reason="laptop on bed0", decisions=3,
        found_at="bed0", stamp_s=12.5,
    ),
    "error_report": ErrorReport(
        node="prophec_planner", topic="/prophec/leaf_goal",
        reason="leaf_goal.belief['r1']: NaN is not a finite number", excerpt='{"schema":"prophec/leaf_goal/1","belie',
    ),
    "snapshot_request": SnapshotRequest(requester="prophec_planner", reason="gap: expected 6, got 8"),
    "cancel_request": CancelRequest(episode_id="ep-0007-laptop", requester="prophec_search", reason="Ctrl-C"),
}


#: An innermost array spread over lines by ``json.dumps(indent=...)`` (points, id lists).
_INNER_ARRAY = re.compile(r"\[\s+([^\[\]{}]*?)\s+\]")


def pretty(wire: dict) -> str:
    """Indented JSON with innermost arrays kept on one line, so golden files read like the wire form."""
    text = json.dumps(wire, indent=2, ensure_ascii=False)
    return _INNER_ARRAY.sub(lambda m: "[" + re.sub(r",\s+", ", ", m.group(1)) + "]", text)


def golden_text(name: str) -> str:
    return (GOLDEN_DIR / f"{name}.json").read_text(encoding="utf-8")


def canonical(text: str) -> str:
    """The compact form ``encode`` produces, of a pretty-printed golden file."""
    return json.dumps(json.loads(text), ensure_ascii=False, separators=(",", ":"))


def wire_of(msg: Message) -> dict:
    return json.loads(encode(msg))


def text_of(wire: dict) -> str:
    return json.dumps(wire, ensure_ascii=False)


def rejects(payload: str | bytes, path: str, *fragments: str, expected: type[Message] | None = None) -> MessageError:
    """Assert ``decode`` raises MessageError at ``path`` whose reason contains every fragment."""
    with pytest.raises(MessageError) as info:
        decode(payload, expected)
    err = info.value
    assert err.path == path, str(err)
    for fragment in fragments:
        assert fragment in err.reason, str(err)
    assert str(err).startswith(f"{path}: ")
    return err


# -- golden samples -------------------------------------------------------------------------------


def regenerate_golden_files() -> None:
    """Rewrite the golden files from ``GOLDEN`` (run this module as a script after a deliberate
    contract change: ``python src/prophec_msgs_py/test/test_messages.py``)."""
    GOLDEN_DIR.mkdir(exist_ok=True)
    for name, msg in GOLDEN.items():
        (GOLDEN_DIR / f"{name}.json").write_text(pretty(to_wire(msg)) + "\n", encoding="utf-8")


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_decodes_to_expected_and_encodes_stably(name: str) -> None:
    text = golden_text(name)
    expected = GOLDEN[name]
    decoded = decode(text, type(expected))
    assert decoded == expected
    assert encode(expected) == canonical(text)  # byte-stable wire form
    assert encode(decoded) == encode(expected)
    assert decode(text.encode("utf-8")) == expected  # bytes in, same result


def test_every_registered_message_has_a_golden_sample() -> None:
    covered = {type(msg) for msg in GOLDEN.values()}
    assert covered == set(MESSAGE_TYPES.values())
    assert set(MESSAGE_TYPES) == {f"prophec/{cls.NAME}/1" for cls in MESSAGE_TYPES.values()}
    assert {path.stem for path in GOLDEN_DIR.glob("*.json")} == set(GOLDEN)


def test_golden_wire_form_of_node_and_edge() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    kitchen = next(n for n in wire["nodes"] if n["id"] == "kitchen0")
    assert list(kitchen) == ["id", "class", "label", "position", "approach", "explored", "contour", "doorways",
                             "furnished"]
    assert kitchen["furnished"] is None  # not set: the planner infers it from the contour (sim convention)
    assert kitchen["position"] == [3.5, 4.25] and kitchen["doorways"] == [[6.0, 4.0]]
    assert next(n for n in wire["nodes"] if n["id"] == "house")["approach"] is None
    assert wire["edges"][0] == {"source": "house", "target": "kitchen0", "relation": "contains"}
    assert list(wire)[:2] == ["schema", "kind"]


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_describe_is_one_line(name: str) -> None:
    line = describe(GOLDEN[name])
    assert line.startswith(GOLDEN[name].NAME + " ") and "\n" not in line


def test_describe_examples() -> None:
    assert describe(GOLDEN["scene_graph_update_delta"]) == (
        "scene_graph_update delta seq=5 house=house0007 episode=ep-0007-laptop: 2 nodes, 1 edges"
    )
    assert "bedroom0" in describe(GOLDEN["leaf_goal"]) and "p=0.625" in describe(GOLDEN["leaf_goal"])
    assert "UNREACHED (goal cell (120, 455) is occupied)" in describe(GOLDEN["observation_unreached"])


# -- hypothesis strategies ------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)
points = st.tuples(finite, finite)
labels = st.text(min_size=1, max_size=12)
ids = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_-/", min_size=1, max_size=16)


@st.composite
def scene_graphs(draw: st.DrawFn, max_rooms: int = 5) -> SceneGraph:
    """Valid graphs, nodes ordered so every prefix is closed under parents (for delta tests)."""
    nodes: list[Node] = []
    edges: list[Edge] = []
    with_building = draw(st.booleans())
    if with_building:
        nodes.append(Node("b", NodeClass.BUILDING, draw(labels), draw(points)))
    rooms: list[str] = []
    for r in range(draw(st.integers(0, max_rooms))):
        rid = f"r{r}"
        nodes.append(
            Node(
                rid, NodeClass.ROOM, draw(labels), draw(points), approach=draw(st.none() | points),
                explored=draw(st.booleans()), contour=tuple(draw(st.lists(points, max_size=5))),
                doorways=tuple(draw(st.lists(points, max_size=3))),
            )
        )
        if with_building:
            edges.append(Edge("b", rid, Relation.CONTAINS))
        for other in rooms:
            if draw(st.booleans()):
                edges.append(Edge(other, rid, Relation.ADJACENT))
        rooms.append(rid)
        furniture: list[str] = []
        for f in range(draw(st.integers(0, 3))):
            fid = f"{rid}f{f}"
            nodes.append(
                Node(fid, NodeClass.FURNITURE, draw(labels), draw(points), approach=draw(st.none() | points),
                     explored=draw(st.booleans()))
            )
            edges.append(Edge(rid, fid, Relation.CONTAINS))
            for other in furniture:
                if draw(st.booleans()):
                    edges.append(Edge(other, fid, Relation.NEAR))
            furniture.append(fid)
        for o in range(draw(st.integers(0, 2))):
            oid = f"{rid}o{o}"
            nodes.append(Node(oid, NodeClass.OBJECT, draw(labels), draw(points)))
            edges.append(Edge(draw(st.sampled_from([rid, *furniture])), oid, Relation.CONTAINS))
    return SceneGraph(nodes, edges)


def subgraph(graph: SceneGraph, count: int) -> SceneGraph:
    keep = list(graph)[:count]
    ids_kept = {n.id for n in keep}
    return SceneGraph(keep, [e for e in graph.edges if e.source in ids_kept and e.target in ids_kept])


planner_configs = st.builds(
    PlannerConfig,
    horizon=st.integers(1, 10), trajectories=st.integers(1, 500), hallucinations=st.integers(1, 50),
    eta_per_m=st.floats(0, 10), temperature=st.floats(1e-3, 100), similarity_scale=st.floats(0, 100),
    max_rooms=st.integers(1, 50), max_furniture_per_room=st.integers(0, 20), max_decisions=st.integers(1, 1000),
    seed=st.integers(0, 2**63 - 1), metric=st.none() | st.sampled_from(Metric),
)


@st.composite
def leaf_goals(draw: st.DrawFn) -> LeafGoal:
    leaves = draw(st.lists(ids, min_size=1, max_size=8, unique=True))
    weights = draw(st.lists(st.floats(0.01, 100), min_size=len(leaves), max_size=len(leaves)))
    total = math.fsum(weights)
    hallucinations = draw(st.integers(0, 5))
    return LeafGoal(
        episode_id=draw(ids), decision_index=draw(st.integers(0, 10_000)), node_id=draw(st.sampled_from(leaves)),
        position=draw(points), method=draw(st.sampled_from(Method)),
        belief=MappingProxyType({leaf: w / total for leaf, w in zip(leaves, weights)}),
        first_actions=tuple(draw(st.lists(st.sampled_from(leaves), min_size=hallucinations, max_size=hallucinations))),
        best_values=tuple(draw(st.lists(finite, min_size=hallucinations, max_size=hallucinations))),
        planning_time_s=draw(st.floats(0, 1e4)), seed=draw(st.integers(0, 2**63 - 1)),
        map_digest=draw(st.none() | st.text("0123456789abcdef", min_size=64, max_size=64)),
    )


@st.composite
def observations(draw: st.DrawFn) -> Observation:
    reached = draw(st.booleans())
    return Observation(
        episode_id=draw(ids), decision_index=draw(st.integers(0, 10_000)), node_reached=draw(ids),
        found=draw(st.booleans()) if reached else False, revealed_node_ids=tuple(draw(st.lists(ids, max_size=6))),
        path_length_m=draw(st.floats(0, 1e6)), reached=reached,
        reason=draw(st.text(max_size=40)) if reached else draw(st.text(min_size=1, max_size=40)),
        graph_seq=draw(st.integers(0, 2**63 - 1)),
    )


@st.composite
def arrivals(draw: st.DrawFn) -> Arrival:
    reached = draw(st.booleans())
    return Arrival(
        episode_id=draw(ids), decision_index=draw(st.integers(0, 10_000)), node_id=draw(ids),
        path_length_m=draw(st.floats(0, 1e6)), reached=reached,
        reason=draw(st.text(max_size=40)) if reached else draw(st.text(min_size=1, max_size=40)),
    )


@st.composite
def episode_statuses(draw: st.DrawFn) -> EpisodeStatus:
    state = draw(st.sampled_from(EpisodeState))
    return EpisodeStatus(
        episode_id=draw(ids), state=state, reason=draw(st.text(max_size=40)), decisions=draw(st.integers(0, 500)),
        found_at=draw(ids) if state is EpisodeState.FOUND else None, stamp_s=draw(st.none() | st.floats(0, 1e9)),
    )


@st.composite
def updates(draw: st.DrawFn) -> SceneGraphUpdate:
    graph = draw(scene_graphs())
    seq, house, episode = draw(st.integers(0, 2**63 - 1)), draw(ids), draw(st.just("") | ids)
    if draw(st.booleans()):
        return snapshot_of(graph, seq, house, episode)
    base = subgraph(graph, draw(st.integers(0, len(graph))))
    return delta_between(base, graph, seq, house, episode)


any_message = st.one_of(
    updates(),
    st.builds(
        SearchRequest, episode_id=ids, target=labels, method=st.sampled_from(Method),
        scenario=st.sampled_from(Scenario), start_room=st.none() | ids, planner=planner_configs,
    ),
    leaf_goals(),
    arrivals(),
    observations(),
    episode_statuses(),
    st.builds(ErrorReport, node=ids, topic=ids, reason=st.text(max_size=60), excerpt=st.text(max_size=60)),
    st.builds(SnapshotRequest, requester=ids, reason=st.text(max_size=60)),
    st.builds(CancelRequest, episode_id=ids, requester=ids, reason=st.text(max_size=60)),
)


# -- property tests -------------------------------------------------------------------------------


@FAST
@given(any_message)
def test_round_trip_every_message_type(msg: Message) -> None:
    text = encode(msg)
    back = decode(text, type(msg))
    assert back == msg
    assert encode(back) == text
    assert decode(text.encode("utf-8")) == msg


@FAST
@given(scene_graphs(), st.integers(0, 2**40), ids)
def test_snapshot_round_trip_rebuilds_the_graph(graph: SceneGraph, seq: int, house: str) -> None:
    update = decode(encode(snapshot_of(graph, seq, house)), SceneGraphUpdate)
    assert update.kind is UpdateKind.SNAPSHOT and update.seq == seq
    assert update.to_graph() == graph
    assert list(update.to_graph().nodes) == list(graph.nodes)  # node order survives


@FAST
@given(scene_graphs(), st.data())
def test_delta_over_the_wire_turns_old_into_new(graph: SceneGraph, data: st.DataObject) -> None:
    old = subgraph(graph, data.draw(st.integers(0, len(graph))))
    # Some already known nodes change too (explored flags flip, as when the robot checks them).
    flips = data.draw(st.sets(st.sampled_from(sorted(old.nodes)))) if len(old) else set()
    new = graph.with_changes([replace(graph.node(i), explored=not graph.node(i).explored) for i in flips])
    receiver = SceneGraphReceiver()
    receiver.apply(decode(encode(snapshot_of(old, 10, "h")), SceneGraphUpdate))
    delta = decode(encode(delta_between(old, new, 11, "h")), SceneGraphUpdate)
    assert {n.id for n in delta.nodes} == (set(new.nodes) - set(old.nodes)) | flips
    assert receiver.apply(delta) == new
    assert receiver.last_seq == 11 and not receiver.needs_snapshot


def _mutations() -> st.SearchStrategy:
    return st.lists(
        st.tuples(st.sampled_from(["delete", "insert", "replace"]), st.integers(0, 10**6), st.text(min_size=1, max_size=3)),
        min_size=1, max_size=4,
    )


@FAST
@given(any_message, _mutations())
def test_mutated_payloads_only_ever_raise_message_error(msg: Message, edits: list) -> None:
    text = encode(msg)
    for op, where, chars in edits:
        at = where % (len(text) + 1)
        if op == "delete":
            text = text[:at] + text[at + len(chars):]
        elif op == "insert":
            text = text[:at] + chars + text[at:]
        else:
            text = text[:at] + chars + text[at + len(chars):]
    try:
        decoded = decode(text)
    except MessageError as err:
        assert err.path and err.reason
    else:
        assert isinstance(decoded, Message)
        assert decode(encode(decoded)) == decoded  # whatever decodes also re-encodes


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=6), children, max_size=3),
    max_leaves=8,
)


@FAST
@given(st.sampled_from(sorted(GOLDEN)), st.data(), json_values)
def test_replacing_any_field_with_any_json_is_accepted_or_rejected_cleanly(name: str, data: st.DataObject, value) -> None:
    wire = json.loads(golden_text(name))
    key = data.draw(st.sampled_from(sorted(k for k in wire if k != "schema")))
    wire[key] = value
    try:
        decode(json.dumps(wire))
    except MessageError as err:
        assert err.path.startswith(GOLDEN[name].NAME)


@FAST
@given(st.binary(max_size=200) | st.text(max_size=200).map(str))
def test_arbitrary_bytes_and_text_only_raise_message_error(payload) -> None:
    with pytest.raises(MessageError):
        decode(payload)


# -- malformed input, one case each ---------------------------------------------------------------


def test_truncated_json() -> None:
    text = golden_text("leaf_goal")
    rejects(text[: len(text) // 2], "payload", "invalid JSON", "line")


def test_wrong_types_name_the_path() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][3]["class"] = "rooom"
    err = rejects(text_of(wire), "scene_graph_update.nodes[3].class", "'rooom' is not one of building, floor, room, furniture, object")
    assert str(err) == "scene_graph_update.nodes[3].class: 'rooom' is not one of building, floor, room, furniture, object"
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][1]["contour"][2] = [6.0, "7.5"]
    rejects(text_of(wire), "scene_graph_update.nodes[1].contour[2][1]", "expected a number, got a string '7.5'")
    wire["nodes"][1]["contour"][2] = [6.0]
    rejects(text_of(wire), "scene_graph_update.nodes[1].contour[2]", "expected an array of 2 items")
    wire = json.loads(golden_text("leaf_goal"))
    wire["first_actions"] = "bedroom0"
    rejects(text_of(wire), "leaf_goal.first_actions", "expected an array, got a string")
    wire = json.loads(golden_text("leaf_goal"))
    wire["method"] = 3
    rejects(text_of(wire), "leaf_goal.method", "expected one of random, greedy_domain")
    wire = json.loads(golden_text("observation"))
    wire["found"] = "false"
    rejects(text_of(wire), "observation.found", "expected true or false")
    wire = json.loads(golden_text("leaf_goal"))
    wire["belief"] = [0.5, 0.5]
    rejects(text_of(wire), "leaf_goal.belief", "expected an object, got an array")


def test_bool_where_int_expected_and_float_where_int_expected() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["seq"] = True
    rejects(text_of(wire), "scene_graph_update.seq", "expected an integer, got true")
    wire["seq"] = 4.0
    rejects(text_of(wire), "scene_graph_update.seq", "expected an integer, got 4.0")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["seed"] = False
    rejects(text_of(wire), "search_request.planner.seed", "expected an integer, got false")
    wire = json.loads(golden_text("leaf_goal"))
    wire["position"] = [True, 1.0]
    rejects(text_of(wire), "leaf_goal.position[0]", "expected a number, got true")


def test_ints_accepted_for_float_fields() -> None:
    wire = json.loads(golden_text("leaf_goal"))
    wire["position"] = [9, 4]
    goal = decode(text_of(wire), LeafGoal)
    assert goal == GOLDEN["leaf_goal"] and all(type(v) is float for v in goal.position)


def test_integer_ranges() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["seq"] = -1
    rejects(text_of(wire), "scene_graph_update.seq", "out of range")
    wire["seq"] = 2**63
    rejects(text_of(wire), "scene_graph_update.seq", "out of range")
    text = golden_text("scene_graph_update_snapshot").replace('"seq": 4', '"seq": ' + "9" * 5000)
    rejects(text, "payload", "invalid JSON")  # Python's integer digit limit, still one error type


def test_missing_fields() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    del wire["house_id"]
    rejects(text_of(wire), "scene_graph_update.house_id", "missing required field")
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    del wire["nodes"][2]["explored"]
    rejects(text_of(wire), "scene_graph_update.nodes[2].explored", "missing required field")
    wire = json.loads(golden_text("search_request"))
    del wire["planner"]["horizon"]
    rejects(text_of(wire), "search_request.planner.horizon", "missing required field")


def test_optional_none_fields_may_be_omitted() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    del wire["nodes"][0]["approach"]  # null anyway
    assert decode(text_of(wire)) == GOLDEN["scene_graph_update_snapshot"]
    wire = json.loads(golden_text("search_request"))
    del wire["start_room"]
    assert decode(text_of(wire), SearchRequest).start_room is None


def test_unknown_fields_are_rejected_with_their_path() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][0]["colour"] = "red"
    rejects(text_of(wire), "scene_graph_update.nodes[0].colour", "unknown field", "expected id, class, label")
    wire = json.loads(golden_text("leaf_goal"))
    wire["confidence"] = 0.9
    rejects(text_of(wire), "leaf_goal.confidence", "unknown field")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["gamma"] = 0.9
    rejects(text_of(wire), "search_request.planner.gamma", "unknown field")
    wire = json.loads(golden_text("snapshot_request"))
    wire["odd key"] = 1
    rejects(text_of(wire), "snapshot_request['odd key']", "unknown field")


def test_duplicate_json_keys_are_rejected() -> None:
    text = golden_text("snapshot_request").replace('"reason":', '"requester": "x", "reason":')
    rejects(text, "snapshot_request.requester", "duplicate key")
    text = golden_text("leaf_goal").replace('"fridge0": 0.375', '"fridge0": 0.375, "fridge0": 0.375')
    rejects(text, "leaf_goal.belief.fridge0", "duplicate key")


def test_unknown_schema_and_unknown_version() -> None:
    wire = json.loads(golden_text("leaf_goal"))
    wire["schema"] = "prophec/leaf_goal/2"
    err = rejects(text_of(wire), "leaf_goal.schema", "unsupported version 2", "supported: 1")
    assert "'prophec/leaf_goal/1'" in str(err)
    wire["schema"] = "prophec/teleport/1"
    rejects(text_of(wire), "payload.schema", "unknown message 'teleport'", "leaf_goal", "scene_graph_update")
    wire["schema"] = "ros/leaf_goal/1"
    rejects(text_of(wire), "payload.schema", "is not of the form 'prophec/<name>/<version>'")
    wire["schema"] = 1
    rejects(text_of(wire), "payload.schema", "expected a string")
    del wire["schema"]
    rejects(text_of(wire), "payload.schema", "missing required field")
    rejects("[1, 2]", "payload", "expected a JSON object, got an array")


def test_expected_type_mismatch() -> None:
    rejects(golden_text("observation"), "payload.schema", "expected 'prophec/leaf_goal/1'", expected=LeafGoal)
    with pytest.raises(MessageError, match="not a registered message type"):
        decode(golden_text("observation"), PlannerConfig)  # type: ignore[arg-type]


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999", "-1e999"])
def test_non_finite_numbers_are_rejected_with_the_path(token: str) -> None:
    text = golden_text("leaf_goal").replace('"fridge0": 0.375', f'"fridge0": {token}')
    assert token in text
    rejects(text, "leaf_goal.belief['fridge0']", "is not a finite number")
    text = golden_text("scene_graph_update_snapshot").replace("4.125", token)
    rejects(text, "scene_graph_update.nodes[5].position[0]", "is not a finite number")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["seed"] = "__X__"
    rejects(text_of(wire).replace('"__X__"', token), "search_request.planner.seed", "expected an integer")


def test_huge_payloads_are_rejected_before_parsing() -> None:
    huge = '{"schema":"prophec/snapshot_request/1","requester":"x","reason":"' + "a" * MAX_PAYLOAD_BYTES + '"}'
    rejects(huge, "payload", "MAX_PAYLOAD_BYTES")
    rejects(huge.encode("utf-8"), "payload", "MAX_PAYLOAD_BYTES")
    # Multi-byte characters count in bytes, not characters.
    wide = "é" * (MAX_PAYLOAD_BYTES // 2 + 1)
    rejects(wide, "payload", "exceed MAX_PAYLOAD_BYTES")


def test_too_many_nodes() -> None:
    node = '{"id":"n%d","class":"object","label":"mug","position":[0,0],"approach":null,"explored":false,"contour":[],"doorways":[]}'
    nodes = ",".join(node % i for i in range(MAX_NODES + 1))
    text = (
        '{"schema":"prophec/scene_graph_update/1","kind":"delta","seq":1,"house_id":"h","episode_id":"",'
        f'"frame_id":"map","nodes":[{nodes}],"edges":[]}}'
    )
    assert len(text.encode()) < MAX_PAYLOAD_BYTES
    rejects(text, "scene_graph_update.nodes", f"{MAX_NODES + 1} items exceed MAX_NODES={MAX_NODES}")


@pytest.mark.parametrize("opener", ["[", '{"a":'])
def test_deeply_nested_json_is_rejected_by_the_prescan(opener: str) -> None:
    rejects(opener * 100_000, "payload", "nesting depth 100000", f"MAX_DEPTH={MAX_DEPTH}")
    rejects(opener * (MAX_DEPTH + 1), "payload", "nesting depth")


def test_brackets_inside_strings_do_not_count_as_nesting() -> None:
    deep_text = '[{"\\"' + "[" * 200 + '\\\\'
    msg = ErrorReport(node="sim", topic="/prophec/search_request", reason="nested", excerpt=deep_text)
    assert decode(encode(msg)) == msg
    assert codec._nesting_depth(b'["\\\\", [[]]]') == 3  # an escaped backslash does not hide a quote
    assert codec._nesting_depth(b'["\\"[[[[", {}]') == 2


def test_nesting_within_limit_but_wrong_shape() -> None:
    wire = json.loads(golden_text("leaf_goal"))
    wire["position"] = [[[[1.0]]], 2.0]
    rejects(text_of(wire), "leaf_goal.position[0]", "expected a number, got an array")


def test_duplicate_node_ids() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][4]["id"] = "fridge0"
    rejects(text_of(wire), "scene_graph_update.nodes[4].id", "duplicate node id 'fridge0' (first at nodes[3])")
    wire = json.loads(golden_text("scene_graph_update_delta"))
    wire["nodes"].append(wire["nodes"][0])
    rejects(text_of(wire), "scene_graph_update.nodes[2].id", "duplicate node id")


def test_duplicate_edges() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    edge = wire["edges"][2]
    wire["edges"].append({"source": edge["target"], "target": edge["source"], "relation": "adjacent"})
    rejects(text_of(wire), "scene_graph_update.edges[7]", "duplicate edge (first at edges[2])")


def test_snapshot_edges_to_unknown_nodes() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["edges"][1]["target"] = "attic0"
    rejects(text_of(wire), "scene_graph_update.edges[1].target", "unknown node 'attic0'")


def test_delta_edges_to_unknown_nodes_decode_but_fail_when_applied() -> None:
    wire = json.loads(golden_text("scene_graph_update_delta"))
    wire["edges"].append({"source": "bedroom0", "target": "attic0", "relation": "adjacent"})
    delta = decode(text_of(wire), SceneGraphUpdate)  # the delta alone cannot know the graph
    receiver = SceneGraphReceiver()
    before = receiver.apply(GOLDEN["scene_graph_update_snapshot"])
    with pytest.raises(MessageError) as info:
        receiver.apply(delta)
    assert info.value.path == "scene_graph_update.edges[1].target" and "unknown node 'attic0'" in info.value.reason
    assert receiver.graph is before and receiver.last_seq == 4  # state unchanged
    assert receiver.apply(GOLDEN["scene_graph_update_delta"]) == small_house_after_bedroom()


def test_snapshot_structure_faults_from_the_scene_graph() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["edges"].append({"source": "bedroom0", "target": "fridge0", "relation": "contains"})
    rejects(text_of(wire), "scene_graph_update", "two parents")
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][3]["contour"] = [[0.0, 0.0]]
    rejects(text_of(wire), "scene_graph_update.nodes[3]", "only rooms carry a contour")
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["edges"][0]["target"] = "house"
    rejects(text_of(wire), "scene_graph_update.edges[0]", "self-loops")


def test_ids_and_strings() -> None:
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["nodes"][2]["id"] = ""
    rejects(text_of(wire), "scene_graph_update.nodes[2].id", "must not be empty")
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["house_id"] = "h" * (MAX_ID_LENGTH + 1)
    rejects(text_of(wire), "scene_graph_update.house_id", f"exceed MAX_ID_LENGTH={MAX_ID_LENGTH}")
    wire = json.loads(golden_text("snapshot_request"))
    wire["reason"] = "r" * (MAX_STRING_LENGTH + 1)
    rejects(text_of(wire), "snapshot_request.reason", "MAX_STRING_LENGTH")
    wire = json.loads(golden_text("scene_graph_update_snapshot"))
    wire["frame_id"] = "odom"
    rejects(text_of(wire), "scene_graph_update.frame_id", "'odom' is not 'map'")
    wire = json.loads(golden_text("search_request"))
    wire["target"] = ""
    rejects(text_of(wire), "search_request.target", "must not be empty")


def test_non_utf8_bytes() -> None:
    data = golden_text("snapshot_request").encode("utf-8").replace(b"gap", b"g\xffp")
    err = rejects(data, "payload", "not valid UTF-8 at byte")
    assert str(data.index(b"\xff")) in err.reason
    rejects("\ud800", "payload", "not encodable as UTF-8")


def test_planner_config_errors_name_the_planner_field() -> None:
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["horizon"] = 0
    rejects(text_of(wire), "search_request.planner.horizon", "must be a whole number >= 1")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["temperature"] = 0
    rejects(text_of(wire), "search_request.planner.temperature", "> 0")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["leaf_rule"] = "rooms"
    rejects(text_of(wire), "search_request.planner.leaf_rule", "'rooms' is not one of paper, containers")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["floor_hallucination"] = "some"
    rejects(text_of(wire), "search_request.planner.floor_hallucination", "'some' is not one of off, unseen_floors, all")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["unseen_floor_rooms"] = 0
    rejects(text_of(wire), "search_request.planner.unseen_floor_rooms", "must be a whole number >= 1")
    wire = json.loads(golden_text("search_request"))
    wire["planner"]["hallucination_model"] = "dreamy"
    rejects(text_of(wire), "search_request.planner.hallucination_model", "'dreamy' is not one of off, independent, fitted")
    wire = json.loads(golden_text("search_request"))
    wire["method"] = "prophec_lg"
    rejects(text_of(wire), "search_request.method", "'prophec_lg' is not one of random, greedy_domain")


def test_search_request_without_the_floor_fields_decodes_with_their_defaults() -> None:
    """Payloads written before ``floor_hallucination`` / ``unseen_floor_rooms`` existed still decode."""
    wire = json.loads(golden_text("search_request"))
    del wire["planner"]["floor_hallucination"], wire["planner"]["unseen_floor_rooms"]
    request = decode(text_of(wire))
    assert isinstance(request, SearchRequest)
    assert request.planner.floor_hallucination is FLOOR_HALLUCINATION_DEFAULT
    assert request.planner.unseen_floor_rooms == UNSEEN_FLOOR_ROOMS_DEFAULT
    assert request.planner.unseen_floor_cap == (UNSEEN_FLOOR_ROOMS_DEFAULT or request.planner.max_rooms)


def test_search_request_without_the_hallucination_model_decodes_with_its_default() -> None:
    """Payloads written before ``hallucination_model`` existed still decode, to the default model."""
    wire = json.loads(golden_text("search_request"))
    del wire["planner"]["hallucination_model"]
    request = decode(text_of(wire))
    assert isinstance(request, SearchRequest)
    assert request.planner.hallucination_model is HALLUCINATION_MODEL_DEFAULT
    assert request.planner == replace(GOLDEN["search_request"].planner, hallucination_model=HALLUCINATION_MODEL_DEFAULT)


def test_semantic_checks_of_leaf_goal_observation_and_status() -> None:
    wire = json.loads(golden_text("leaf_goal"))
    wire["belief"]["fridge0"] = 0.5
    rejects(text_of(wire), "leaf_goal.belief", "sum to 1.125")
    wire = json.loads(golden_text("leaf_goal"))
    wire["belief"]["fridge0"] = 1.5
    rejects(text_of(wire), "leaf_goal.belief['fridge0']", "out of range [0.0, 1.0]")
    wire = json.loads(golden_text("leaf_goal"))
    wire["node_id"] = "sofa0"
    rejects(text_of(wire), "leaf_goal.node_id", "not among the belief's leaves")
    wire = json.loads(golden_text("leaf_goal"))
    wire["best_values"] = [0.5]
    rejects(text_of(wire), "leaf_goal.best_values", "1 values for 3 first actions")
    wire = json.loads(golden_text("observation_unreached"))
    wire["reason"] = ""
    rejects(text_of(wire), "observation.reason", "must say why")
    wire = json.loads(golden_text("observation_unreached"))
    wire["found"] = True
    rejects(text_of(wire), "observation.found", "unreached goal")
    wire = json.loads(golden_text("observation"))
    wire["path_length_m"] = -0.5
    rejects(text_of(wire), "observation.path_length_m", "out of range")
    wire = json.loads(golden_text("observation"))
    del wire["graph_seq"]
    rejects(text_of(wire), "observation.graph_seq", "missing required field")
    wire = json.loads(golden_text("arrival_unreached"))
    wire["reason"] = ""
    rejects(text_of(wire), "arrival.reason", "must say why")
    wire = json.loads(golden_text("arrival"))
    wire["path_length_m"] = "inf"
    rejects(text_of(wire).replace('"inf"', "Infinity"), "arrival.path_length_m", "Infinity is not a finite number")
    wire = json.loads(golden_text("episode_status"))
    wire["found_at"] = None
    rejects(text_of(wire), "episode_status.found_at", "state found needs")
    wire["state"] = "exhausted"
    assert decode(text_of(wire), EpisodeStatus).state is EpisodeState.EXHAUSTED
    wire["found_at"] = "bed0"
    rejects(text_of(wire), "episode_status.found_at", "must be null unless state is found")


# -- encode side ----------------------------------------------------------------------------------


def test_encode_validates_like_decode() -> None:
    goal = GOLDEN["leaf_goal"]
    with pytest.raises(MessageError) as info:
        encode(replace(goal, belief={"bedroom0": math.nan}))
    assert info.value.path == "leaf_goal.belief['bedroom0']" and "not a finite number" in info.value.reason
    with pytest.raises(MessageError, match=r"^leaf_goal\.decision_index: expected an integer, got true"):
        encode(replace(goal, decision_index=True))
    with pytest.raises(MessageError, match=r"^observation\.node_reached: must not be empty"):
        encode(replace(GOLDEN["observation"], node_reached=""))
    with pytest.raises(MessageError, match="not a registered message type"):
        encode(PlannerConfig())  # type: ignore[arg-type]
    with pytest.raises(MessageError, match="cannot encode"):
        encode(replace(goal, belief=None))  # type: ignore[arg-type]


def test_encode_accepts_numpy_scalars() -> None:
    np = pytest.importorskip("numpy")
    goal = replace(
        GOLDEN["leaf_goal"], position=(np.float64(9.0), np.float32(4.0)), seed=np.int64(1234567890123),
        decision_index=np.uint8(1),
    )
    assert encode(goal) == encode(GOLDEN["leaf_goal"])


def test_leaf_goal_from_decision() -> None:
    class FakeDecision:
        leaf = "bedroom0"
        method = Method.PROPHEC_MINILM
        belief = {"bedroom0": 0.625, "fridge0": 0.375}
        first_actions = ("bedroom0", "bedroom0", "fridge0")
        best_values = (0.5, 0.4375, 0.25)
        planning_time_s = 0.125
        seed = 1234567890123
        map_digest = "5e" * 32

    goal = LeafGoal.from_decision(FakeDecision(), episode_id="ep-0007-laptop", decision_index=1, position=(9, 4))
    assert goal == GOLDEN["leaf_goal"]


def test_error_report_about_bounds_its_fields() -> None:
    deep = "[" * 100_000
    with pytest.raises(MessageError) as info:
        decode(deep)
    report = ErrorReport.about("prophec_planner", "/prophec/leaf_goal", info.value, deep.encode())
    assert len(report.excerpt) == MAX_EXCERPT_CHARS and report.reason == str(info.value)
    assert decode(encode(report)) == report
    report = ErrorReport.about("n", "/t", "x" * (2 * MAX_STRING_LENGTH), b"\xff\xfe" + b"a" * 10)
    assert len(report.reason) == MAX_STRING_LENGTH and report.excerpt.startswith("\ufffd")
    assert decode(encode(report)) == report
    report = ErrorReport.about("n", "/t", "bad", "\ud800abc")  # lone surrogate from a broken str
    assert decode(encode(report)) == report


# -- scene-graph conversions and the receiver -----------------------------------------------------


def test_delta_between_contents() -> None:
    delta = GOLDEN["scene_graph_update_delta"]
    assert delta.kind is UpdateKind.DELTA
    assert [n.id for n in delta.nodes] == ["bedroom0", "bed0"]
    assert delta.edges == (Edge("bedroom0", "bed0", Relation.CONTAINS),)
    assert delta_between(small_house(), small_house(), 1, "h").nodes == ()
    with pytest.raises(MessageError, match="was removed"):
        delta_between(small_house_after_bedroom(), small_house(), 1, "h")


def test_receiver_applies_in_order_and_detects_gaps_without_changing_state() -> None:
    receiver = SceneGraphReceiver()
    assert receiver.needs_snapshot and receiver.graph is None
    with pytest.raises(SequenceGapError, match="before any snapshot"):
        receiver.apply(GOLDEN["scene_graph_update_delta"])
    assert receiver.graph is None
    snapshot = receiver.apply(GOLDEN["scene_graph_update_snapshot"])
    assert snapshot == small_house() and receiver.last_seq == 4 and not receiver.needs_snapshot

    gap = replace(GOLDEN["scene_graph_update_delta"], seq=7)
    with pytest.raises(SequenceGapError) as info:
        receiver.apply(gap)
    assert isinstance(info.value, MessageError) and info.value.path == "scene_graph_update.seq"
    assert (info.value.expected_seq, info.value.received_seq) == (5, 7)
    assert receiver.graph is snapshot and receiver.last_seq == 4 and receiver.needs_snapshot

    after = receiver.apply(GOLDEN["scene_graph_update_delta"])
    assert after == small_house_after_bedroom() and receiver.last_seq == 5
    # Duplicate / late redelivery: ignored, counted, graph unchanged.
    assert receiver.apply(GOLDEN["scene_graph_update_delta"]) is after and receiver.ignored == 1
    assert receiver.apply(replace(GOLDEN["scene_graph_update_delta"], seq=2)) is after and receiver.ignored == 2
    # A snapshot always wins, even with a lower seq (a restarted publisher starts at 0).
    assert receiver.apply(snapshot_of(small_house(), 0, "house0007", "ep-0007-laptop")) == small_house()
    assert receiver.last_seq == 0 and not receiver.needs_snapshot


def test_receiver_rejects_deltas_of_another_house_or_episode() -> None:
    receiver = SceneGraphReceiver()
    before = receiver.apply(GOLDEN["scene_graph_update_snapshot"])
    for field, value in (("house_id", "house0008"), ("episode_id", "ep-other")):
        with pytest.raises(MessageError) as info:
            receiver.apply(replace(GOLDEN["scene_graph_update_delta"], **{field: value}))
        assert info.value.path == f"scene_graph_update.{field}" and "does not match" in info.value.reason
        assert receiver.graph is before and receiver.last_seq == 4


def test_apply_update_structural_fault_leaves_graph_alone() -> None:
    graph = small_house()
    bad = SceneGraphUpdate(
        kind=UpdateKind.DELTA, seq=5, house_id="h", nodes=(), edges=(Edge("bedroom0", "fridge0", Relation.CONTAINS),)
    )
    with pytest.raises(MessageError, match="two parents"):
        apply_update(graph, bad)
    assert graph == small_house()
    with pytest.raises(MessageError, match="needs a base graph"):
        apply_update(None, bad)
    with pytest.raises(MessageError, match="only a snapshot"):
        bad.to_graph()


def synthetic_building(rooms: int = 100, furniture_per_room: int = 20) -> SceneGraph:
    """A building far above the data set's scale: 100 rooms x 20 furniture = 2 000 leaves, cliques."""
    nodes = [Node("house", NodeClass.BUILDING, "house", (0.0, 0.0))]
    edges = []
    for r in range(rooms):
        rid = f"room{r}"
        x, y = float(r % 10) * 8.0, float(r // 10) * 8.0
        contour = tuple((x + 7.0 * math.cos(a / 8 * math.tau), y + 7.0 * math.sin(a / 8 * math.tau)) for a in range(16))
        nodes.append(Node(rid, NodeClass.ROOM, "bedroom", (x, y), approach=(x + 0.1, y), contour=contour,
                          doorways=((x + 4.0, y), (x, y + 4.0))))
        edges.append(Edge("house", rid, Relation.CONTAINS))
        if r % 10:
            edges.append(Edge(f"room{r - 1}", rid, Relation.ADJACENT))
        if r >= 10:
            edges.append(Edge(f"room{r - 10}", rid, Relation.ADJACENT))
        for f in range(furniture_per_room):
            fid = f"{rid}_furniture{f}"
            nodes.append(Node(fid, NodeClass.FURNITURE, "nightstand", (x + 0.3 * f, y + 0.1), approach=(x + 0.3 * f, y)))
            edges.append(Edge(rid, fid, Relation.CONTAINS))
            edges.extend(Edge(f"{rid}_furniture{g}", fid, Relation.NEAR) for g in range(f))
    return SceneGraph(nodes, edges)


def test_synthetic_2000_leaf_building_fits_the_limits() -> None:
    graph = synthetic_building()
    assert len(graph.candidate_leaves()) == 2_100  # 2 000 furniture leaves + 100 rooms
    text = encode(snapshot_of(graph, 0, "synthetic"))
    assert len(text.encode()) < MAX_PAYLOAD_BYTES / 2
    assert decode(text, SceneGraphUpdate).to_graph() == graph


def test_library_uses_no_eval_or_pickle() -> None:
    for module in Path(msgs.__file__).parent.glob("*.py"):
        source = module.read_text(encoding="utf-8")
        for banned in ("eval(", "exec(", "import pickle", "pickle.", "marshal"):
            assert banned not in source, module


if __name__ == "__main__":
    regenerate_golden_files()


def test_a_leaf_goal_names_its_map_digest_or_none() -> None:
    """A goal without ``map_digest`` (a map-less decision, an older recording) decodes as None; a
    digest that is not lower-case hex SHA-256 is refused, naming the field."""
    wire = json.loads(golden_text("leaf_goal"))
    assert decode(text_of(wire)).map_digest == "5e" * 32
    del wire["map_digest"]
    assert decode(text_of(wire)).map_digest is None
    wire["map_digest"] = "5E" * 32
    rejects(text_of(wire), "leaf_goal.map_digest", "lower-case hex SHA-256")
    wire["map_digest"] = "5e" * 8
    rejects(text_of(wire), "leaf_goal.map_digest", "")
