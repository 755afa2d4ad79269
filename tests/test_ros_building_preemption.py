"""A preempted building drive continues from where it stopped, over real DDS: a probe
plays the sim of office36 (every floor announced), the executor drives a goal up to another floor,
a new request without a start room preempts it on the last leg, and the new episode's first drive
starts at the stop point on that floor (``building_navigation.plan_route_from``), not at the start
room."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import pytest

from ros_harness import EXECUTOR, Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

START_ROOM, TARGET = "lift_lobby0", "plant"
#: Node start-up and discovery on a loaded 2-core machine (s).
STARTUP_TIMEOUT_S = 60.0
#: Bound on an acknowledgement, an arrival or a log line (s).
REPLY_TIMEOUT_S = 30.0
#: How long the first drive would take to the end (s): the speed follows from its cost, so the robot is
#: on its last leg for several seconds, whatever the route.
FIRST_DRIVE_S = 20.0
#: Share of the last leg driven when the new request goes out: its middle.
PREEMPT_AT_SHARE = 0.5
#: Distances of the executor and the route planner agree to this (m): same routes, same sums.
DISTANCE_TOLERANCE_M = 1e-6
#: The stop point and the start room differ by more than this along the new route (m), or the test
#: could not tell them apart.
MIN_DIFFERENCE_M = 1.0
#: How close the new path's first point lies to the logged stop point (m): A* snaps it to its cell.
START_TOLERANCE_M = 0.3
STOP_RE = re.compile(r"stopping at \((-?[\d.]+), (-?[\d.]+)\) on (\w+) during decision 0")


@pytest.mark.ros
def test_a_preempted_building_drive_continues_from_its_stop_point(group: ProcessGroup) -> None:
    from prophec_msgs_py.floor_maps import map_floors
    from prophec_msgs_py.ros.adapter import grid_to_msg, map_info_of
    from prophec_sim.world.building_generator import generate_preset
    from prophec_sim.world.building_navigation import plan_route, plan_route_from
    from prophec_sim.world.household import World

    house = generate_preset("office36", 0)
    instance = f"{house.id}@probe-1"
    world = World(house, Scenario.FULLY_KNOWN, START_ROOM, TARGET)  # every container a goal
    upstairs = [n for n in world.observed.candidate_leaves() if house.graph.floor_of(n) != "floor0"]
    routes = {n: plan_route(house, START_ROOM, n) for n in upstairs}
    # The first goal: the one whose last leg (upstairs) is longest, so the stop lies well inside a floor.
    first = max(routes, key=lambda n: routes[n].legs[-1].path.length_m)
    route = routes[first]
    assert route.ok and route.transitions and len(route.legs) > 1
    speed = route.cost_m / FIRST_DRIVE_S
    last_leg_from = route.cost_m - route.legs[-1].path.length_m
    preempt_after_s = (last_leg_from + PREEMPT_AT_SHARE * route.legs[-1].path.length_m) / speed
    executor = group.start(EXECUTOR, "executor", params={"speed_mps": speed})
    probe = Probe("probe_building_preempt")
    try:
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), group.logs()
        for floor in map_floors(house):
            grid_msg = grid_to_msg(house.floor_grids[floor.floor_id])
            probe.publish(topics.MAP_INFO, replace(map_info_of(grid_msg, instance, house.id), floor=floor))
            probe.publisher(topics.floor_map_topic(floor.floor_id)).publish(grid_msg)
            if floor.index == 0:
                probe.publisher(topics.MAP).publish(grid_msg)

        def start_episode(episode_id: str, start_room: str | None, leaf: str) -> None:
            probe.publish(topics.SEARCH_REQUEST, messages.SearchRequest(
                episode_id=episode_id, target=TARGET, method=Method.GREEDY_DOMAIN,
                scenario=Scenario.FULLY_KNOWN, start_room=start_room, planner=PlannerConfig(seed=0)))
            probe.publish(topics.SCENE_GRAPH, messages.snapshot_of(world.observed, 0, house.id, episode_id=episode_id,
                                                                   sim_instance=instance))
            probe.publish(topics.LEAF_GOAL, messages.LeafGoal(
                episode_id=episode_id, decision_index=0, node_id=leaf, position=house.graph.node(leaf).stand_point,
                method=Method.GREEDY_DOMAIN, belief={}))

        def acked(episode_id: str) -> list[messages.GoalAck]:
            return probe.of(topics.GOAL_ACK, messages.GoalAck, episode_id)

        start_episode("drive-a", START_ROOM, first)
        assert probe.spin_until(lambda: acked("drive-a"), REPLY_TIMEOUT_S), group.logs()
        assert math.isclose(acked("drive-a")[0].path_length_m, route.cost_m, abs_tol=DISTANCE_TOLERANCE_M)
        probe.spin_for(preempt_after_s)
        assert not probe.of(topics.ARRIVAL, messages.Arrival, "drive-a"), "the first drive ended before the preemption"
        # The second goal: another upstairs leaf, on the floor where the robot is now.
        second = next(n for n in upstairs if n != first and house.graph.floor_of(n) == route.legs[-1].floor)
        start_episode("drive-b", None, second)
        stop = probe.spin_until(lambda: STOP_RE.search(executor.output()), REPLY_TIMEOUT_S)
        assert stop, executor.output()
        floor, point = stop.group(3), (float(stop.group(1)), float(stop.group(2)))
        assert floor == route.legs[-1].floor, (floor, route.legs[-1].floor)  # stopped on the last leg's floor
        arrivals = probe.spin_until(lambda: probe.of(topics.ARRIVAL, messages.Arrival, "drive-b"), REPLY_TIMEOUT_S)
        assert arrivals and arrivals[0].reached, group.logs()
        expected = plan_route_from(house, (floor, point), second)
        from_start_room = plan_route(house, START_ROOM, second)
        assert math.isclose(arrivals[0].path_length_m, expected.cost_m, rel_tol=0.0, abs_tol=DISTANCE_TOLERANCE_M)
        assert abs(from_start_room.cost_m - expected.cost_m) > MIN_DIFFERENCE_M, "the test cannot tell the starts apart"
        assert not expected.transitions  # it stays on the floor the robot is on
        new_path = probe.paths()[-1]
        assert math.dist(new_path[0], point) < START_TOLERANCE_M, (new_path[0], point)
        assert probe.of(topics.ERRORS, messages.ErrorReport) == []
    finally:
        probe.close()


def _reference_stop(route, travelled: float) -> tuple[str, tuple[float, float]]:  # noqa: ANN001
    """The slow readable twin of ``executor_drive.stop_point``: walk the legs and rides in order."""
    left = travelled
    gaps = [t.cost_m for t in route.transitions]  # office36's routes take one ride between two legs
    for k, leg in enumerate(route.legs):
        points = leg.path.points
        for a, b in zip(points, points[1:]):
            step = math.dist(a, b)
            if left <= step:
                share = left / step if step > 0 else 1.0
                return leg.floor, (a[0] + share * (b[0] - a[0]), a[1] + share * (b[1] - a[1]))
            left -= step
        if k < len(gaps):
            if left < gaps[k]:
                return leg.floor, points[-1]  # on the ride: still at its start
            left -= gaps[k]
    return route.legs[-1].floor, route.legs[-1].path.points[-1]


def test_a_stop_is_on_a_floor_and_a_stop_during_a_ride_is_at_its_start() -> None:
    from prophec_sim.nodes.executor_drive import drive_of_route, stop_point
    from prophec_sim.world.building_generator import generate_preset
    from prophec_sim.world.building_navigation import plan_route

    house = generate_preset("office36", 0)
    goal_node = "corridor3"  # floor1: a short drive to the lift, the ride, a drive on floor1
    route = plan_route(house, "corridor1", goal_node)
    assert route.ok and len(route.transitions) == 1 and all(len(leg.path.points) > 1 for leg in route.legs)
    goal = messages.LeafGoal(episode_id="e", decision_index=0, node_id=goal_node,
                             position=house.graph.node(goal_node).stand_point, method=Method.GREEDY_DOMAIN, belief={})
    drive = drive_of_route(goal, route, 0.0)
    first_leg = route.legs[0].path.length_m
    ride = route.transitions[0].cost_m
    samples = [k * route.cost_m / 40 for k in range(41)] + [first_leg + ride / 2, first_leg + ride - 1e-9]
    floors = set()
    for travelled in samples:
        floor, point = stop_point(drive, travelled)
        want_floor, want_point = _reference_stop(route, travelled)
        assert floor == want_floor and math.dist(point, want_point) < 1e-6, (travelled, floor, point, want_point)
        floors.add(floor)
    assert stop_point(drive, first_leg + ride / 2) == (route.legs[0].floor, route.legs[0].path.points[-1])
    assert floors == {route.legs[0].floor, route.legs[-1].floor}
