"""Every path of an episode ends in a terminal status with a reason, and the robot continues from
where it stopped, over real DDS.

- A node deactivated, shut down or signalled (SIGINT/SIGTERM) mid-episode ends the episode: the
  planner publishes FAILED itself; the sim and executor cancel the episode in their own name
  (``CancelWatch.send``), and the planner, which owns the status, ends it FAILED naming the node and
  the transition or signal.
- A building floor's grid that never comes (a probe plays the sim of office36 and withholds one grid)
  fails the episode after the planner's ``map_wait_s``, naming the floor; a goal that waits for it
  (the probe plays the planner too) makes the executor cancel the episode after its
  ``floor_wait_s``, naming the floor.
- A start room the sim refuses fails the episode at once with the sim's reason, not after the
  planner's ``first_graph_timeout_s`` blaming a missing sim.
- After a preemption with no drive in between (two requests back to back) and after a cancel, the
  next episode's first drive starts at the executor's stop point (a probe plays the planner, so the
  goals and their timing are the test's).
"""

from __future__ import annotations

import math
import re
import signal
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup
from test_ros_lifecycle import Lifecycle

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import make_publisher, make_subscription, string_msg
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
START_ROOM = "living_room0"
#: Node start-up and discovery on a loaded 2-core machine (s).
STARTUP_TIMEOUT_S = 60.0
#: Bound on a status, an acknowledgement, a log line or a path (s): generous, never a measurement.
REPLY_TIMEOUT_S = 60.0
#: Driving speed while a node is stopped mid-drive (m/s): the first drive of house 7 takes seconds.
SLOW_SPEED_MPS = 0.2
#: Driving speed of the stop-point tests (m/s), and how far the robot drives before it is stopped (m),
#: so that the stop point and the start room are far apart.
DRIVE_SPEED_MPS = 1.0
MIN_DRIVEN_M = 1.0
#: The next episode starts within this of the stop point (m): its path begins at the centre of the
#: 0.05 m grid cell holding the stop point (at most 0.035 m away).
STOP_TOLERANCE_M = 0.05
#: The executor's floor_wait_s and the planner's map_wait_s in the withheld-floor tests (s).
FLOOR_WAIT_S = 3.0
STOP_RE = r"episode {episode} {why}: stopping at \((-?[\d.]+), (-?[\d.]+)\)"


def _request(episode_id: str, start_room: str | None = START_ROOM, target: str = TARGET) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target=target, method=Method.GREEDY_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room=start_room,
                                  planner=PlannerConfig(seed=3))


# -- a node that stops mid-episode -------------------------------------------------------------------


def _lifecycle(transition: str) -> Callable[[Probe, ProcessGroup, str], None]:
    def change(probe: Probe, group: ProcessGroup, node_name: str) -> None:
        node = Lifecycle(probe, node_name)
        assert node.wait(), group.logs()
        assert node.change(transition), f"{node_name}: {transition} refused"
    return change


def _signal(sig: signal.Signals) -> Callable[[Probe, ProcessGroup, str], None]:
    def send(probe: Probe, group: ProcessGroup, node_name: str) -> None:
        process = next(n for n in group.nodes if n.log_path.stem.startswith(node_name))
        assert process.stop(sig) == 0, process.output()
    return send


STOPS = {  # test id -> (node, how it stops, the words the reason names)
    "sim-deactivate": (topics.SIM_NODE, _lifecycle("deactivate"), "household_sim deactivate"),
    "executor-deactivate": (topics.EXECUTOR_NODE, _lifecycle("deactivate"), "executor deactivate"),
    "planner-deactivate": (topics.PLANNER_NODE, _lifecycle("deactivate"), "planner deactivate"),
    "planner-shutdown": (topics.PLANNER_NODE, _lifecycle("active_shutdown"), "planner shutdown"),
    "executor-shutdown": (topics.EXECUTOR_NODE, _lifecycle("active_shutdown"), "executor shutdown"),
    "sim-sigterm": (topics.SIM_NODE, _signal(signal.SIGTERM), "household_sim SIGTERM"),
    "planner-sigint": (topics.PLANNER_NODE, _signal(signal.SIGINT), "planner SIGINT"),
    "executor-sigint": (topics.EXECUTOR_NODE, _signal(signal.SIGINT), "executor SIGINT"),
}


