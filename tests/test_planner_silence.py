"""Silence: a request must never go unanswered. With only the planner running a request gets
``requested`` on receipt, what it waits for within a few seconds (the scene graph, an executor), and
FAILED after ``first_graph_timeout_s``."""

from __future__ import annotations

import pytest

from ros_harness import PLANNER, SIM, Probe

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

#: Node start-up + discovery bound (s).
STARTUP_TIMEOUT_S = 30.0
#: First-graph timeout given to the planner under test (s; the default is 30 s).
FIRST_GRAPH_TIMEOUT_S = 4.0
#: Bound on hearing each status (s): the planner says what it waits for after 2 s, fails after 4 s.
STATUS_TIMEOUT_S = 15.0


def _request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target="book", method=Method.GREEDY_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig(seed=1))


def _statuses(probe: Probe, episode_id: str) -> list[messages.EpisodeStatus]:
    return probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, episode_id)


@pytest.mark.ros
def test_a_request_without_a_sim_is_acknowledged_explained_and_failed(harness) -> None:
    group, probe = harness
    planner = group.start(PLANNER, "planner", params={"first_graph_timeout_s": FIRST_GRAPH_TIMEOUT_S})
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 1, STARTUP_TIMEOUT_S), planner.output()
    probe.publish(topics.SEARCH_REQUEST, _request("alone-1"))
    assert probe.spin_until(lambda: _statuses(probe, "alone-1"), STATUS_TIMEOUT_S), planner.output()
    first = _statuses(probe, "alone-1")[0]
    assert first.state is EpisodeState.REQUESTED and "scene graph" in first.reason, first.summary()

    def waiting() -> bool:
        return any(s.state is EpisodeState.REQUESTED and "no scene graph yet" in s.reason
                   for s in _statuses(probe, "alone-1"))

    assert probe.spin_until(waiting, STATUS_TIMEOUT_S), [s.summary() for s in _statuses(probe, "alone-1")]
    status = probe.wait_for_episode("alone-1", STATUS_TIMEOUT_S)
    assert status is not None and status.state is EpisodeState.FAILED, planner.output()
    assert f"{FIRST_GRAPH_TIMEOUT_S:g} s" in status.reason and "household_sim" in status.reason, status.reason
    assert planner.running


@pytest.mark.ros
def test_a_goal_nobody_drives_says_the_planner_waits_for_an_executor(harness) -> None:
    group, probe = harness
    group.start(SIM, "sim", params={"house_seed": 7})
    planner = group.start(PLANNER, "planner")
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 2, STARTUP_TIMEOUT_S), group.logs()
    probe.publish(topics.SEARCH_REQUEST, _request("no-executor-1"))

    def waiting() -> bool:
        return any(s.state is EpisodeState.SEARCHING and "executor" in s.reason
                   for s in _statuses(probe, "no-executor-1"))

    assert probe.spin_until(waiting, STATUS_TIMEOUT_S), ([s.summary() for s in _statuses(probe, "no-executor-1")],
                                                         planner.output())
    assert probe.terminal_status("no-executor-1") is None
