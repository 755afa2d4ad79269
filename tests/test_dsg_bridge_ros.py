"""A full episode through dsg_bridge + planner + executor (real processes over DDS), with the scene
graph streamed over ZMQ on 127.0.0.1 by a stand-in for Hydra: this test holds a ``World`` and, on each
arrival, checks the container and streams the new observed graph (a Spark-DSG export, explored
containers marked in its metadata). No sim runs: "found" is the bridge's reading of the graph."""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import pytest
from ros_harness import EXECUTOR, PLANNER, Probe, ProcessGroup, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.scene_graph import TRANSITION_COST_M, NodeClass
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
#: Upper bound for the episode over DDS, start-up included (s).
EPISODE_TIMEOUT_S = 90.0
#: Seconds between two sends of the current graph (ZMQ PUB/SUB drops what is sent before a connect).
SEND_PERIOD_S = 0.2
#: The bridge's quiet-time rule set far beyond the test: checks here complete by the explicit mark.
SETTLE_S = 60.0
STARTUP_TIMEOUT_S = 30.0
#: Exit code of a node whose parameters are bad (``prophec_msgs_py.ros.adapter``).
EXIT_BAD_CONFIG = 2

BRIDGE = "prophec_sim.nodes.dsg_bridge_node"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: A multi-floor home through the bridge (floors travel as Spark-DSG metadata): fully known, ``book``
#: lies two floors up, so its goals cross storeys; the runner and the planner node pick its link model
#: by the one rule (``building_tables.link_model_for_graph``).
BUILDING = "home"
#: The executor's reported distances and ``plan_route`` on the bridge's floor grids agree to this (m).
DISTANCE_TOLERANCE_M = 1e-6
#: The partially observed home's target: found on floor1 after 15 checks, so floor1 appears mid-episode.
PO_TARGET = "trash_can"


def _expected_distances(house, scenario: Scenario, start_room: str, goals: list[str]) -> list:  # noqa: ANN001
    """The routes the executor should drive for ``goals`` (all reached, in order): ``plan_route`` on the
    bridge's all-free floor grids of the graph the stand-in streams first (fully known: it only gains
    explored flags, so the grids never change)."""
    from prophec_msgs_py.spark_dsg_convert import to_spark_dsg
    from prophec_sim.hydra.bridge import live_graph
    from prophec_sim.hydra.bridge_maps import bridge_house
    from prophec_sim.nodes.dsg_bridge_node import BridgeConfig
    from prophec_sim.world.building_navigation import plan_route
    from prophec_sim.world.household import World

    first = World(house, scenario, start_room, TARGET).observed
    defaults = BridgeConfig()
    nav = bridge_house(house.id, live_graph(to_spark_dsg(first, house.id)).graph, defaults.map_resolution_m,
                       defaults.map_margin_m)
    return [plan_route(nav, a, b) for a, b in zip([start_room, *goals], goals)]


def _building_with_bad_floor_id(bad_id: str = "ground floor"):  # noqa: ANN202 (House, SceneGraph)
    """The home building, and its graph with the ground floor renamed to ``bad_id`` (no topic name)."""
    from dataclasses import replace

    from prophec_msgs_py.scene_graph import SceneGraph
    from prophec_sim.world.building_generator import generate_preset

    house = generate_preset(BUILDING, 0)
    ground = house.floors()[0]
    renamed = lambda i: bad_id if i == ground else i  # noqa: E731
    bad = SceneGraph([replace(n, id=bad_id) if n.id == ground else n for n in house.graph],
                     [replace(e, source=renamed(e.source), target=renamed(e.target)) for e in house.graph.edges])
    return house, bad


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "building", "target"),
                         [(s, None, TARGET) for s in Scenario] + [(Scenario.FULLY_KNOWN, BUILDING, TARGET),
                                                                  (Scenario.PARTIALLY_OBSERVED, BUILDING, PO_TARGET)],
                         ids=[s.value for s in Scenario] + [f"{BUILDING}_building", f"{BUILDING}_building_partial"])