@pytest.mark.ros
@pytest.mark.parametrize("case", list(STOPS))
def test_a_node_stopped_mid_episode_ends_it_naming_the_node_and_transition(group: ProcessGroup, case: str) -> None:
    node_name, stop, named = STOPS[case]
    group.start_suite(params={topics.SIM_NODE: {"house_seed": HOUSE_SEED},
                              topics.EXECUTOR_NODE: {"speed_mps": SLOW_SPEED_MPS}})
    probe = Probe(f"probe_stop_{case.replace('-', '_')}")
    try:
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        episode_id = f"stop-{case}"
        probe.publish(topics.SEARCH_REQUEST, _request(episode_id))
        # Mid-episode: the first drive is acknowledged and under way.
        assert probe.spin_until(lambda: probe.of(topics.GOAL_ACK, messages.GoalAck, episode_id),
                                REPLY_TIMEOUT_S), group.logs()
        assert probe.terminal_status(episode_id) is None
        stop(probe, group, node_name)
        status = probe.spin_until(lambda: probe.terminal_status(episode_id), REPLY_TIMEOUT_S)
        assert status is not None, group.logs()
        assert status.state is EpisodeState.FAILED and named in status.reason, status.summary()
        assert len([s for s in probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, episode_id)
                    if s.state.terminal]) == 1, "more than one terminal status"
    finally:
        probe.close()


# -- a building floor that never comes ------------------------------------------------------------------


class WithheldFloor:
    """A probe plays the sim of office36 (sim instance ``<house>@probe-1``): it announces every floor
    with a MapInfo and publishes every floor's grid but the last one's."""

    START = "lift_lobby0"
    TARGET = "plant"

    def __init__(self, probe: Probe) -> None:
        from prophec_msgs_py.floor_maps import map_floors
        from prophec_sim.world.building_generator import generate_preset
        from prophec_sim.world.household import World

        self.probe = probe
        self.house = generate_preset("office36", 0)
        self.instance = f"{self.house.id}@probe-1"
        self.world = World(self.house, Scenario.PARTIALLY_OBSERVED, self.START, self.TARGET)
        self.floors = map_floors(self.house)
        self.withheld = self.floors[-1]

    def publish_maps(self) -> None:
        from prophec_msgs_py.ros.adapter import grid_to_msg, map_info_of

        for floor in self.floors:  # every floor announced; one floor's grid never published
            grid_msg = grid_to_msg(self.house.floor_grids[floor.floor_id])
            info = map_info_of(grid_msg, self.instance, self.house.id)
            self.probe.publish(topics.MAP_INFO, replace(info, floor=floor))
            if floor != self.withheld:
                self.probe.publisher(topics.floor_map_topic(floor.floor_id)).publish(grid_msg)
            if floor.index == 0:
                self.probe.publisher(topics.MAP).publish(grid_msg)

    def start_episode(self, episode_id: str) -> None:
        """The request, then the sim's first scene-graph snapshot of the episode."""
        self.probe.publish(topics.SEARCH_REQUEST, messages.SearchRequest(
            episode_id=episode_id, target=self.TARGET, method=Method.GREEDY_DOMAIN,
            scenario=Scenario.PARTIALLY_OBSERVED, start_room=self.START, planner=PlannerConfig(seed=0)))
        self.probe.publish(topics.SCENE_GRAPH, messages.snapshot_of(
            self.world.observed, 0, self.house.id, episode_id=episode_id, sim_instance=self.instance))


@pytest.mark.ros
def test_a_withheld_floor_grid_fails_the_episode_after_the_map_wait_naming_the_floor(group: ProcessGroup) -> None:
    """The planner plans only on every announced floor plan, so it is the one that waits for the
    withheld grid (``map_wait_s``) and fails the episode naming the floor; the executor, which never
    gets a goal, drives nothing."""
    episode_id = "withheld-floor"
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0, "floor_wait_s": FLOOR_WAIT_S})
    group.start(PLANNER, "planner", params={"map_wait_s": FLOOR_WAIT_S})
    probe = Probe("probe_withheld_floor")
    try:
        sim = WithheldFloor(probe)
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 2, STARTUP_TIMEOUT_S), group.logs()
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), group.logs()
        sim.publish_maps()
        sim.start_episode(episode_id)
        status = probe.spin_until(lambda: probe.terminal_status(episode_id), REPLY_TIMEOUT_S)
        assert status is not None, group.logs()
        assert status.state is EpisodeState.FAILED, status.summary()
        assert sim.withheld.floor_id in status.reason and "map_wait_s" in status.reason, status.summary()
        assert probe.of(topics.ARRIVAL, messages.Arrival, episode_id) == []
        assert all(n.running for n in group.nodes), group.logs()
    finally:
        probe.close()


