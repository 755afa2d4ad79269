"""The ROS 2 node suite end to end: sim, executor and planner as real processes over DDS.

A probe node in the test process publishes the search request and collects goals, observations,
statuses and error reports. Decisions are compared with the pure-Python episode runner
(``prophec_sim.episode.runner.run_episode``) on the same house and seed.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.search import EpisodeState, Method, Metric, PlannerConfig, Scenario

#: Generated house used by most tests, and an object type that is / is not in it.
HOUSE_SEED = 7
PRESENT_TARGET = "book"
ABSENT_TARGET = "laptop"
#: Upper bound for one episode over DDS (start-up and discovery included), seconds.
EPISODE_TIMEOUT_S = 60.0
#: Robot speed in the restart tests (m/s): slow enough to kill a node while the robot drives.
RESTART_SPEED_MPS = 3.0
#: How long to wait for messages that may trail the terminal status (s).
LATE_MESSAGE_TIMEOUT_S = 5.0
#: Upper bound for a node's error report about an injected message to arrive (s).
REPORT_TIMEOUT_S = 30.0
#: Node start-up + discovery bound, seconds.
STARTUP_TIMEOUT_S = 30.0

ROOT = Path(__file__).resolve().parent.parent
CONFIG_FILES = {
    "sim": ROOT / "src/prophec_sim/config/household_sim.yaml",
    "executor": ROOT / "src/prophec_sim/config/executor.yaml",
    "planner": ROOT / "src/prophec_planner/config/planner.yaml",
}



# -- parameter files (no ROS traffic) ----------------------------------------------------------------


def test_parameter_files_match_the_node_configs() -> None:
    import yaml

    from prophec_msgs_py.security.node_security import SecurityConfig
    from prophec_planner.nodes.config import PlannerNodeConfig
    from prophec_sim.nodes.executor_config import ExecutorConfig
    from prophec_sim.nodes.sim_node import SimConfig

    for (key, path), (node_name, cls) in zip(
        CONFIG_FILES.items(),
        ((topics.SIM_NODE, SimConfig), (topics.EXECUTOR_NODE, ExecutorConfig), (topics.PLANNER_NODE, PlannerNodeConfig)),
    ):
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        params = data["/**"]["ros__parameters"]  # applies under any namespace and node name
        security = {name: params.pop(name) for name in SecurityConfig.__dataclass_fields__}
        assert SecurityConfig(**security) == SecurityConfig(), key  # message security off, at its defaults
        assert set(params) == set(cls.__dataclass_fields__), key
        assert cls(**params).validate() is not None


# -- fixtures ----------------------------------------------------------------------------------------


@dataclass
class Suite:
    group: ProcessGroup
    probe: Probe
    requested_at: float = 0.0

    def start_sim(self, **params: Any) -> Any:
        return self.group.start(SIM, "sim", params={"house_seed": HOUSE_SEED, **params})

    def start_executor(self, **kwargs: Any) -> Any:
        params = {"speed_mps": 0.0, **kwargs.pop("params", {})}
        return self.group.start(EXECUTOR, "executor", params=params, **kwargs)

    def start_planner(self, **params: Any) -> Any:
        return self.group.start(PLANNER, "planner", params=params)

    def start_all(self, speed_mps: float = 0.0, with_files: bool = False) -> None:
        files = {k: (v if with_files else None) for k, v in CONFIG_FILES.items()}
        self.group.start(SIM, "sim", params={"house_seed": HOUSE_SEED}, params_file=files["sim"])
        self.start_executor(params={"speed_mps": speed_mps}, params_file=files["executor"])
        self.group.start(PLANNER, "planner", params_file=files["planner"])

    def request(self, episode_id: str, target: str, method: Method, start_room: str | None = "living_room0",
                scenario: Scenario = Scenario.PARTIALLY_OBSERVED, config: PlannerConfig | None = None,
                ) -> messages.SearchRequest:
        request = messages.SearchRequest(
            episode_id=episode_id, target=target, method=method, scenario=scenario, start_room=start_room,
            planner=config or PlannerConfig(seed=3),
        )
        # The request is latched, but wait for the three nodes so discovery time is not counted twice.
        assert self.probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), self.group.logs()
        if any(node.module == PLANNER and node.running for node in self.group.nodes):
            # leaf_goal keeps only its last goal for a late reader: the probe must hear every goal.
            assert self.probe.wait_for_publishers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), self.group.logs()
        self.requested_at = time.monotonic()
        self.probe.publish(topics.SEARCH_REQUEST, request)
        return request

    def wait_terminal(self, episode_id: str, timeout_s: float = EPISODE_TIMEOUT_S) -> messages.EpisodeStatus:
        status = self.probe.wait_for_episode(episode_id, timeout_s, LATE_MESSAGE_TIMEOUT_S)
        assert status is not None, f"episode {episode_id} did not end within {timeout_s} s\n{self.group.logs()}"
        return status

    def goals(self, episode_id: str) -> dict[int, messages.LeafGoal]:
        return distinct_by_index(self.probe.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))

    def observations(self, episode_id: str) -> dict[int, messages.Observation]:
        return distinct_by_index(self.probe.of(topics.OBSERVATION, messages.Observation, episode_id))

    def reported(self, node: str, fragment: str, timeout_s: float = REPORT_TIMEOUT_S) -> bool:
        """Whether ``node`` reports an error whose reason contains ``fragment`` (spinning until it
        does, at most ``timeout_s``): a report is the event that an injected message was consumed."""
        return bool(self.probe.spin_until(
            lambda: any(fragment in r.reason for r in self.errors(node)), timeout_s))

    def errors(self, node: str | None = None) -> list[messages.ErrorReport]:
        reports = self.probe.of(topics.ERRORS, messages.ErrorReport)
        return [r for r in reports if node is None or r.node == node]


@pytest.fixture
def suite(tmp_path: Path) -> Iterator[Suite]:
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe()
    try:
        yield Suite(group, probe)
    finally:
        group.close()
        probe.close()


def runner_result(request: messages.SearchRequest) -> Any:
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    problem = Problem(request.start_room or house.rooms()[0], request.target, request.scenario)
    return run_episode(house, problem, request.method, request.planner)


def assert_same_as_runner(
    suite: Suite, request: messages.SearchRequest, status: messages.EpisodeStatus, injected: frozenset[str] = frozenset()
) -> None:
    """Goals, observations and outcome equal the episode runner's (``injected``: goal nodes the test faked)."""
    result = runner_result(request)
    goals = suite.goals(request.episode_id)
    observations = suite.observations(request.episode_id)
    assert [goals[i].node_id for i in sorted(goals)] == list(result.leaves_visited)
    # the same floor plans: every goal names the map digest the runner's decision used (the house's grid)
    assert [goals[i].map_digest for i in sorted(goals)] == [s.decision["map_digest"] for s in result.steps]
    assert all(s.decision["map_digest"] is not None for s in result.steps)
    assert status.state is result.outcome, status.summary()
    assert status.decisions == result.leaf_steps
    for step in result.steps:
        observation = observations[step.index]
        assert (observation.node_reached, observation.reached, observation.found) == (step.leaf, step.reached, step.found)
        assert set(observation.revealed_node_ids) == set(step.revealed)
        if step.reached:
            assert observation.path_length_m == pytest.approx(step.astar_m)
    for index, goal in goals.items():  # every republished goal (restarts) repeats the same decision
        again = {g.node_id for g in suite.probe.of(topics.LEAF_GOAL, messages.LeafGoal, request.episode_id)
                 if g.decision_index == index and g.node_id not in injected}
        assert again == {goal.node_id}