def test_episode_on_a_graph_streamed_over_zmq(group: ProcessGroup, scenario: Scenario, building: str | None,
                                              target: str) -> None:
    import spark_dsg
    import zmq
    from spark_dsg.zmq import DsgSender

    from prophec_msgs_py.spark_dsg_convert import to_spark_dsg
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.building_generator import generate_preset, link_model_for
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_preset(building, 0) if building else generate_house(HOUSE_SEED)
    start_room = house.rooms()[0]
    config = PlannerConfig(seed=3)
    # The planner node picks the link model by the one rule; the runner is given the same model.
    expected = run_episode(house, Problem(start_room, target, scenario), Method.PROPHEC_DOMAIN, config,
                           link_model=link_model_for(house) if building else None)
    assert expected.found and expected.leaf_steps >= 2, "pick a problem that needs several checks"

    url = f"tcp://127.0.0.1:{_free_port()}"
    context = zmq.Context()
    sender = DsgSender(url, context=context)
    probe = Probe()
    try:
        world = World(house, scenario, start_room, target)
        group.start(BRIDGE, "bridge", params={"zmq_url": url, "settle_s": SETTLE_S})
        group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
        group.start(PLANNER, "planner")
        request = messages.SearchRequest(episode_id="hydra-1", target=target, method=Method.PROPHEC_DOMAIN,
                                         scenario=scenario, start_room=start_room, planner=config)
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        probe.publish(topics.SEARCH_REQUEST, request)

        def bad_graph_reported() -> bool:
            sender.send(spark_dsg.DynamicSceneGraph())  # no rooms: reported, the request waits for a good one
            return bool(probe.of(topics.ERRORS, messages.ErrorReport))

        assert probe.spin_until(bad_graph_reported, STARTUP_TIMEOUT_S), group.logs()
        checked: set[int] = set()
        last_send = 0.0
        deadline = time.monotonic() + EPISODE_TIMEOUT_S
        status = None
        while time.monotonic() < deadline and status is None:
            for arrival in distinct_by_index(probe.of(topics.ARRIVAL, messages.Arrival, "hydra-1")).values():
                if arrival.decision_index not in checked and arrival.reached:
                    checked.add(arrival.decision_index)
                    world.check(arrival.node_id)  # what the robot's camera shows Hydra there
                    last_send = 0.0
            if time.monotonic() - last_send >= SEND_PERIOD_S:
                sender.send(to_spark_dsg(world.observed, house.id))
                last_send = time.monotonic()
            probe.spin_for(0.05)
            status = probe.terminal_status("hydra-1")
        assert status is not None, f"no terminal status within {EPISODE_TIMEOUT_S} s\n{group.logs()}"
        probe.spin_until(lambda: len(distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation,
                                                                  "hydra-1"))) >= status.decisions, 5.0)
        goals = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "hydra-1"))
        observations = distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, "hydra-1"))
        assert status.state is EpisodeState.FOUND, status.summary()
        assert [goals[i].node_id for i in sorted(goals)] == list(expected.leaves_visited)
        assert [observations[s.index].found for s in expected.steps] == [s.found for s in expected.steps]
        for step in expected.steps:
            assert set(observations[step.index].revealed_node_ids) == set(step.revealed)
        if building:
            assert len({house.graph.floor_of(g.node_id) for g in goals.values()} - {None}) >= 2, "goals on 2 floors"
        if building and scenario is Scenario.PARTIALLY_OBSERVED:
            # The grids grow with the graph (cell alignment moves), so no exact figure: a goal on another
            # floor than the robot costs at least the plan-view distance plus a transition.
            arrivals = distinct_by_index(probe.of(topics.ARRIVAL, messages.Arrival, "hydra-1"))
            robot, crossings = start_room, 0
            for i in sorted(arrivals):
                goal = arrivals[i].node_id
                assert arrivals[i].reached, arrivals[i]
                if house.graph.floor_of(goal) != house.graph.floor_of(robot):
                    crossings += 1
                    least = math.dist(house.graph.node(robot).stand_point, house.graph.node(goal).stand_point)
                    assert arrivals[i].path_length_m >= least + min(TRANSITION_COST_M.values()), (robot, goal)
                robot = goal
            assert crossings >= 1
        elif building:
            # The executor drove per-floor routes: each arrival's length is plan_route's cost on the
            # bridge's floor grids, stairs and lift costs included (one all-free map would have none).
            arrivals = distinct_by_index(probe.of(topics.ARRIVAL, messages.Arrival, "hydra-1"))
            order = sorted(arrivals)
            assert all(arrivals[i].reached for i in order)
            routes = _expected_distances(house, scenario, start_room, [arrivals[i].node_id for i in order])
            assert [arrivals[i].path_length_m for i in order] == pytest.approx(
                [r.cost_m for r in routes], abs=DISTANCE_TOLERANCE_M)
            assert sum(len(r.transitions) for r in routes) >= 1, "some goal needs stairs or a lift"
            for i, route in zip(order, routes):
                assert arrivals[i].path_length_m == pytest.approx(
                    route.driven_m + sum(t.cost_m for t in route.transitions), abs=DISTANCE_TOLERANCE_M)
        reports = probe.of(topics.ERRORS, messages.ErrorReport)
        assert reports and all(r.node == "dsg_bridge" and "no room" in r.reason for r in reports), reports
    finally:
        probe.close()
        group.close()
        sender._socket.close(linger=0)
        context.term()


