"""Bags of building episodes over real DDS: ``prophec_demo --building office36 --record``
records every floor's grid (``/prophec/map/<floor_id>``, topics the recorder learns from the
MapInfos) beside its MapInfo; ``prophec_bag info`` lists the floors; played back, the floors reach
a fresh executor, which routes across them at the runner's cost; lock-step play into a live planner
reproduces the recorded goals."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from ros_harness import EXECUTOR, PLANNER, Probe, ProcessGroup, configure_ros_environment, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, Scenario
from prophec_sim.bags import cli as bag_cli
from prophec_sim.bags import episodes, storage

PRESET, BUILDING_SEED, START_ROOM, TARGET = "office36", 0, "lift_lobby0", "tea"
METHOD = Method.GREEDY_DOMAIN
#: The demo's own limit is 120 s; the subprocess gets a little more.
DEMO_TIMEOUT_S = 180
#: Node start-up and discovery on a loaded 2-core machine (s).
STARTUP_TIMEOUT_S = 60.0
#: A reply (arrival, episode end) after the inputs were played (s).
REPLY_TIMEOUT_S = 90.0
#: Distances of the executor and the runner agree to this (m): same routes, same sums.
DISTANCE_TOLERANCE_M = 1e-6


@dataclass(frozen=True)
class BuildingBag:
    bag: Path
    contents: storage.BagContents
    record: dict


@pytest.fixture(scope="module")
def building_bag(tmp_path_factory: pytest.TempPathFactory) -> BuildingBag:
    base = tmp_path_factory.mktemp("building_bag")
    out, bag = base / "demo", base / "bag"
    demo = subprocess.run([sys.executable, "-m", "prophec_sim.nodes.demo", "--building", PRESET, "--method",
                           METHOD.value, "--target", TARGET, "--start-room", START_ROOM, "--out-dir", str(out),
                           "--record", str(bag)], capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    return BuildingBag(bag, storage.read_bag(bag), json.loads((out / "result.json").read_text()))


def _house():  # noqa: ANN202 (a House)
    from prophec_sim.world.building_generator import generate_preset

    return generate_preset(PRESET, BUILDING_SEED)


@pytest.mark.ros
def test_the_bag_holds_every_floor_grid_and_its_map_info_with_matching_digests(
        building_bag: BuildingBag, capsys: pytest.CaptureFixture[str]) -> None:
    from nav_msgs.msg import OccupancyGrid as GridMsg
    from prophec_msgs_py.ros.adapter import grid_from_msg
    from prophec_msgs_py.sim_identity import grid_digest
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    house = _house()
    contents = building_bag.contents
    assert building_bag.record["outcome"] == "found" and contents.complete
    infos = [messages.decode(m.text(), messages.MapInfo) for m in contents.on(topics.MAP_INFO.resolved())]
    floors = {i.floor.floor_id: i for i in infos if i.floor is not None}
    assert sorted(floors) == list(house.floors()) == ["floor0", "floor1", "floor2"]
    for floor_id, info in floors.items():
        grids = contents.on(topics.floor_map_topic(floor_id).resolved())
        assert len(grids) == 1, floor_id
        recorded = grid_from_msg(deserialize_message(grids[0].data, GridMsg))
        # The recorded grid is the one its MapInfo announces, and the generator's grid of that floor.
        assert grid_digest(recorded) == info.digest == grid_digest(house.floor_grids[floor_id]), floor_id
        assert info.floor.count == len(floors)
    ground = contents.on(topics.MAP.resolved())
    assert grid_digest(grid_from_msg(deserialize_message(ground[0].data, GridMsg))) == floors["floor0"].digest
    # The floor topics carry the floor map QoS, so ``ros2 bag play`` (which adapts to the recorded
    # offers) and ``prophec_bag play`` replay them latched.
    with Reader(building_bag.bag) as reader:
        by_topic = {c.topic: c for c in reader.connections}
    for floor_id in floors:
        qos = by_topic[topics.floor_map_topic(floor_id).resolved()].ext.offered_qos_profiles[0]
        assert (qos.durability.name, qos.reliability.name, qos.depth) == ("TRANSIENT_LOCAL", "RELIABLE", 1)
    # info lists the floors (text and JSON), each with its grid.
    assert bag_cli.main(["info", str(building_bag.bag), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [(f["floor_id"], f["index"], f["count"], f["grids"]) for f in summary["floors"]] == [
        ("floor0", 0, 3, 1), ("floor1", 1, 3, 1), ("floor2", 2, 3, 1)]
    assert [f["digest"] for f in summary["floors"]] == [floors[f].digest for f in house.floors()]
    assert bag_cli.main(["info", str(building_bag.bag)]) == 0
    text = capsys.readouterr().out
    assert "floors:    3 announced by MapInfo" in text and "/prophec/map/floor2: 1 grid(s)" in text
    # verify is unchanged: the floor grids are not planner inputs.
    assert bag_cli.main(["verify", str(building_bag.bag)]) == 0, capsys.readouterr().out


def test_info_says_when_an_announced_floor_grid_is_missing(tmp_path: Path) -> None:
    """A bag with a floor's MapInfo but not its grid (what the recorder wrote before it followed the
    floors): info names the floor as not recorded."""
    from prophec_msgs_py.floor_maps import map_floors

    house = _house()
    floor = map_floors(house)[1]
    info = messages.MapInfo(sim_instance="sim-1", house_id=house.id, digest="0" * 64, width=1, height=1,
                            resolution_m=0.1, floor=floor)
    item = storage.BagMessage(topics.MAP_INFO.resolved(), topics.STRING, 1, storage.string_cdr(messages.encode(info)))
    summary = episodes.summarize(storage.read_bag(storage.write_bag(tmp_path / "b", [item], topics.ALL_TOPICS)))
    assert [(f["floor_id"], f["grids"]) for f in summary["floors"]] == [(floor.floor_id, 0)]
    assert f"{floor.floor_id} (2/{floor.count})" in episodes.format_info(summary)
    assert "grid NOT RECORDED" in episodes.format_info(summary)


def test_floor_map_topics_are_known_by_name_and_others_are_refused() -> None:
    spec = storage.topic_spec("/prophec/map/floor1")
    assert spec == topics.floor_map_topic("floor1") and spec.qos == topics.MAP.qos
    assert storage.select_topics(["map/floor1", "/prophec/map/floor2"]) == (
        topics.floor_map_topic("floor1"), topics.floor_map_topic("floor2"))
    for bad in ("/prophec/map/", "/prophec/map/1st", "/prophec/map/a/b", "/prophec/map/a-b", "/other/map/floor1"):
        assert storage.topic_spec(bad) is None, bad
    with pytest.raises(storage.MissingTopics, match="map/1st"):
        storage.select_topics(["map/1st"])


def _start_of_episode_bag(building_bag: BuildingBag, out: Path) -> Path:
    """The bag's maps, map infos, request and initial snapshot only (what an executor needs to drive a
    first goal), written as a new bag: the test sends the goal itself."""
    contents = building_bag.contents
    wanted = {topics.MAP.resolved(), topics.MAP_INFO.resolved(), topics.SEARCH_REQUEST.resolved(),
              *(topics.floor_map_topic(f).resolved() for f in ("floor0", "floor1", "floor2"))}
    kept = [m for m in contents.messages if m.topic in wanted]
    snapshot = next(m for m in contents.on(topics.SCENE_GRAPH.resolved())
                    if messages.decode(m.text(), messages.SceneGraphUpdate).seq == 0)
    return storage.write_bag(out, sorted([*kept, snapshot], key=lambda m: m.log_time_ns))


@pytest.mark.ros
def test_played_floors_let_a_fresh_executor_route_across_floors(building_bag: BuildingBag, tmp_path: Path,
                                                              group: ProcessGroup) -> None:
    """Only the bag feeds the executor its floor plans: a goal two floors up is driven at the runner's
    route cost (without the upper floors' grids the executor would wait for them and drop the goal)."""
    from prophec_sim.world.building_navigation import plan_route
    from prophec_sim.world.household import World

    house = _house()
    bag = _start_of_episode_bag(building_bag, tmp_path / "start")
    request = messages.decode(building_bag.contents.on(topics.SEARCH_REQUEST.resolved())[0].text(),
                              messages.SearchRequest)
    world = World(house, Scenario.PARTIALLY_OBSERVED, START_ROOM, TARGET)
    leaf = next(n for n in world.observed.candidate_leaves() if house.graph.floor_of(n) == "floor2")
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
    probe = Probe("probe_building_play")
    try:
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), group.logs()
        played = subprocess.run([sys.executable, "-m", "prophec_sim.bags.cli", "play", str(bag),
                                 "--wait-subscribers", "1", "--linger", "2"],
                                capture_output=True, text=True, timeout=REPLY_TIMEOUT_S)
        assert played.returncode == 0, played.stdout + played.stderr
        assert "on 7 topics" in played.stdout, played.stdout  # map, map_info, request, scene graph, 3 floors
        goal = messages.LeafGoal(episode_id=request.episode_id, decision_index=0, node_id=leaf,
                                 position=house.graph.node(leaf).stand_point, method=METHOD, belief={})
        probe.publish(topics.LEAF_GOAL, goal)
        arrivals = probe.spin_until(lambda: probe.of(topics.ARRIVAL, messages.Arrival, request.episode_id),
                                    REPLY_TIMEOUT_S)
        assert arrivals, group.logs()
        expected = plan_route(house, START_ROOM, leaf)
        assert arrivals[0].reached and {leg.floor for leg in expected.legs} >= {"floor0", "floor2"}
        assert math.isclose(arrivals[0].path_length_m, expected.cost_m, rel_tol=0.0, abs_tol=DISTANCE_TOLERANCE_M)
        assert probe.of(topics.ERRORS, messages.ErrorReport) == []
    finally:
        probe.close()


