"""The planner node's experience store over real DDS: an experience method decides as the episode
runner does with the same store contents, the node records the episode as the runner records it,
and it closes the store cleanly when stopped.

The store is seeded by the runner (three searches in the generated house the sim serves, one of them
for the target, so the memory of this home and the counts both matter), then copied: the nodes run
the episode on one copy, the runner on the other, at the episode clock the node stamped in its copy.
"""

from __future__ import annotations

import shutil
import signal
import time
from pathlib import Path

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
METHOD = Method.PROPHEC_PLUS_EXP_UNIFORM  # a learning prior without a language model to load
START_ROOM = "living_room0"
#: Runner searches that seed the store: (target, start room, hours before the node's episode).
SEEDING = (("book", "bedroom0", 30.0), ("magazine", "living_room0", 20.0), ("shampoo", "basement0", 10.0))
HOUR_S = 3600.0
#: Node start-up + discovery, and one episode over DDS, bounds (s); they fire only when broken.
STARTUP_TIMEOUT_S = 60.0
EPISODE_TIMEOUT_S = 120.0


def _house():  # noqa: ANN202 (a House)
    from prophec_sim.world.generator import generate_house

    return generate_house(HOUSE_SEED)


def _seed_store(path: Path) -> None:
    from prophec_planner.experience.sqlite_store import open_store
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    house = _house()
    now = time.time()
    with open_store(path) as store:
        for i, (target, start, hours) in enumerate(SEEDING):
            run_episode(house, Problem(start, target, Scenario.FULLY_KNOWN), Method.GREEDY_DOMAIN,
                        PlannerConfig(seed=i), experience=store, now_s=now - hours * HOUR_S, episode_id=f"seed-{i}")


def _episode_rows(path: Path, episode_id: str) -> tuple[float, set[tuple], set[tuple]]:
    """(began_s, checks, rooms) of one episode of the store at ``path`` (times left out)."""
    from prophec_planner.experience.sqlite_store import open_store

    with open_store(path, read_only=True) as store:
        rows = store.export()
    (episode,) = [e for e in rows["episodes"] if e["episode_id"] == episode_id]
    assert episode["finished_s"] is not None and episode["outcome"] == "found", episode
    objects: dict[int, set[tuple[str, str]]] = {}
    for o in rows["check_objects"]:
        objects.setdefault(o["check_seq"], set()).add((o["object_class"], o["instance_id"]))
    checks = {(c["container_id"], c["room_class"], c["furniture_class"], frozenset(objects.get(c["seq"], ())))
              for c in rows["checks"] if c["episode_seq"] == episode["seq"]}
    furniture: dict[int, set[tuple[str, int]]] = {}
    for f in rows["room_furniture"]:
        furniture.setdefault(f["room_seq"], set()).add((f["furniture_class"], f["pieces"]))
    rooms = {(r["room_id"], r["room_class"], frozenset(furniture.get(r["seq"], ())))
             for r in rows["rooms"] if r["episode_seq"] == episode["seq"]}
    return float(episode["began_s"]), checks, rooms


def _finished(path: Path) -> int:
    from prophec_planner.experience.sqlite_store import open_store

    with open_store(path, read_only=True) as store:
        return store.info().finished_episodes


@pytest.mark.ros
def test_an_experience_method_through_the_nodes_decides_and_records_as_the_runner(harness, tmp_path: Path) -> None:
    from prophec_planner.experience.sqlite_store import open_store
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    group, probe = harness
    runner_copy, node_copy = tmp_path / "runner.sqlite", tmp_path / "node.sqlite"
    _seed_store(runner_copy)
    shutil.copyfile(runner_copy, node_copy)  # closed: the WAL is checkpointed into the file
    seeded = _finished(node_copy)
    assert seeded == len(SEEDING)
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
    planner = group.start(PLANNER, "planner", params={"experience_store": str(node_copy), "preload_priors": ""})
    assert probe.wait_for_suite(3, STARTUP_TIMEOUT_S), group.logs()
    config = PlannerConfig(seed=3)
    request = messages.SearchRequest(episode_id="exp-1", target=TARGET, method=METHOD,
                                     scenario=Scenario.PARTIALLY_OBSERVED, start_room=START_ROOM, planner=config)
    probe.publish(topics.SEARCH_REQUEST, request)
    status = probe.wait_for_episode("exp-1", EPISODE_TIMEOUT_S)
    assert status is not None, group.logs()
    # The node finishes the episode's record once the graph holds its last reveal: wait for that event.
    assert probe.spin_until(lambda: _finished(node_copy) == seeded + 1, EPISODE_TIMEOUT_S), group.logs()
    began_s, node_checks, node_rooms = _episode_rows(node_copy, "exp-1")

    house = _house()
    problem = Problem(START_ROOM, TARGET, Scenario.PARTIALLY_OBSERVED)
    with open_store(runner_copy) as store:
        result = run_episode(house, problem, METHOD, config, experience=store, now_s=began_s, episode_id="exp-1")
    zero_shot = run_episode(house, problem, METHOD, config)  # no store: what nothing learnt decides
    goals = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "exp-1"))
    assert [goals[i].node_id for i in sorted(goals)] == list(result.leaves_visited), group.logs()
    for step in result.steps:
        assert goals[step.index].belief == pytest.approx(step.decision["belief"])
    assert status.state is result.outcome and status.decisions == result.leaf_steps, status.summary()
    # The experience mattered: with nothing learnt the first decision's belief is another one.
    assert zero_shot.steps[0].decision["belief"] != pytest.approx(result.steps[0].decision["belief"])
    # The node recorded what the runner recorded (every checked container, every entered room).
    _, runner_checks, runner_rooms = _episode_rows(runner_copy, "exp-1")
    assert node_checks == runner_checks and node_rooms == runner_rooms
    assert len(node_checks) >= result.leaf_steps
    # Stopped, the planner closes the store: it opens for writing in this process.
    assert planner.stop(signal.SIGINT) == 0, planner.output()[-2000:]
    with open_store(node_copy) as store:
        assert store.info().finished_episodes == seeded + 1