#: The packaged parameter file of the bridge.
PARAMS_FILE = Path(__file__).resolve().parent.parent / "src/prophec_sim/config/dsg_bridge.yaml"


def test_parameter_file_matches_the_bridge_config_and_names_no_source() -> None:
    """Keyed ``/**`` like every other parameter file (any node name and namespace), one entry per
    config field and message-security parameter, and neither source set: the user picks one with ``-p``."""
    import yaml

    from prophec_msgs_py.security.node_security import SecurityConfig
    from prophec_sim.nodes.dsg_bridge_node import BridgeConfig

    params = yaml.safe_load(PARAMS_FILE.read_text(encoding="utf-8"))["/**"]["ros__parameters"]
    security = {name: params.pop(name) for name in SecurityConfig.__dataclass_fields__}
    assert SecurityConfig(**security) == SecurityConfig()  # message security off, at its defaults
    assert set(params) == set(BridgeConfig.__dataclass_fields__)
    assert params["dsg_file"] == params["zmq_url"] == ""
    assert BridgeConfig(**{**params, "dsg_file": str(PARAMS_FILE)}).validate() is not None
    assert BridgeConfig(**{**params, "zmq_url": "tcp://127.0.0.1:8001"}).validate() is not None


@pytest.mark.parametrize("sources", [{}, {"dsg_file": "g.json", "zmq_url": "tcp://127.0.0.1:8001"}],
                         ids=["neither", "both"])
def test_a_bridge_config_without_exactly_one_source_names_both_parameters(sources: dict[str, str]) -> None:
    from prophec_sim.nodes.dsg_bridge_node import BridgeConfig

    with pytest.raises(ValueError) as err:
        BridgeConfig(**sources).validate()
    message = str(err.value)
    assert "dsg_file" in message and "zmq_url" in message and "-p dsg_file:=" in message
    assert ("both are set" if sources else "neither is set") in message