@pytest.mark.ros
def test_a_building_episode_replayed_lockstep_gives_the_same_goals(building_bag: BuildingBag, tmp_path: Path) -> None:
    configure_ros_environment()
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("probe_building_lockstep")
    contents = building_bag.contents
    request = messages.decode(contents.on(topics.SEARCH_REQUEST.resolved())[0].text(), messages.SearchRequest)
    recorded = episodes.episodes_of(contents).episodes[0]
    try:
        planner = group.start(PLANNER, "planner")
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 1, STARTUP_TIMEOUT_S), planner.output()
        inputs = [topics.SEARCH_REQUEST.resolved(), topics.SCENE_GRAPH.resolved(), topics.OBSERVATION.resolved(),
                  topics.ARRIVAL.resolved()]  # an observation counts once the arrival of its drive is heard
        played = subprocess.run([sys.executable, "-m", "prophec_sim.bags.cli", "play", str(building_bag.bag),
                                 "--topics", *inputs, "--lockstep", "--wait-subscribers", "1", "--linger", "0.5"],
                                capture_output=True, text=True, timeout=REPLY_TIMEOUT_S)
        assert played.returncode == 0, played.stdout + played.stderr + planner.output()[-3000:]
        status = probe.wait_for_episode(request.episode_id, REPLY_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.FOUND, planner.output()[-3000:]
        live = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, request.episode_id))
        goals = [recorded.goals[i].node_id for i in sorted(recorded.goals)]
        assert [live[i].node_id for i in sorted(live)] == goals == [s["leaf"] for s in building_bag.record["steps"]]
        assert f"{len(goals)} of {len(goals)} recorded goals matched" in played.stdout, played.stdout
    finally:
        probe.close()
        group.close()


def test_floor_maps_need_no_play_qos_override() -> None:
    """The shipped override file cannot name every floor's topic; it need not: a floor map's history
    (depth 1) fits ``ros2 bag play``'s default depth, and its durability comes from the recorded offer."""
    import yaml

    from prophec_sim.bags import rosbag2_mcap

    spec = topics.floor_map_topic("floor1")
    assert spec.qos.depth <= rosbag2_mcap.ROSBAG2_PLAY_DEFAULT_DEPTH and spec.qos.latched
    shipped = yaml.safe_load((Path(__file__).resolve().parents[1] / "src" / "prophec_sim" / "config"
                              / rosbag2_mcap.PLAY_QOS_OVERRIDES_FILE).read_text(encoding="utf-8"))
    assert not [name for name in shipped if storage.floor_id_of(name) is not None]
    assert shipped == rosbag2_mcap.play_qos_overrides()