@pytest.mark.ros
def test_a_goal_waiting_for_a_withheld_floor_grid_is_cancelled_by_the_executor_after_floor_wait(
        group: ProcessGroup) -> None:
    """The executor drives only once every announced floor plan is here: a goal that waits
    ``floor_wait_s`` for the withheld grid makes the executor cancel the episode in its own name and
    report it, both naming the floor; it drives nothing and serves on. The probe plays the sim and
    the planner (the planner itself never sends a goal without every floor)."""
    episode_id = "withheld-floor-goal"
    executor = group.start(EXECUTOR, "executor", params={"speed_mps": 0.0, "floor_wait_s": FLOOR_WAIT_S})
    probe = Probe("probe_withheld_floor_goal")
    cancels: list[messages.CancelRequest] = []

    def on_cancel(msg: Any) -> None:
        request = messages.decode(msg.data)
        if isinstance(request, messages.CancelRequest) and request.episode_id == episode_id:
            cancels.append(request)

    try:
        make_subscription(probe.node, topics.CANCEL_REQUEST, on_cancel)
        sim = WithheldFloor(probe)
        # A leaf on the withheld floor: the drive would end there (any leaf waits for every floor).
        leaf = next(n for n in sorted(sim.world.observed.candidate_leaves())
                    if sim.world.observed.floor_of(n) == sim.withheld.floor_id)
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 1, STARTUP_TIMEOUT_S), group.logs()
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), group.logs()
        assert probe.wait_for_subscribers(topics.SCENE_GRAPH, 1, STARTUP_TIMEOUT_S), group.logs()
        sim.publish_maps()
        sim.start_episode(episode_id)
        probe.publish(topics.LEAF_GOAL, messages.LeafGoal(
            episode_id=episode_id, decision_index=0, node_id=leaf, position=sim.house.graph.node(leaf).stand_point,
            method=Method.GREEDY_DOMAIN, belief={}))
        assert probe.spin_until(lambda: cancels, REPLY_TIMEOUT_S), group.logs()
        cancel = cancels[0]
        assert cancel.requester == topics.EXECUTOR_NODE, cancel.summary()
        assert sim.withheld.floor_id in cancel.reason and "floor_wait_s" in cancel.reason, cancel.summary()
        assert f"goal 0 ({leaf})" in cancel.reason, cancel.summary()

        def names_the_wait(report: messages.ErrorReport) -> bool:
            return report.topic == topics.LEAF_GOAL.name and "floor_wait_s" in report.reason

        reports = [r for r in probe.wait_for_report(topics.EXECUTOR_NODE, names_the_wait) if names_the_wait(r)]
        assert reports, group.logs()
        assert sim.withheld.floor_id in reports[0].reason and sim.instance in reports[0].reason, reports[0]
        assert probe.of(topics.ARRIVAL, messages.Arrival, episode_id) == []
        assert probe.of(topics.GOAL_ACK, messages.GoalAck, episode_id) == []
        assert executor.running, group.logs()
    finally:
        probe.close()


# -- a request the sim refuses -----------------------------------------------------------------------------


@pytest.mark.ros
def test_a_start_room_the_sim_refuses_fails_the_episode_with_the_sims_reason(group: ProcessGroup) -> None:
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(PLANNER, "planner")
    probe = Probe("probe_refused_start")
    try:
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 2, STARTUP_TIMEOUT_S), group.logs()
        probe.publish(topics.SEARCH_REQUEST, _request("refused-start", start_room="attic_on_floor9"))
        status = probe.spin_until(lambda: probe.terminal_status("refused-start"), REPLY_TIMEOUT_S)
        assert status is not None, group.logs()
        assert status.state is EpisodeState.FAILED, status.summary()
        assert "household_sim refused the request" in status.reason, status.summary()
        assert "'attic_on_floor9' is not a room of house" in status.reason, status.summary()
        assert probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, "refused-start") == []
        probe.publish(topics.SEARCH_REQUEST, _request("after-refusal"))  # the sim and planner serve on
        served = probe.spin_until(lambda: probe.terminal_status("after-refusal") or (
            probe.of(topics.LEAF_GOAL, messages.LeafGoal, "after-refusal")), REPLY_TIMEOUT_S)
        assert served, group.logs()
    finally:
        probe.close()


# -- the next episode starts where the robot stopped ---------------------------------------------------