@pytest.mark.ros
def test_the_parameter_file_with_a_graph_file_on_the_command_line_runs_the_bridge(
    group: ProcessGroup, tmp_path: Path
) -> None:
    """``--params-file dsg_bridge.yaml -p dsg_file:=X``: the bridge loads X and announces its map."""
    from prophec_msgs_py.spark_dsg_convert import save_dsg, to_spark_dsg
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    graph = tmp_path / "house.json"
    save_dsg(to_spark_dsg(house.graph, house.id), graph)
    probe = Probe()
    try:
        bridge = group.start(BRIDGE, "bridge", params={"dsg_file": str(graph)}, params_file=PARAMS_FILE)
        assert probe.spin_until(lambda: probe.of(topics.MAP_INFO, messages.MapInfo) or not bridge.running,
                                STARTUP_TIMEOUT_S), group.logs()
        assert bridge.running, bridge.output()
        assert [i.house_id for i in probe.of(topics.MAP_INFO, messages.MapInfo)] == [house.id]
    finally:
        probe.close()


@pytest.mark.ros
def test_the_parameter_file_alone_stops_the_bridge_naming_both_sources(group: ProcessGroup) -> None:
    node = group.start(BRIDGE, "bridge", params_file=PARAMS_FILE)
    assert node.wait(STARTUP_TIMEOUT_S) == EXIT_BAD_CONFIG
    assert "set exactly one of dsg_file" in node.output() and "-p zmq_url:=" in node.output()


@pytest.mark.ros
@pytest.mark.parametrize("bad", ["unreadable", "floor_id"])
def test_a_bad_graph_file_stops_the_bridge_with_a_clear_reason(group: ProcessGroup, tmp_path: Path, bad: str) -> None:
    path = tmp_path / "bad.json"
    if bad == "unreadable":
        path.write_text("{nope", encoding="utf-8")
        reason = "bad.json is not JSON, so not a Spark-DSG graph"
    else:
        from prophec_msgs_py.spark_dsg_convert import save_dsg, to_spark_dsg

        house, graph = _building_with_bad_floor_id()
        save_dsg(to_spark_dsg(graph, house.id), path)
        reason = "dsg_file: floor id 'ground floor' cannot name a map topic"
    node = group.start(BRIDGE, "bridge", params={"dsg_file": str(path)})
    assert node.wait(STARTUP_TIMEOUT_S) == EXIT_BAD_CONFIG
    assert reason in node.output()


#: The file episode: a target the robot finds only after several checks, started from a room named
#: by its Hydra symbol (the bridge and the runner resolve it to the room's id).
FILE_TARGET = "book"
FILE_START_INDEX = 4


@pytest.mark.ros
@pytest.mark.slow
def test_an_episode_on_a_hydra_file_searches_and_decides_like_prophec_episode(
    group: ProcessGroup, tmp_path: Path
) -> None:
    """A Hydra-structured file is the house's ground truth: the bridge hides what the robot has not
    looked at, so the episode runs real decisions, and they equal ``prophec_episode --dsg-file`` on the
    same file, target, start room (given as Hydra's ``R<i>``) and seed."""
    import json

    from hydra_graphs import hydra_layout

    from prophec_msgs_py.spark_dsg_convert import from_spark_dsg, load_dsg, save_dsg
    from prophec_sim.episode.cli import main as episode_main
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    graph = tmp_path / "hydra.json"
    save_dsg(hydra_layout(house.graph), graph)
    aliases = from_spark_dsg(load_dsg(graph)).room_aliases
    start_id = house.rooms()[FILE_START_INDEX]
    start_symbol = next(s for s, room in aliases.items() if room == start_id)
    config = PlannerConfig(seed=3)
    scenario, method = Scenario.PARTIALLY_OBSERVED, Method.PROPHEC_DOMAIN
    out = tmp_path / "runner.json"
    assert episode_main(["--dsg-file", str(graph), "--target", FILE_TARGET, "--start-room", start_symbol,
                         "--scenario", scenario.value, "--method", method.value, "--seed", str(config.seed),
                         "--out-json", str(out)]) == 0
    expected = json.loads(out.read_text(encoding="utf-8"))
    assert expected["start_room"] == start_id and expected["outcome"] == "found"
    assert len(expected["steps"]) >= 2, "pick a problem that needs several checks"
    probe = Probe()
    try:
        group.start(BRIDGE, "bridge", params={"dsg_file": str(graph)}, params_file=PARAMS_FILE)
        group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
        group.start(PLANNER, "planner")
        request = messages.SearchRequest(episode_id="file-1", target=FILE_TARGET, method=method,
                                         scenario=scenario, start_room=start_symbol, planner=config)
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        probe.publish(topics.SEARCH_REQUEST, request)
        status = probe.wait_for_episode("file-1", EPISODE_TIMEOUT_S)
        assert status is not None, group.logs()
        goals = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "file-1"))
        observations = distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, "file-1"))
        assert status.state is EpisodeState.FOUND, status.summary()
        assert status.decisions == len(expected["steps"]) > 0
        assert [goals[i].node_id for i in sorted(goals)] == [step["leaf"] for step in expected["steps"]]
        for step in expected["steps"]:
            observation = observations[step["index"]]
            assert (observation.reached, observation.found) == (step["reached"], step["found"])
            assert set(observation.revealed_node_ids) == set(step["revealed"])
        snapshot = next(u for u in probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, "file-1") if u.seq == 0)
        assert not any(n.label == FILE_TARGET for n in snapshot.to_graph().of_class(NodeClass.OBJECT))
        assert probe.of(topics.ERRORS, messages.ErrorReport) == []
    finally:
        probe.close()


