"""Defences that hold without message signing, attacked over real DDS.

Anyone on the domain may publish on any topic, so each test injects what an attacker copied from the
latched topics, with the real sim's identity, while an episode of the real suite runs:
- a MapInfo of the real sim instance with the digest of a forged grid (a wall through the house);
- a scene-graph snapshot of the episode with seq + 1000;
- an Observation that the goal's leaf holds the target where it does not, and an Arrival for a
  decision no goal was sent for;
- an Arrival for the next decision at another unexplored container than its goal's;
- a request from a client whose clock is a year ahead (libfaketime), or 10 s behind;
- a finished request still latched when every node restarts (with an episode record file).
Each must be reported on /prophec/errors, and the episode must end exactly as the episode runner
says on the true world (found at fridge0 after 3 decisions): an outcome the attack would change.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from attack_scenario import (EXECUTOR, HOUSE_SEED, PLANNER, SIM, forged_wall_grid, honest_leaves, honest_outcome,
                             search_request, start_suite)
from ros_harness import Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import grid_to_msg, map_info_of
from prophec_msgs_py.search import EpisodeState

#: Driving speed (m/s): slow enough that the attack lands while the episode runs.
SPEED_MPS = 1.0
#: How far ahead the forged snapshot's seq is (versions).
FORGED_SEQ_JUMP = 1000
#: Decision index of the forged arrival: far beyond any goal of the episode.
FORGED_ARRIVAL_INDEX = 50
#: Leading hex digits of a digest a report names.
DIGEST_PREFIX = 12
STARTUP_TIMEOUT_S = 30.0
#: Bound on one episode at SPEED_MPS, attack included (s).
EPISODE_TIMEOUT_S = 120.0
#: Bound on the report of an attack (s).
REPORT_TIMEOUT_S = 15.0


def _start(group: ProcessGroup, probe: Probe, speed_mps: float = SPEED_MPS) -> messages.MapInfo:
    """The suite, and the real sim's MapInfo (what an attacker copies)."""
    start_suite(group, probe, speed_mps, STARTUP_TIMEOUT_S)
    infos = probe.spin_until(lambda: probe.of(topics.MAP_INFO, messages.MapInfo), STARTUP_TIMEOUT_S)
    assert infos, group.logs()
    return infos[0]


def _request(probe: Probe, episode_id: str) -> None:
    probe.publish(topics.SEARCH_REQUEST, search_request(episode_id))


def _assert_honest(probe: Probe, group: ProcessGroup, episode_id: str) -> None:
    status = probe.wait_for_episode(episode_id, EPISODE_TIMEOUT_S)
    assert status is not None, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    expected = honest_outcome()
    assert expected[0] is EpisodeState.FOUND and expected[2] > 1  # the attacks change this: a test that can fail
    assert (status.state, status.found_at, status.decisions) == expected, (status.summary(), group.logs())
    terminal = [s for s in probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, episode_id) if s.state.terminal]
    assert len({(s.state, s.reason) for s in terminal}) == 1, [s.summary() for s in terminal]


def _reports(probe: Probe, node: str, *words: str) -> list[str]:
    return [r.reason for r in probe.reports_of(node) if all(w in r.reason for w in words)]


def _first(probe: Probe, topic: topics.TopicSpec, kind: type, episode_id: str, group: ProcessGroup) -> object:
    found = probe.spin_until(lambda: probe.of(topic, kind, episode_id), STARTUP_TIMEOUT_S)
    assert found, group.logs()
    return found[0]


def _under_way(group: ProcessGroup, probe: Probe, episode_id: str, topic: topics.TopicSpec,
               kind: type) -> tuple[Any, messages.SceneGraphUpdate]:
    """The suite started and ``episode_id`` requested: its first ``kind`` message on ``topic`` (the
    episode is under way) and its scene-graph snapshot (what an attacker copies)."""
    _start(group, probe)
    _request(probe, episode_id)
    first = _first(probe, topic, kind, episode_id, group)
    snapshot = next(u for u in probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, episode_id)
                    if u.kind is messages.UpdateKind.SNAPSHOT)
    return first, snapshot


