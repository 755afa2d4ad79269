"""Multi-floor buildings through the three nodes over real DDS: the sim publishes one map
per floor with its MapInfo, the executor routes across floors, the planner picks the office link
model, and the node episode equals the pure-Python runner's (same leaves, same distances)."""

from __future__ import annotations

import math

import pytest

from ros_harness import EXECUTOR, Probe, ProcessGroup, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

#: Start-up and discovery of three nodes on a loaded 2-core machine (s).
STARTUP_TIMEOUT_S = 60.0
#: One short building episode (s): generation, every decision and every route.
EPISODE_TIMEOUT_S = 90.0
#: Distances of the nodes and the runner agree to this (m): same routes, same sums.
DISTANCE_TOLERANCE_M = 1e-6
REQUEST_SEED = 0

#: (preset, building seed, start room, target, method): each a complete episode to FOUND whose target
#: lies on another floor than the start (found with the runner; see docs/buildings.md).
EPISODES = {
    "office36": ("office36", 0, "lift_lobby0", "plant", Method.GREEDY_DOMAIN),  # 9 decisions, found on floor1
    "office200": ("office200", 0, "lift_lobby0", "paper_cup", Method.PROPHEC_DOMAIN),  # 4, found on floor1
}


def _runner(preset: str, seed: int, request: messages.SearchRequest):  # noqa: ANN202 (an EpisodeResult)
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.building_generator import generate_preset, link_model_for

    house = generate_preset(preset, seed)
    assert request.start_room is not None
    problem = Problem(request.start_room, request.target, request.scenario)
    return house, run_episode(house, problem, request.method, request.planner, link_model_for(house))


@pytest.mark.ros
@pytest.mark.parametrize("name", sorted(EPISODES))
def test_a_building_episode_through_the_nodes_equals_the_runner(group: ProcessGroup, name: str) -> None:
    preset, seed, start_room, target, method = EPISODES[name]
    probe = Probe("probe_building")
    try:
        group.start_suite(params={topics.SIM_NODE: {"building": preset, "building_seed": seed},
                                  topics.EXECUTOR_NODE: {"speed_mps": 0.0}})
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(
            episode_id=f"building-{name}", target=target, method=method, scenario=Scenario.PARTIALLY_OBSERVED,
            start_room=start_room, planner=PlannerConfig(seed=REQUEST_SEED),
        )
        probe.publish(topics.SEARCH_REQUEST, request)
        status = probe.wait_for_episode(request.episode_id, EPISODE_TIMEOUT_S)
        assert status is not None, group.logs()
        house, expected = _runner(preset, seed, request)
        assert expected.outcome is EpisodeState.FOUND
        assert status.state is EpisodeState.FOUND, status.summary()
        goals = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, request.episode_id))
        observations = distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, request.episode_id))
        assert [goals[i].node_id for i in sorted(goals)] == list(expected.leaves_visited)
        # every floor's plan and the stairs/lifts: the node's maps have the runner's digest
        assert [goals[i].map_digest for i in sorted(goals)] == [s.decision["map_digest"] for s in expected.steps]
        assert expected.steps[0].decision["map_digest"] is not None
        assert sorted(observations) == [s.index for s in expected.steps]
        for step in expected.steps:
            got = observations[step.index]
            assert got.reached is step.reached
            if step.reached:
                assert math.isclose(got.path_length_m, step.astar_m, rel_tol=0.0, abs_tol=DISTANCE_TOLERANCE_M), (
                    step.index, got.path_length_m, step.astar_m)
        floors = {house.graph.floor_of(step.leaf) for step in expected.steps}
        assert house.graph.floor_of(expected.steps[-1].leaf) != house.graph.floor_of(start_room)
        assert len(floors) > 1
        # One MapInfo per floor, bottom to top, naming its index of the floor count.
        infos = probe.of(topics.MAP_INFO, messages.MapInfo)
        announced = sorted({(i.floor.index, i.floor.floor_id, i.floor.count) for i in infos if i.floor is not None})
        assert announced == [(k, f, len(house.floors())) for k, f in enumerate(house.floors())]
        assert probe.of(topics.ERRORS, messages.ErrorReport) == []
    finally:
        probe.close()


#: The demo's own limit is 120 s; the subprocess gets a little more.
DEMO_TIMEOUT_S = 180
#: Timing fields of a record (they differ between any two runs).
TIMING_KEYS = {"planning_times_s", "planning_time_s", "wall_time_s"}