@pytest.mark.ros
def test_a_streamed_building_gets_one_announced_grid_per_floor_and_a_bad_floor_id_is_reported(
    group: ProcessGroup,
) -> None:
    """A graph whose floor id cannot name a topic is reported and publishes nothing (the node stays
    up); the good building then goes out as one MapInfo per floor, the ground floor also on ``map``."""
    import zmq
    from spark_dsg.zmq import DsgSender

    from prophec_msgs_py.ros.adapter import grid_from_msg
    from prophec_msgs_py.sim_identity import grid_digest
    from prophec_msgs_py.spark_dsg_convert import to_spark_dsg

    house, bad = _building_with_bad_floor_id()
    url = f"tcp://127.0.0.1:{_free_port()}"
    context = zmq.Context()
    sender = DsgSender(url, context=context)
    probe = Probe()
    try:
        bridge = group.start(BRIDGE, "bridge", params={"zmq_url": url})

        def reported() -> bool:
            sender.send(to_spark_dsg(bad, house.id))
            probe.spin_for(SEND_PERIOD_S)
            return any("cannot name a map topic" in r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport))

        assert probe.spin_until(reported, STARTUP_TIMEOUT_S), group.logs()
        assert bridge.running and probe.of(topics.MAP_INFO, messages.MapInfo) == []
        report = next(r for r in probe.of(topics.ERRORS, messages.ErrorReport) if "map topic" in r.reason)
        assert "'ground floor'" in report.reason

        def announced() -> bool:
            sender.send(to_spark_dsg(house.graph, house.id))
            probe.spin_for(SEND_PERIOD_S)
            return len(probe.of(topics.MAP_INFO, messages.MapInfo)) >= len(house.floors())

        assert probe.spin_until(announced, STARTUP_TIMEOUT_S), group.logs()
        probe.spin_until(lambda: probe.raw[topics.MAP.name], STARTUP_TIMEOUT_S)
        infos = probe.of(topics.MAP_INFO, messages.MapInfo)
        assert [(i.floor.floor_id, i.floor.index, i.floor.count) for i in infos] == [
            (f, k, len(house.floors())) for k, f in enumerate(house.floors())]
        assert all(i.house_id == house.id and i.sim_instance == infos[0].sim_instance for i in infos)
        assert grid_digest(grid_from_msg(probe.raw[topics.MAP.name][-1])) == infos[0].digest
    finally:
        probe.close()
        group.close()
        sender._socket.close(linger=0)
        context.term()


#: A malformed arrival sent after real ones: the bridge's report of it shows it took the ones before
#: (one writer's samples arrive in order; the arrival topic keeps its history).
SENTINEL = "sentinel (not a JSON payload) on "