# -- tests -----------------------------------------------------------------------------------------------




@pytest.mark.ros
def test_episode_found_over_dds_matches_runner(suite: Suite) -> None:
    started = time.monotonic()
    suite.start_all()
    request = suite.request("found-1", PRESENT_TARGET, Method.PROPHEC_DOMAIN)
    status = suite.wait_terminal("found-1")
    elapsed = time.monotonic() - suite.requested_at
    startup = suite.requested_at - started
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status)
    observations = suite.observations("found-1")
    assert observations[max(observations)].found and status.found_at == observations[max(observations)].node_reached
    seqs = [o.graph_seq for o in observations.values() if o.reached]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    probe = suite.probe
    probe.spin_until(lambda: probe.raw[topics.MARKERS_BELIEF.name] and probe.raw[topics.PATH.name], 5.0)
    assert probe.raw[topics.MAP.name], "no map received"
    assert probe.raw[topics.PATH.name] and probe.raw[topics.GOAL_POSE.name]
    assert probe.raw[topics.MARKERS_BELIEF.name] and probe.raw[topics.MARKERS_SCENE_GRAPH.name]
    assert suite.errors() == []
    for node in suite.group.nodes:
        assert node.stop(signal.SIGINT) == 0, node.output()[-2000:]
    print(f"\nepisode over DDS: {status.decisions} decisions, {elapsed:.2f} s from request to FOUND "
          f"(node start-up + discovery before that: {startup:.2f} s)")