@pytest.mark.ros
def test_a_map_info_copying_the_sim_instance_cannot_replace_the_map_within_an_episode(harness) -> None:
    group, probe = harness
    real = _start(group, probe)
    _request(probe, "forged-info-1")
    _first(probe, topics.GOAL_ACK, messages.GoalAck, "forged-info-1", group)  # driving on the real plan
    forged_msg = grid_to_msg(forged_wall_grid())
    forged = map_info_of(forged_msg, real.sim_instance, real.house_id)
    assert forged.digest != real.digest
    probe.publisher(topics.MAP).publish(forged_msg)
    probe.publish(topics.MAP_INFO, forged)
    named = probe.spin_until(lambda: _reports(probe, topics.EXECUTOR_NODE, forged.digest[:DIGEST_PREFIX],
                                              real.digest[:DIGEST_PREFIX]), REPORT_TIMEOUT_S)
    assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    _assert_honest(probe, group, "forged-info-1")


@pytest.mark.ros
def test_a_snapshot_far_ahead_is_reported_and_the_episode_resyncs(harness) -> None:
    group, probe = harness
    _, snapshot = _under_way(group, probe, "forged-seq-1", topics.GOAL_ACK, messages.GoalAck)
    probe.publish(topics.SCENE_GRAPH, replace(snapshot, seq=snapshot.seq + FORGED_SEQ_JUMP))
    for node in (topics.PLANNER_NODE, topics.EXECUTOR_NODE):
        named = probe.spin_until(lambda n=node: _reports(probe, n, "versions ahead", "max_seq_gap"), REPORT_TIMEOUT_S)
        assert named, (node, [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    _assert_honest(probe, group, "forged-seq-1")


@pytest.mark.ros
def test_an_observation_no_drive_explains_is_reported_and_the_episode_goes_on(harness) -> None:
    group, probe = harness
    goal, snapshot = _under_way(group, probe, "forged-found-1", topics.LEAF_GOAL, messages.LeafGoal)
    assert goal.decision_index == 0 and goal.node_id != honest_outcome()[1]
    probe.publish(topics.OBSERVATION, messages.Observation(
        episode_id="forged-found-1", decision_index=0, node_reached=goal.node_id, found=True,
        revealed_node_ids=(), path_length_m=1.0, reached=True, reason="", graph_seq=snapshot.seq + 1,
        sim_instance=snapshot.sim_instance, house_id=snapshot.house_id))
    # An arrival for a decision no goal was sent for (the sim keeps it until that decision: harmless there).
    probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="forged-found-1", decision_index=FORGED_ARRIVAL_INDEX,
                                                   node_id=goal.node_id, path_length_m=1.0))
    named = probe.spin_until(lambda: _reports(probe, topics.PLANNER_NODE, "observation 0", goal.node_id,
                                              "episode goes on"), EPISODE_TIMEOUT_S)
    assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    assert _reports(probe, topics.PLANNER_NODE, f"arrival {FORGED_ARRIVAL_INDEX}", "no goal was sent"), (
        [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)])
    _assert_honest(probe, group, "forged-found-1")


@pytest.mark.ros
def test_an_arrival_at_another_leaf_than_its_goal_is_not_checked_and_the_episode_goes_on(harness) -> None:
    """Forged for decision 1 while goal 0 is driven: the sim keeps it until decision 1, then checks it
    only if goal 1 names its leaf. Checked, it would use up decision 1 at the forged leaf, and the
    executor's real arrival would find the decision observed: the episode would stall until
    ``decision_timeout_s``."""
    group, probe = harness
    leaves = honest_leaves()
    assert len(leaves) >= 3
    goal, snapshot = _under_way(group, probe, "forged-arrival-1", topics.LEAF_GOAL, messages.LeafGoal)
    assert goal.decision_index == 0 and goal.node_id == leaves[0]
    forged_leaf = sorted(set(snapshot.to_graph().candidate_leaves()) - set(leaves))[0]
    probe.publish(topics.ARRIVAL, messages.Arrival(episode_id="forged-arrival-1", decision_index=1,
                                                   node_id=forged_leaf, path_length_m=1.0))
    named = probe.spin_until(lambda: _reports(probe, topics.SIM_NODE, "arrival 1", forged_leaf, "not checked",
                                              f"goal 1 was {leaves[1]!r}"), EPISODE_TIMEOUT_S)
    assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    _assert_honest(probe, group, "forged-arrival-1")
    observations = probe.of(topics.OBSERVATION, messages.Observation, "forged-arrival-1")
    assert forged_leaf not in {o.node_reached for o in observations}  # the sim never checked it


# -- clocks: a request stamped by a publisher whose clock is wrong -------------------------------------

#: The client with a wrong clock (its protocol: its module doc).
SKEWED_CLIENT = Path(__file__).with_name("skewed_client.py")
#: libfaketime offsets of the wrong clocks: a year ahead, and 10 s behind.
YEAR_AHEAD = "+365d"
SECONDS_BEHIND = "-10"
#: Seconds the skewed client may wait for the three nodes to subscribe.
CLIENT_DISCOVERY_S = 30.0
CLIENT_EXIT_TIMEOUT_S = 20.0


