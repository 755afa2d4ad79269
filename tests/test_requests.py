"""Requests: an id runs once, and a new id preempts the running episode.

A finished id published again is reported and does not run again; the same id with another target is
rejected naming the field; a preempted episode ends ``preempted``, a request issued just before the
newest gets a terminal status, and a preempting request without a start room starts where the robot is.

Two clients' requests back to back (two writers): DDS orders samples per writer only, so the nodes
may receive them in different orders. If each node let the latest arrival preempt, under load the
sim and executor could run one episode and the planner the other (its goals rejected forever), so
every node lets the newest-issued request (DDS source timestamp, then id) win.
"""

from __future__ import annotations

import math
import time

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import make_publisher, string_msg
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
#: Gap between the two clients' publications in the agreement test (s): the second is issued
#: measurably later by source timestamp, while both are in flight together.
ISSUE_GAP_S = 0.005
#: The rejection a node disagreeing on the current episode publishes (the executor's, for a goal).
DISAGREEMENT = "current episode is"
#: Node start-up + discovery bound (s).
STARTUP_TIMEOUT_S = 30.0
#: Bound on one episode at speed 0 (s).
EPISODE_TIMEOUT_S = 60.0
#: How long a repeat is given to (wrongly) start something (s).
REPEAT_WATCH_S = 4.0
#: Driving speed of the mid-drive test (m/s), and how far the robot must be along its first path
#: before the new request, so that "where the robot is" differs from the start room (m).
DRIVE_SPEED_MPS = 1.0
MIN_DRIVEN_M = 1.0
#: How close the preempting episode's first path must start to the robot's last pose (m): the
#: executor's A* snaps the start to its grid cell.
START_TOLERANCE_M = 0.3


def _start(group: ProcessGroup, probe: Probe, speed_mps: float = 0.0) -> None:
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(EXECUTOR, "executor", params={"speed_mps": speed_mps})
    group.start(PLANNER, "planner")
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()


def _request(episode_id: str, target: str = TARGET, start_room: str | None = "living_room0") -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target=target, method=Method.GREEDY_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room=start_room,
                                  planner=PlannerConfig(seed=3))


def _errors(probe: Probe, *words: str) -> list[messages.ErrorReport]:
    return [r for r in probe.of(topics.ERRORS, messages.ErrorReport) if all(w in r.reason for w in words)]


@pytest.mark.ros
def test_an_id_runs_once_and_a_conflicting_repeat_is_rejected(harness) -> None:
    group, probe = harness
    _start(group, probe)
    for episode_id in ("ids-a", "ids-b"):
        probe.publish(topics.SEARCH_REQUEST, _request(episode_id))
        assert probe.wait_for_episode(episode_id, EPISODE_TIMEOUT_S) is not None, group.logs()
    goals_before = len(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "ids-a"))
    statuses_before = len(probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "ids-a"))
    probe.publish(topics.SEARCH_REQUEST, _request("ids-a"))  # a finished id again
    assert probe.spin_until(lambda: _errors(probe, "'ids-a'", "already ran"), REPEAT_WATCH_S), group.logs()
    probe.spin_for(REPEAT_WATCH_S)
    assert len(probe.of(topics.LEAF_GOAL, messages.LeafGoal, "ids-a")) == goals_before, "the repeat ran again"
    assert len(probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "ids-a")) == statuses_before
    probe.publish(topics.SEARCH_REQUEST, _request("ids-b", target="laptop"))  # same id, other target
    rejected = probe.spin_until(lambda: _errors(probe, "'ids-b'", "rejected", "target"), REPEAT_WATCH_S)
    assert rejected, [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)]
    assert probe.terminal_status("ids-b").state is not EpisodeState.PREEMPTED


@pytest.mark.ros
def test_back_to_back_requests_preempt_and_every_end_stays_latched(harness) -> None:
    group, probe = harness
    _start(group, probe)
    # Two clients (one writer each, as two prophec_search processes): a writer latches its last request.
    other_client = make_publisher(probe.node, topics.SEARCH_REQUEST)
    assert probe.spin_until(lambda: other_client.get_subscription_count() >= 3, STARTUP_TIMEOUT_S)
    probe.publish(topics.SEARCH_REQUEST, _request("b2b-a"))
    other_client.publish(string_msg(_request("b2b-b")))
    first = probe.wait_for_episode("b2b-a", EPISODE_TIMEOUT_S)
    assert first is not None, group.logs()
    assert first.state is EpisodeState.PREEMPTED and "b2b-b" in first.reason, first.summary()
    second = probe.wait_for_episode("b2b-b", EPISODE_TIMEOUT_S)
    assert second is not None and second.state is EpisodeState.FOUND, group.logs()
    late = Probe("probe_requests_late")  # a client that starts waiting after both ended
    try:
        ended = late.spin_until(lambda: late.terminal_status("b2b-a"), STARTUP_TIMEOUT_S)
        assert ended is not None and ended.state is EpisodeState.PREEMPTED
    finally:
        late.close()