@pytest.mark.ros
def test_a_cancelled_episode_ends_on_the_bridge_and_gets_nothing_more_published(
    group: ProcessGroup, tmp_path: Path
) -> None:
    """After a cancel the bridge answers no arrival and no snapshot request of that episode, while the
    next episode is served: its snapshot and observation come from the same writers after whatever
    the bridge would have published for the cancelled one. Cancels and snapshot requests are latched
    with depth 1 (a sentinel after one could replace it): the bridge's log line says it took them."""
    from hydra_graphs import hydra_layout

    from prophec_msgs_py.spark_dsg_convert import save_dsg
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    graph = tmp_path / "hydra.json"
    save_dsg(hydra_layout(house.graph), graph)
    probe = Probe()
    try:
        bridge = group.start(BRIDGE, "bridge", params={"dsg_file": str(graph)}, params_file=PARAMS_FILE)
        for topic in (topics.SEARCH_REQUEST, topics.CANCEL_REQUEST, topics.ARRIVAL, topics.SNAPSHOT_REQUEST):
            assert probe.wait_for_subscribers(topic, 1, STARTUP_TIMEOUT_S), (topic.name, group.logs())

        def logged(line: str) -> None:
            assert probe.spin_until(lambda: line in bridge.output(), STARTUP_TIMEOUT_S), group.logs()

        def request(episode_id: str) -> messages.SceneGraphUpdate:
            probe.publish(topics.SEARCH_REQUEST, messages.SearchRequest(
                episode_id=episode_id, target=FILE_TARGET, method=Method.PROPHEC_DOMAIN,
                scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig(seed=3)))
            snapshots = probe.spin_until(lambda: probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, episode_id),
                                         STARTUP_TIMEOUT_S)
            assert snapshots, group.logs()
            return snapshots[0]

        def observed(episode_id: str) -> list[messages.Observation]:
            return probe.of(topics.OBSERVATION, messages.Observation, episode_id)

        def published() -> tuple[int, int]:
            return len(observed("cancel-1")), len(probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, "cancel-1"))

        leaves = sorted(request("cancel-1").to_graph().candidate_leaves())
        assert len(leaves) >= 2
        # Unreachable arrivals: the bridge answers them in the arrival's own callback.
        blocked = {"reached": False, "reason": "blocked", "path_length_m": 1.0}
        probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="cancel-1", decision_index=0, node_id=leaves[0],
                                                       **blocked))
        assert probe.spin_until(lambda: observed("cancel-1"), STARTUP_TIMEOUT_S), group.logs()  # the test can fail
        probe.publish(topics.CANCEL_REQUEST, messages.CancelRequest(episode_id="cancel-1", requester="test",
                                                                    reason="user stop"))
        logged("episode cancel-1 cancelled by test")
        before = published()
        probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="cancel-1", decision_index=1, node_id=leaves[1],
                                                       **blocked))
        probe.publish_text(topics.ARRIVAL, SENTINEL + topics.ARRIVAL.name)
        reports = probe.wait_for_report(topics.DSG_BRIDGE_NODE, lambda r: r.excerpt.startswith(SENTINEL),
                                        STARTUP_TIMEOUT_S)
        assert any(r.excerpt.startswith(SENTINEL) for r in reports), group.logs()
        probe.publish(topics.SNAPSHOT_REQUEST, messages.SnapshotRequest(requester="test", reason="after the cancel"))
        logged("snapshot request of test not answered")
        second = request("cancel-2")  # on the graph writer after any answer to the snapshot request
        probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="cancel-2", decision_index=0,
                                                       node_id=sorted(second.to_graph().candidate_leaves())[0],
                                                       **blocked))
        assert probe.spin_until(lambda: observed("cancel-2"), STARTUP_TIMEOUT_S), group.logs()
        assert published() == before, group.logs()
    finally:
        probe.close()