def _skewed_client(offset: str, request: messages.SearchRequest):  # noqa: ANN202 (subprocess.Popen)
    """A client process whose wall clock is ``offset`` from the host's (libfaketime), ready to publish
    (``_publish_from``)."""
    import os
    import subprocess
    import sys

    libfaketime = pytest.importorskip("libfaketime")
    _, preload = libfaketime.get_reload_information()
    library = Path(preload["LD_LIBRARY_PATH"]) / preload["LD_PRELOAD"]
    env = dict(os.environ, LD_PRELOAD=str(library), FAKETIME=offset, DONT_FAKE_MONOTONIC="1",
               FAKETIME_NO_CACHE="1")
    proc = subprocess.Popen([sys.executable, str(SKEWED_CLIENT), messages.encode(request), str(CLIENT_DISCOVERY_S)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready", proc.poll()
    return proc


def _publish_from(proc) -> None:  # noqa: ANN001
    proc.stdin.write("go\n")
    proc.stdin.flush()
    assert proc.stdout.readline().strip() == "published", proc.poll()


def _end_client(proc) -> None:  # noqa: ANN001
    proc.stdin.close()
    try:
        proc.wait(timeout=CLIENT_EXIT_TIMEOUT_S)
    except Exception:  # noqa: BLE001 (a client that does not stop is killed)
        proc.kill()
        proc.wait(timeout=CLIENT_EXIT_TIMEOUT_S)


@pytest.mark.ros
def test_a_request_stamped_a_year_ahead_is_rejected_by_every_node_and_locks_nobody_out(harness) -> None:
    group, probe = harness
    _start(group, probe)
    client = _skewed_client(YEAR_AHEAD, search_request("from-the-future"))
    try:
        _publish_from(client)
        for node in (topics.SIM_NODE, topics.PLANNER_NODE, topics.EXECUTOR_NODE):
            named = probe.spin_until(lambda n=node: _reports(probe, n, "'from-the-future'", "s ahead",
                                                             "max_clock_skew_s"), REPORT_TIMEOUT_S)
            assert named, (node, [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    finally:
        _end_client(client)
    assert not probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "from-the-future")
    _request(probe, "after-the-future")
    _assert_honest(probe, group, "after-the-future")


@pytest.mark.ros
def test_a_request_from_a_clock_behind_is_reported_naming_the_skew(harness) -> None:
    group, probe = harness
    _start(group, probe, speed_mps=0.0)
    client = _skewed_client(SECONDS_BEHIND, search_request("from-behind"))
    try:
        _request(probe, "on-time")  # issued less than 10 s before the lagging client's request
        _assert_honest(probe, group, "on-time")
        _publish_from(client)
        named = probe.spin_until(lambda: _reports(probe, topics.PLANNER_NODE, "'from-behind'", "s behind",
                                                  "max_clock_skew_s"), REPORT_TIMEOUT_S)
        assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
        status = probe.wait_for_episode("from-behind", REPORT_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.PREEMPTED, group.logs()
    finally:
        _end_client(client)


# -- finished ids across restarts --------------------------------------------------------------------


@pytest.mark.ros
def test_a_finished_id_is_not_run_again_after_every_node_restarts(harness, tmp_path: Path) -> None:
    group, probe = harness
    record = tmp_path / "record" / "finished.sqlite"

    def start() -> list:
        started = [group.start(SIM, "sim", params={"house_seed": HOUSE_SEED}),
                   group.start(PLANNER, "planner", params={"episode_record_file": str(record)}),
                   group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})]
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        return started

    nodes = start()
    _request(probe, "runs-once")  # stays latched in the probe's writer across the restart
    _assert_honest(probe, group, "runs-once")
    goals_before = len(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "runs-once"))
    for node in nodes:
        node.stop()
    start()
    named = probe.spin_until(lambda: _reports(probe, topics.PLANNER_NODE, "'runs-once'", "already ended"),
                             STARTUP_TIMEOUT_S)
    assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    _request(probe, "after-restart")  # a later request runs, and shows the repeat started nothing meanwhile
    _assert_honest(probe, group, "after-restart")
    terminal = [s for s in probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "runs-once") if s.state.terminal]
    assert len(terminal) == 1, [s.summary() for s in terminal]
    assert len(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "runs-once")) == goals_before