@pytest.mark.ros
def test_an_episode_on_grid_metres_over_dds_matches_runner(suite: Suite) -> None:
    """``PlannerConfig.metric`` = grid reaches the planner node in the request: its decisions (on the
    geodesic tables its worker fills) equal the runner's with the same config."""
    suite.start_all()
    request = suite.request("grid-1", PRESENT_TARGET, Method.PROPHEC_PLUS_DOMAIN,
                            config=PlannerConfig(seed=3, metric=Metric.GRID))
    status = suite.wait_terminal("grid-1")
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status)
    assert suite.errors() == []


@pytest.mark.ros
def test_absent_target_exhausts_and_sigterm_stops_every_node(suite: Suite) -> None:
    suite.start_all(with_files=True)  # the packaged YAML files, with speed and house overridden
    request = suite.request("absent-1", ABSENT_TARGET, Method.RANDOM)
    status = suite.wait_terminal("absent-1")
    assert status.state is EpisodeState.EXHAUSTED, status.summary()
    assert_same_as_runner(suite, request, status)
    for node in suite.group.nodes:
        assert node.stop(signal.SIGTERM) == 0, node.output()[-2000:]
        assert not node.running


@pytest.mark.ros
def test_bad_input_is_reported_and_the_episode_still_completes(suite: Suite) -> None:
    suite.start_all(speed_mps=2.0)
    probe = suite.probe
    # Before the request (once every node listens): garbage and a wrong version.
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), suite.group.logs()
    assert probe.wait_for_subscribers(topics.ARRIVAL, 1, STARTUP_TIMEOUT_S), suite.group.logs()
    probe.publish_text(topics.SEARCH_REQUEST, "{not json")
    probe.publish_text(topics.ARRIVAL, '{"schema":"prophec/arrival/99","episode_id":"bad-1"}')
    # The latched request topic keeps one message: the garbage must be taken before the request.
    for node in (topics.SIM_NODE, topics.EXECUTOR_NODE, topics.PLANNER_NODE):
        assert suite.reported(node, "invalid JSON"), (node, suite.group.logs())
    assert suite.reported(topics.SIM_NODE, "unsupported version"), suite.group.logs()
    request = suite.request("bad-1", PRESENT_TARGET, Method.GREEDY_DOMAIN)
    first = probe.spin_until(lambda: suite.goals("bad-1").get(0), STARTUP_TIMEOUT_S)
    assert first is not None, suite.group.logs()
    good = suite.goals("bad-1")[0]
    # leaf_goal is latched with depth 1: a sample published before the executor's reader has
    # matched the probe's (new) writer, or while an earlier one still waits in that reader, is
    # replaced by the next one. So each injected goal waits for the executor's report of it.
    probe.publish_text(topics.LEAF_GOAL, messages.encode(good).replace("prophec/leaf_goal/1", "prophec/leaf_goal/2"))
    assert suite.reported(topics.EXECUTOR_NODE, "unsupported version 2"), suite.group.logs()
    probe.publish(topics.LEAF_GOAL, replace(good, episode_id="another-episode"))
    assert suite.reported(topics.EXECUTOR_NODE, "another-episode"), suite.group.logs()
    probe.publish(topics.LEAF_GOAL, replace(good, node_id="no_such_node", belief={"no_such_node": 1.0}))
    probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="another-episode", decision_index=0, node_id="x"))
    probe.publish(topics.OBSERVATION, messages.Observation(
        episode_id="another-episode", decision_index=0, node_reached="x", found=True))
    probe.publish(topics.SCENE_GRAPH, messages.SceneGraphUpdate(
        kind=messages.UpdateKind.DELTA, seq=500, house_id=f"gen-{HOUSE_SEED}", episode_id="bad-1"))
    probe.publish_text(topics.SNAPSHOT_REQUEST, "[]")
    status = suite.wait_terminal("bad-1")
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status, injected=frozenset({"no_such_node"}))
    expected = {
        topics.SIM_NODE: ("invalid JSON", "unsupported version", "another-episode"),
        topics.EXECUTOR_NODE: ("invalid JSON", "unsupported version 2", "another-episode", "no_such_node", "gap"),
        topics.PLANNER_NODE: ("invalid JSON", "gap", "another-episode"),  # the malformed request reached everyone
    }
    for node, fragments in expected.items():
        for fragment in fragments:
            assert suite.reported(node, fragment), (node, fragment, [r.reason for r in suite.errors(node)])
    for node in suite.group.nodes:
        assert node.running, node.output()[-2000:]


