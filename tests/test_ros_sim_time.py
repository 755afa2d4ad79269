"""Simulated time: with ``use_sim_time:=true`` the nodes drive, wait and stamp on ``/clock``.

The test process publishes ``/clock`` starting at ``CLOCK_START_S`` and running ``CLOCK_RATE`` times
faster than the wall clock. One episode must then (a) stamp poses and paths in sim time, and (b) take
``length / speed_mps`` *sim* seconds per drive: driving on the wall clock would take ``CLOCK_RATE``
times longer in sim time, so the check does not depend on how loaded the machine is.
"""

from __future__ import annotations

import time

import pytest

from ros_harness import Probe, ProcessGroup, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
START_ROOM = "living_room0"
#: Sim time at the first /clock message (s): far from the wall clock's epoch seconds.
CLOCK_START_S = 1000.0
#: Sim seconds per wall second.
CLOCK_RATE = 5.0
#: Robot speed (m/s, sim time).
SPEED_MPS = 2.0
#: Sim seconds a drive may overrun length / speed: timer ticks (0.05 s) and clock steps of a loaded machine.
DRIVE_SLACK_S = 1.5
#: Wall-clock bounds of start-up and of the episode (s).
STARTUP_TIMEOUT_S = 60.0
EPISODE_TIMEOUT_S = 120.0
#: Wall seconds between /clock messages.
CLOCK_STEP_S = 0.02
NS_PER_S = 1_000_000_000


def stamp_s(msg: object) -> float:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return stamp.sec + stamp.nanosec / NS_PER_S


@pytest.mark.ros
def test_episode_on_sim_time_drives_and_stamps_on_the_clock(group: ProcessGroup) -> None:
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    probe = Probe("probe_sim_time")
    clock_pub = probe.node.create_publisher(Clock, "/clock", QoSProfile(depth=1))
    wall_start = time.monotonic()

    def tick() -> float:
        now = CLOCK_START_S + CLOCK_RATE * (time.monotonic() - wall_start)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(now), int((now % 1) * NS_PER_S)
        clock_pub.publish(msg)
        return now

    def spin_until(predicate: object, timeout_s: float) -> object:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            tick()
            value = predicate()  # type: ignore[operator]
            if value:
                return value
            probe.executor.spin_once(timeout_sec=CLOCK_STEP_S)
        return None

    try:
        group.start_suite(params={topics.SIM_NODE: {"house_seed": HOUSE_SEED, "use_sim_time": True},
                                  topics.PLANNER_NODE: {"use_sim_time": True},
                                  topics.EXECUTOR_NODE: {"speed_mps": SPEED_MPS, "use_sim_time": True}})
        publisher = probe.publisher(topics.SEARCH_REQUEST)
        assert spin_until(lambda: publisher.get_subscription_count() >= 3, STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(episode_id="sim-time", target=TARGET, method=Method.PROPHEC_DOMAIN,
                                         scenario=Scenario.PARTIALLY_OBSERVED, start_room=START_ROOM,
                                         planner=PlannerConfig(seed=3))
        probe.publish(topics.SEARCH_REQUEST, request)
        status = spin_until(lambda: probe.terminal_status("sim-time"), EPISODE_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.FOUND, group.logs()
        now = tick()
        spin_until(lambda: len(probe.raw[topics.PATH.name]) >= status.decisions, STARTUP_TIMEOUT_S)
        observations = distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, "sim-time"))
        paths = probe.raw[topics.PATH.name]
        poses = probe.raw[topics.ROBOT_POSE.name]
        assert paths and poses
        assert CLOCK_START_S <= status.stamp_s <= now  # the planner's status stamp is sim time
        for msg in (*paths, *poses):
            assert CLOCK_START_S <= stamp_s(msg) <= now, "a stamp is not sim time"
        # Each drive lasts length / speed in sim time: from its path's stamp to the pose at its end.
        reached = [o for o in observations.values() if o.reached and o.path_length_m > 0]
        assert reached, "no drive to measure"
        checked = 0
        for path in paths:
            start = stamp_s(path)
            end_pose = path.poses[-1].pose.position
            arrivals = [stamp_s(p) for p in poses if stamp_s(p) >= start
                        and (p.pose.position.x, p.pose.position.y) == (end_pose.x, end_pose.y)]
            length = next((o.path_length_m for o in reached if abs(o.path_length_m - _length(path)) < 1e-3), None)
            if not arrivals or length is None:
                continue
            duration = min(arrivals) - start
            expected = length / SPEED_MPS
            if expected * (CLOCK_RATE - 1.0) <= 2 * DRIVE_SLACK_S:
                continue  # too short to tell sim from wall time apart
            assert expected - 1e-6 <= duration <= expected + DRIVE_SLACK_S, (duration, expected)
            checked += 1
        assert checked >= 1
    finally:
        probe.close()


def _length(path: object) -> float:
    points = [(p.pose.position.x, p.pose.position.y) for p in path.poses]  # type: ignore[attr-defined]
    return sum(((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5 for a, b in zip(points, points[1:]))