@pytest.mark.ros
@pytest.mark.parametrize("first, second", [("agree-b", "agree-a"), ("agree-a", "agree-b")],
                         ids=["b-then-a", "a-then-b"])
def test_every_node_lets_the_later_issued_of_two_requests_win(harness, first: str, second: str) -> None:
    """Two writers publish ``first`` then, ``ISSUE_GAP_S`` later, ``second``: whatever order each node
    receives them in, all three run ``second`` (the planner to FOUND, the executor driving its goals,
    the sim revealing its arrivals) and ``first`` ends PREEMPTED naming ``second``."""
    group, probe = harness
    _start(group, probe)
    writers = {first: make_publisher(probe.node, topics.SEARCH_REQUEST), second: probe.publisher(topics.SEARCH_REQUEST)}
    assert probe.spin_until(lambda: all(w.get_subscription_count() >= 3 for w in writers.values()), STARTUP_TIMEOUT_S)
    writers[first].publish(string_msg(_request(first)))
    time.sleep(ISSUE_GAP_S)
    writers[second].publish(string_msg(_request(second)))
    loser = probe.wait_for_episode(first, EPISODE_TIMEOUT_S)
    assert loser is not None, group.logs()
    assert loser.state is EpisodeState.PREEMPTED and repr(second) in loser.reason, loser.summary()
    winner = probe.wait_for_episode(second, EPISODE_TIMEOUT_S)
    assert winner is not None and winner.state is EpisodeState.FOUND, group.logs()
    assert not _errors(probe, DISAGREEMENT), [r.reason for r in _errors(probe, DISAGREEMENT)]
    assert not probe.of(topics.LEAF_GOAL, messages.LeafGoal, first), "the planner planned the older request"
    assert not probe.of(topics.ARRIVAL, messages.Arrival, first), "the executor drove for the older request"

    # The status comes from the planner, the acknowledgements from the executor and the observations
    # from the sim: three writers, so the probe may hear the status first. Wait for the others.
    def acked() -> set[int]:
        return {a.decision_index for a in probe.of(topics.GOAL_ACK, messages.GoalAck, second)}

    def observed() -> list[messages.Observation]:
        return distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, second))

    probe.spin_until(lambda: acked() >= set(range(winner.decisions)) and len(observed()) >= winner.decisions,
                     EPISODE_TIMEOUT_S)
    assert acked() == set(range(winner.decisions)), (acked(), winner.decisions)
    assert len(observed()) == winner.decisions and observed()[winner.decisions - 1].found  # the sim revealed it
    assert not probe.of(topics.OBSERVATION, messages.Observation, first)
    graphs = probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate)
    assert graphs and graphs[-1].episode_id == second, "the sim's current episode is not the newer request"


def _poses(probe: Probe) -> list[tuple[float, float]]:
    return [(m.pose.position.x, m.pose.position.y) for m in probe.raw[topics.ROBOT_POSE.name]]


@pytest.mark.ros
def test_a_mid_drive_request_preempts_and_starts_where_the_robot_is(harness) -> None:
    group, probe = harness
    _start(group, probe, speed_mps=DRIVE_SPEED_MPS)
    probe.publish(topics.SEARCH_REQUEST, _request("drive-a"))
    assert probe.spin_until(lambda: probe.paths(), EPISODE_TIMEOUT_S), group.logs()
    start = probe.paths()[0][0]

    def driven() -> bool:
        poses = _poses(probe)
        return bool(poses) and math.dist(poses[-1], start) > MIN_DRIVEN_M

    assert probe.spin_until(driven, EPISODE_TIMEOUT_S), "the robot did not drive far enough to test"
    probe.publish(topics.SEARCH_REQUEST, _request("drive-b", start_room=None))
    preempted = probe.wait_for_episode("drive-a", EPISODE_TIMEOUT_S)
    assert preempted is not None and preempted.state is EpisodeState.PREEMPTED, group.logs()
    assert "drive-b" in preempted.reason
    assert probe.spin_until(lambda: len(probe.paths()) >= 2, EPISODE_TIMEOUT_S), group.logs()
    new_start = probe.paths()[1][0]
    assert any(math.dist(new_start, p) < START_TOLERANCE_M for p in _poses(probe)), new_start
    assert math.dist(new_start, start) > MIN_DRIVEN_M - START_TOLERANCE_M, "jumped back to the start room"
    probe.publish(topics.CANCEL_REQUEST, messages.CancelRequest(episode_id="drive-b", requester="test"))
    assert probe.wait_for_episode("drive-b", EPISODE_TIMEOUT_S) is not None