def _kill_and_restart(suite: Suite, which: str) -> tuple[messages.SearchRequest, messages.EpisodeStatus]:
    suite.start_sim()
    executor = suite.start_executor(params={"speed_mps": RESTART_SPEED_MPS})
    planner = suite.start_planner()
    request = suite.request(f"restart-{which}", PRESENT_TARGET, Method.PROPHEC_DOMAIN)
    episode = request.episode_id
    probe = suite.probe
    # Kill mid-episode, right after goal 1 is published (the robot is usually still driving to it).
    assert probe.spin_until(lambda: 1 in suite.goals(episode), EPISODE_TIMEOUT_S), suite.group.logs()
    assert suite.probe.terminal_status(episode) is None, "episode too fast to interrupt; lower RESTART_SPEED_MPS"
    victim = planner if which == "planner" else executor
    suite.group.kill(victim)
    if which == "planner":
        successor = suite.start_planner()
    else:
        successor = suite.start_executor(params={"speed_mps": RESTART_SPEED_MPS})
    status = suite.wait_terminal(episode)
    # The successor really took part: it planned / drove the rest of the episode.
    assert ("leaf_goal" if which == "planner" else "arrived at") in successor.output(), successor.output()
    return request, status


@pytest.mark.ros
def test_planner_restart_mid_episode_gives_the_same_decisions(suite: Suite) -> None:
    request, status = _kill_and_restart(suite, "planner")
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status)


@pytest.mark.ros
def test_executor_restart_mid_episode_gives_the_same_decisions(suite: Suite) -> None:
    request, status = _kill_and_restart(suite, "executor")
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status)


@pytest.mark.ros
def test_unreachable_goals_end_with_a_clear_status(suite: Suite) -> None:
    from prophec_msgs_py.ros.adapter import grid_to_msg

    from prophec_msgs_py.topics import LATCHED_LAST, TopicSpec

    from prophec_msgs_py.ros.adapter import map_info_of, string_msg

    # The executor drives only on a floor plan the episode's sim instance announces, so the
    # blocked plan comes with a MapInfo naming the sim's instance, on remapped map and map-info topics.
    blocked_topic = TopicSpec("/test/blocked_map", "nav_msgs/msg/OccupancyGrid", LATCHED_LAST)
    blocked_info_topic = TopicSpec("/test/blocked_map_info", "std_msgs/msg/String", topics.MAP_INFO.qos)
    blocked = OccupancyGrid(np.ones((50, 50), dtype=bool), 0.2)
    suite.start_sim()
    sim_info = suite.probe.spin_until(lambda: suite.probe.of(topics.MAP_INFO, messages.MapInfo), STARTUP_TIMEOUT_S)
    assert sim_info, suite.group.logs()
    blocked_msg = grid_to_msg(blocked)
    suite.probe.publisher(blocked_info_topic).publish(
        string_msg(map_info_of(blocked_msg, sim_info[0].sim_instance, sim_info[0].house_id)))
    suite.probe.publisher(blocked_topic).publish(blocked_msg)
    suite.start_executor(remaps={topics.MAP.name: blocked_topic.name, topics.MAP_INFO.name: blocked_info_topic.name})
    suite.start_planner()
    suite.request("blocked-1", PRESENT_TARGET, Method.RANDOM)
    status = suite.wait_terminal("blocked-1")
    observations = suite.observations("blocked-1")
    assert status.state is EpisodeState.EXHAUSTED, status.summary()
    assert "unreachable" in status.reason
    assert observations and all(not o.reached and "unreachable" in o.reason for o in observations.values())
    assert len(observations) == status.decisions