class PlannerProbe:
    """The sim and executor run; the probe sends the requests and plays the planner's goals."""

    def __init__(self, group: ProcessGroup, name: str) -> None:
        from prophec_sim.world.generator import generate_house
        from prophec_sim.world.household import World

        self.group = group
        self.house = generate_house(HOUSE_SEED)
        self.leaves = sorted(World(self.house, Scenario.PARTIALLY_OBSERVED, START_ROOM, TARGET)
                             .observed.candidate_leaves())
        group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
        self.executor = group.start(EXECUTOR, "executor", params={"speed_mps": DRIVE_SPEED_MPS})
        self.probe = Probe(name)
        self.second_client = make_publisher(self.probe.node, topics.SEARCH_REQUEST)

    def wait_ready(self) -> None:
        probe = self.probe
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 2, STARTUP_TIMEOUT_S), self.group.logs()
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), self.group.logs()
        assert probe.spin_until(lambda: self.second_client.get_subscription_count() >= 2, STARTUP_TIMEOUT_S)

    def snapshot(self, episode_id: str) -> Any:
        updates = self.probe.spin_until(
            lambda: self.probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, episode_id), REPLY_TIMEOUT_S)
        assert updates, self.group.logs()
        return updates[0]

    def goal(self, episode_id: str, leaf: str) -> None:
        self.probe.publish(topics.LEAF_GOAL, messages.LeafGoal(
            episode_id=episode_id, decision_index=0, node_id=leaf, position=self.house.graph.node(leaf).stand_point,
            method=Method.GREEDY_DOMAIN, belief={}))

    def drive_far(self, episode_id: str) -> tuple[float, float]:
        """Start ``episode_id`` at the start room, send its goal to the farthest leaf and wait until the
        robot drove ``MIN_DRIVEN_M``; the path's first point."""
        self.probe.publish(topics.SEARCH_REQUEST, _request(episode_id))
        self.snapshot(episode_id)
        start = self.house.graph.node(START_ROOM).stand_point
        self.goal(episode_id, max(self.leaves, key=lambda n: math.dist(self.house.graph.node(n).stand_point, start)))
        assert self.probe.spin_until(self.probe.paths, REPLY_TIMEOUT_S), self.group.logs()
        first = self.probe.paths()[0][0]

        def driven() -> bool:
            poses = self.probe.raw[topics.ROBOT_POSE.name]
            return bool(poses) and math.dist((poses[-1].pose.position.x, poses[-1].pose.position.y), first) > MIN_DRIVEN_M

        assert self.probe.spin_until(driven, REPLY_TIMEOUT_S), "the robot did not drive far enough to test"
        return first

    def stop_point(self, episode_id: str, why: str) -> tuple[float, float]:
        pattern = re.compile(STOP_RE.format(episode=re.escape(episode_id), why=why))
        found = self.probe.spin_until(lambda: pattern.search(self.executor.output()), REPLY_TIMEOUT_S)
        assert found, self.executor.output()
        return float(found.group(1)), float(found.group(2))

    def first_point_of_next_drive(self, episode_id: str) -> tuple[float, float]:
        drives = len(self.probe.paths())
        self.snapshot(episode_id)
        self.goal(episode_id, self.leaves[0])
        assert self.probe.spin_until(lambda: len(self.probe.paths()) > drives, REPLY_TIMEOUT_S), self.group.logs()
        return self.probe.paths()[drives][0]

    def close(self) -> None:
        self.probe.close()


@pytest.mark.ros
def test_back_to_back_preemptions_start_the_next_drive_at_the_stop_point(group: ProcessGroup) -> None:
    """A drives; B (no start room) preempts it mid-drive; C (no start room) preempts B before B drove
    at all: C's first drive starts where A's drive stopped, not at the start room B started from."""
    run = PlannerProbe(group, "probe_back_to_back_stop")
    try:
        run.wait_ready()
        first = run.drive_far("b2b-stop-a")
        run.probe.publish(topics.SEARCH_REQUEST, _request("b2b-stop-b", start_room=None))
        stopped = run.stop_point("b2b-stop-a", r"preempted by b2b-stop-b")
        run.snapshot("b2b-stop-b")  # the sim started B; no goal of B ever comes
        run.second_client.publish(string_msg(_request("b2b-stop-c", start_room=None)))
        start = run.first_point_of_next_drive("b2b-stop-c")
        assert math.dist(start, stopped) < STOP_TOLERANCE_M, (start, stopped)
        assert math.dist(stopped, first) > MIN_DRIVEN_M - STOP_TOLERANCE_M  # the test tells the two apart
    finally:
        run.close()


@pytest.mark.ros
def test_after_a_cancel_the_next_drive_starts_at_the_stop_point(group: ProcessGroup) -> None:
    run = PlannerProbe(group, "probe_cancel_stop")
    try:
        run.wait_ready()
        first = run.drive_far("cancel-stop-a")
        run.probe.publish(topics.CANCEL_REQUEST, messages.CancelRequest(episode_id="cancel-stop-a", requester="test"))
        stopped = run.stop_point("cancel-stop-a", "cancelled by test")
        run.probe.publish(topics.SEARCH_REQUEST, _request("cancel-stop-d", start_room=None))
        start = run.first_point_of_next_drive("cancel-stop-d")
        assert math.dist(start, stopped) < STOP_TOLERANCE_M, (start, stopped)
        assert math.dist(stopped, first) > MIN_DRIVEN_M - STOP_TOLERANCE_M
    finally:
        run.close()
