"""A request whose publisher left before every node discovered it ends loudly, never in a silent hang.

What ``ros2 topic pub --once`` does: it exits about 0.1 s after publishing, and the latched request
goes with its writer. A node that had not discovered the publisher by then never receives it. Here a
short-lived client node publishes the request and is closed once the sim has started the episode
(its snapshot is latched), and only then do the planner (or the executor) start: the planner ends
the episode FAILED naming the cause, the executor reports the goal it cannot relate to a request.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 7
TARGET = "book"
#: The nodes' waits for a request that never comes (s): short, so the test is quick; the default is
#: longer only to cover slow discovery, which cannot matter here (the request is gone for good).
REQUEST_WAIT_S = 3.0
GOAL_WAIT_S = 3.0
#: Node start-up + discovery bound, and the bound on everything after it (s).
STARTUP_TIMEOUT_S = 30.0
EVENT_TIMEOUT_S = 60.0
CAUSE = "its publisher left before the"
HINT = "ros2 topic pub -w 3 --keep-alive 3"


def _request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target=TARGET, method=Method.GREEDY_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0",
                                  planner=PlannerConfig(seed=3))


def _publish_and_leave(group: ProcessGroup, watcher: Probe, request: messages.SearchRequest, listeners: int,
                       until: Callable[[], object]) -> None:
    """Publish ``request`` from a client of its own once ``listeners`` nodes subscribe, spin the
    watcher until ``until()`` (the nodes acted on it), then close the client: the request is gone."""
    client = Probe("probe_short_lived_client")
    try:
        assert client.wait_for_subscribers(topics.SEARCH_REQUEST, listeners, STARTUP_TIMEOUT_S), group.logs()
        client.publish(topics.SEARCH_REQUEST, request)
        assert watcher.spin_until(until, EVENT_TIMEOUT_S), group.logs()
    finally:
        client.close()


@pytest.mark.ros
def test_a_request_only_the_sim_heard_ends_failed_naming_the_cause(harness) -> None:
    group, watcher = harness
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    request = _request("lost-1")
    _publish_and_leave(group, watcher, request, 1, lambda: watcher.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, "lost-1"))
    group.start(PLANNER, "planner", params={"request_wait_s": REQUEST_WAIT_S})
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
    status = watcher.wait_for_episode("lost-1", EVENT_TIMEOUT_S)
    assert status is not None, group.logs()
    assert status.state is EpisodeState.FAILED, status.summary()
    assert "'lost-1' reached the sim but not the planner" in status.reason and CAUSE in status.reason, status.reason
    assert HINT in status.reason and "prophec_search" in status.reason, status.reason
    reports = watcher.wait_for_report(topics.PLANNER_NODE, lambda r: "'lost-1' reached the sim" in r.reason)
    assert any("'lost-1' reached the sim" in r.reason for r in reports), [r.reason for r in reports]
    # The same request, late: the episode it names has ended, so it is reported and does not run.
    assert watcher.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
    watcher.publish(topics.SEARCH_REQUEST, request)

    def late(report: messages.ErrorReport) -> bool:
        return "'lost-1' ignored: it arrived after the planner ended that episode FAILED" in report.reason

    assert any(late(r) for r in watcher.wait_for_report(topics.PLANNER_NODE, late, EVENT_TIMEOUT_S)), group.logs()
    assert watcher.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "lost-1")[-1] == status
    # The planner kept its state: the next request (from a client that stays) runs to the end.
    watcher.publish(topics.SEARCH_REQUEST, _request("lost-2"))
    after = watcher.wait_for_episode("lost-2", EVENT_TIMEOUT_S)
    assert after is not None and after.state is EpisodeState.FOUND, group.logs()
    assert all(node.running for node in group.nodes), group.logs()


@pytest.mark.ros
def test_a_goal_whose_request_the_executor_never_heard_is_reported(harness) -> None:
    group, watcher = harness
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(PLANNER, "planner")
    request = _request("lost-goal-1")
    _publish_and_leave(group, watcher, request, 2, lambda: watcher.of(topics.LEAF_GOAL, messages.LeafGoal, "lost-goal-1"))
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0, "goal_wait_s": GOAL_WAIT_S})

    def reported(report: messages.ErrorReport) -> bool:
        return "'lost-goal-1' reached the planner but not the executor" in report.reason

    reports = watcher.wait_for_report(topics.EXECUTOR_NODE, reported, EVENT_TIMEOUT_S)
    found = [r for r in reports if reported(r)]
    assert found, [r.reason for r in reports] or group.logs()
    assert CAUSE in found[0].reason and HINT in found[0].reason, found[0].reason
    assert found[0].topic == topics.LEAF_GOAL.name
    assert watcher.of(topics.ARRIVAL, messages.Arrival, "lost-goal-1") == []  # it drove nowhere
    assert all(node.running for node in group.nodes), group.logs()