def _without_timings(value: object) -> object:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


@pytest.mark.ros
def test_the_demo_runs_a_building_through_the_nodes_and_its_bag_verifies(tmp_path) -> None:
    """``prophec_demo --building office36 --record``: the three nodes (transport ros2), a record equal
    to ``prophec_episode``'s for the same building, and ``prophec_bag verify`` re-decides every
    recorded decision with the same link-model rule (the office model)."""
    import json
    import subprocess
    import sys

    args = ["--building", "office36", "--method", "greedy_domain", "--target", "tea", "--start-room", "lift_lobby0"]
    out, bag, episode_json = tmp_path / "demo", tmp_path / "bag", tmp_path / "episode.json"
    demo = subprocess.run([sys.executable, "-m", "prophec_sim.nodes.demo", *args, "--out-dir", str(out),
                           "--record", str(bag)], capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    record = json.loads((out / "result.json").read_text())
    assert record["transport"] == "ros2" and record["floors"] == ["floor0", "floor1", "floor2"]
    assert set(record["node_exit_codes"].values()) == {0}
    reference = subprocess.run([sys.executable, "-m", "prophec_sim.episode.cli", *args, "--out-json",
                                str(episode_json)], capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert reference.returncode == 0, reference.stderr
    episode = json.loads(episode_json.read_text())
    assert record["outcome"] == episode["outcome"] == "found"
    assert [s["leaf"] for s in record["steps"]] == [s["leaf"] for s in episode["steps"]]
    for mine, theirs in zip(record["steps"], episode["steps"]):
        assert math.isclose(mine["astar_m"], theirs["astar_m"], rel_tol=0.0, abs_tol=DISTANCE_TOLERANCE_M)
    assert _without_timings({k: record[k] for k in episode if k != "steps"}) == _without_timings(
        {k: v for k, v in episode.items() if k != "steps"})
    verified = subprocess.run([sys.executable, "-m", "prophec_sim.bags.cli", "verify", str(bag)],
                              capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert verified.returncode == 0, verified.stdout + verified.stderr
    # An explicit model wins over the rule: the household data-set model re-decides differently.
    from prophec_msgs_py.statistics import dataset_link_model_path

    other = subprocess.run([sys.executable, "-m", "prophec_sim.bags.cli", "verify", str(bag), "--link-model",
                            str(dataset_link_model_path())], capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert other.returncode == 1, other.stdout + other.stderr


#: The executor's goal wait in the missing-floor test (s): short, so the drop report comes soon.
GOAL_WAIT_S = 3.0
#: Bound on a report or an arrival in the missing-floor test (s).
REPLY_TIMEOUT_S = 30.0


@pytest.mark.ros
def test_the_executor_waits_for_every_floor_reports_a_missing_one_and_then_drives(group: ProcessGroup) -> None:
    """A probe plays the sim of office36 but announces only two of its three floors: the goal (on
    another floor) is dropped after ``goal_wait_s`` with a report naming the missing floor, the
    executor stays up, and once the third floor is announced the same goal is driven with the
    runner's route cost."""
    from dataclasses import replace

    from prophec_msgs_py.floor_maps import map_floors
    from prophec_msgs_py.ros.adapter import grid_to_msg, map_info_of
    from prophec_sim.world.building_generator import generate_preset
    from prophec_sim.world.building_navigation import plan_route
    from prophec_sim.world.household import World

    house = generate_preset("office36", 0)
    start, instance, episode_id = "lift_lobby0", f"{house.id}@probe-1", "missing-floor"
    world = World(house, Scenario.PARTIALLY_OBSERVED, start, "plant")
    leaf = next(n for n in world.observed.candidate_leaves() if house.graph.floor_of(n) != "floor0")
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0, "goal_wait_s": GOAL_WAIT_S})
    probe = Probe("probe_floor_sim")
    try:
        assert probe.wait_for_subscribers(topics.LEAF_GOAL, 1, STARTUP_TIMEOUT_S), group.logs()

        def announce(floor: messages.MapFloor) -> None:
            grid_msg = grid_to_msg(house.floor_grids[floor.floor_id])
            probe.publish(topics.MAP_INFO, replace(map_info_of(grid_msg, instance, house.id), floor=floor))
            probe.publisher(topics.floor_map_topic(floor.floor_id)).publish(grid_msg)
            if floor.index == 0:
                probe.publisher(topics.MAP).publish(grid_msg)

        floors = map_floors(house)
        for floor in floors[:2]:
            announce(floor)
        probe.publish(topics.SEARCH_REQUEST, messages.SearchRequest(
            episode_id=episode_id, target="plant", method=Method.GREEDY_DOMAIN, scenario=Scenario.PARTIALLY_OBSERVED,
            start_room=start, planner=PlannerConfig(seed=REQUEST_SEED)))
        probe.publish(topics.SCENE_GRAPH, messages.snapshot_of(world.observed, 0, house.id, episode_id=episode_id,
                                                               sim_instance=instance))
        goal = messages.LeafGoal(episode_id=episode_id, decision_index=0, node_id=leaf,
                                 position=house.graph.node(leaf).stand_point, method=Method.GREEDY_DOMAIN, belief={})
        probe.publish(topics.LEAF_GOAL, goal)

        def reported() -> list[str]:
            return [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)
                    if "dropped" in r.reason and "floor indices [2] of 3 not announced" in r.reason]

        assert probe.spin_until(reported, REPLY_TIMEOUT_S), (
            [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
        assert probe.of(topics.ARRIVAL, messages.Arrival, episode_id) == []
        announce(floors[2])
        probe.spin_for(1.0)  # the new floor's subscription matches the probe's latched grid
        probe.publish(topics.LEAF_GOAL, goal)
        arrivals = probe.spin_until(lambda: probe.of(topics.ARRIVAL, messages.Arrival, episode_id), REPLY_TIMEOUT_S)
        assert arrivals, group.logs()
        expected = plan_route(house, start, leaf)
        assert arrivals[0].reached and expected.transitions  # a route that changes floors
        assert math.isclose(arrivals[0].path_length_m, expected.cost_m, rel_tol=0.0, abs_tol=DISTANCE_TOLERANCE_M)
        assert all(n.running for n in group.nodes)
    finally:
        probe.close()


def test_node_benchmark_reads_the_peak_rss_of_a_live_process_and_none_of_a_gone_one() -> None:
    import os
    import resource
    import subprocess

    from prophec_sim.nodes.node_benchmark import peak_rss_bytes

    own = peak_rss_bytes(os.getpid())
    by_kernel = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    assert own is not None and math.isclose(own, by_kernel, rel_tol=0.1), (own, by_kernel)
    child = subprocess.Popen(["true"])  # a process that ends at once
    child.wait()
    assert peak_rss_bytes(child.pid) is None


@pytest.mark.ros
def test_an_explicit_link_model_file_wins_over_the_office_rule(group: ProcessGroup) -> None:
    """The planner node with ``link_model_file`` set decides with that model on an office: its goals
    are the runner's with the same model, which differ from the office model's."""
    from prophec_msgs_py.link_model import LinkModel
    from prophec_msgs_py.statistics import dataset_link_model_path
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.building_generator import generate_preset, link_model_for

    preset, seed, start_room, target, method = EPISODES["office36"]
    model_file = dataset_link_model_path()
    group.start_suite(params={topics.SIM_NODE: {"building": preset, "building_seed": seed},
                              topics.PLANNER_NODE: {"link_model_file": str(model_file)},
                              topics.EXECUTOR_NODE: {"speed_mps": 0.0}})
    probe = Probe("probe_link_model")
    try:
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(
            episode_id="building-explicit-model", target=target, method=method, scenario=Scenario.PARTIALLY_OBSERVED,
            start_room=start_room, planner=PlannerConfig(seed=REQUEST_SEED, max_decisions=5),
        )
        probe.publish(topics.SEARCH_REQUEST, request)
        status = probe.wait_for_episode(request.episode_id, EPISODE_TIMEOUT_S)
        assert status is not None, group.logs()
        house = generate_preset(preset, seed)
        problem = Problem(start_room, target, request.scenario)
        explicit = run_episode(house, problem, method, request.planner, LinkModel.load(model_file))
        office = run_episode(house, problem, method, request.planner, link_model_for(house))
        goals = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, request.episode_id))
        assert [goals[i].node_id for i in sorted(goals)] == list(explicit.leaves_visited)
        assert list(explicit.leaves_visited) != list(office.leaves_visited)
    finally:
        probe.close()