@pytest.mark.ros
def test_bad_parameters_refuse_to_start(suite: Suite) -> None:
    sim = suite.group.start(SIM, "sim", params={"house_seed": -1})
    missing = suite.group.start(SIM, "sim", params={"dataset_file": "/nonexistent/house_9999.json"})
    executor = suite.group.start(EXECUTOR, "executor", params={"speed_mps": -2.0})
    wrong_type = suite.group.start(PLANNER, "planner", params={"graph_wait_s": "soon"})
    for node, words in ((sim, "house_seed"), (missing, "dataset_file"), (executor, "speed_mps"),
                        (wrong_type, "graph_wait_s")):
        code = node.wait(STARTUP_TIMEOUT_S)
        assert code not in (None, 0), node.output()
        assert words in node.output()


@pytest.mark.ros
def test_prophec_sm_episode_matches_runner(suite: Suite) -> None:
    suite.start_all()
    request = suite.request("sm-1", PRESENT_TARGET, Method.PROPHEC_SM)
    status = suite.wait_terminal("sm-1", timeout_s=2 * EPISODE_TIMEOUT_S)
    assert status.state is EpisodeState.FOUND, status.summary()
    assert_same_as_runner(suite, request, status)
    assert math.isfinite(sum(g.planning_time_s for g in suite.goals("sm-1").values()))


#: Data-set house, target and method on which the data-set link model (fitted on the tuning split)
#: and the household tables decide differently from the first decision on (bedroom1 / bed0).
DATASET_HOUSE = "house_0004.json"
DATASET_TARGET = "laptop"
DATASET_METHOD = Method.PROPHEC_DOMAIN
DATASET_FIRST_GOAL = "bedroom1"


def runner_cli_record(house_file: Path, request: messages.SearchRequest, out: Path) -> dict[str, Any]:
    """The result record of ``prophec_episode --dataset-file`` (the runner's own choice of link model)."""
    import json

    from prophec_sim.episode.cli import main as episode_main

    args = ["--dataset-file", str(house_file), "--target", request.target, "--method", request.method.value,
            "--scenario", request.scenario.value, "--seed", str(request.planner.seed), "--out-json", str(out)]
    assert episode_main(args) == 0
    return json.loads(out.read_text(encoding="utf-8"))


@pytest.mark.ros
@pytest.mark.dataset
def test_dataset_house_episode_matches_runner(suite: Suite, dataset_dir: Path, tmp_path: Path) -> None:
    """A data-set house (0.02 m grid, 800 x 800 map message), start room left to the sim's default: the
    nodes search it with the link model ``prophec_episode --dataset-file`` uses (the one rule of
    ``link_model_choice``), so goals, outcome and path lengths equal the runner's."""
    house_file = dataset_dir / DATASET_HOUSE
    suite.group.start(SIM, "sim", params={"dataset_file": str(house_file)})
    suite.start_executor()
    suite.start_planner()
    request = suite.request("dataset-1", DATASET_TARGET, DATASET_METHOD, start_room=None)
    status = suite.wait_terminal("dataset-1")
    record = runner_cli_record(house_file, request, tmp_path / "runner.json")
    goals = suite.goals("dataset-1")
    assert record["leaves_visited"][0] == DATASET_FIRST_GOAL, record["leaves_visited"]
    assert [goals[i].node_id for i in sorted(goals)] == record["leaves_visited"]
    assert status.state.value == record["outcome"] == EpisodeState.FOUND.value, status.summary()
    assert status.decisions == record["leaf_steps"]
    observations = suite.observations("dataset-1")
    steps = record["steps"]
    assert [observations[s["index"]].path_length_m for s in steps] == pytest.approx([s["astar_m"] for s in steps])
