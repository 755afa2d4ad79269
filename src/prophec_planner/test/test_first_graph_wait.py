"""The planner's wait for an episode's first scene graph counts silence on the scene-graph topic: from
the request, or from the last scene-graph message the node took, whichever is later. A planner that
digests a backlog of other episodes' snapshots (its own episode's graph queued behind them) does not
fail the episode as if no sim ran; a silent topic fails it after ``first_graph_timeout_s``.

Plain pytest on the reporting mixin with a hand-driven clock (no ROS, no waiting).
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from prophec_msgs_py import messages
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

from prophec_planner.nodes.config import PlannerNodeConfig
from prophec_planner.nodes.reporting import EpisodeReporting

#: The first-graph timeout of these tests (s).
TIMEOUT_S = 30.0
#: Nanoseconds per second (the fake clock's unit, as rclpy's).
NS = 1_000_000_000


class Reporter(EpisodeReporting):
    """The mixin with a settable clock; statuses are collected instead of published."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self.statuses: list[tuple[EpisodeState, str]] = []
        self.request = messages.SearchRequest(episode_id="ep-1", target="book", method=Method.GREEDY_DOMAIN,
                                              scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig())
        self.config = PlannerNodeConfig(first_graph_timeout_s=TIMEOUT_S)
        self.requested_s = 0.0
        self.graph_traffic_s = 0.0
        self.waiting_said: set[str] = set()

    def get_clock(self) -> Any:
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=int(self.now_s * NS)))

    def _status(self, state: EpisodeState, reason: str, *args: Any) -> None:
        self.statuses.append((state, reason))

    def _say_waiting(self, key: str, state: EpisodeState, reason: str) -> None:
        self.statuses.append((state, reason))


def test_a_silent_scene_graph_topic_fails_the_episode_after_the_timeout() -> None:
    reporter = Reporter()
    reporter.now_s = TIMEOUT_S - 1.0
    assert not reporter._first_graph_overdue()
    reporter.now_s = TIMEOUT_S + 1.0
    assert reporter._first_graph_overdue()
    state, reason = reporter.statuses[-1]
    assert state is EpisodeState.FAILED and f"{TIMEOUT_S:g} s" in reason and "household_sim" in reason


def test_scene_graph_traffic_being_digested_is_no_silence() -> None:
    reporter = Reporter()
    for taken_s in (10.0, 25.0, 40.0, 55.0):  # the node takes one queued snapshot after the other
        reporter.now_s = taken_s + 1.0
        reporter.graph_traffic_s = taken_s
        assert not reporter._first_graph_overdue(), reporter.statuses
    assert all(state is not EpisodeState.FAILED for state, _ in reporter.statuses)
    reporter.now_s = 55.0 + TIMEOUT_S + 1.0  # then the topic falls silent
    assert reporter._first_graph_overdue()
    assert reporter.statuses[-1][0] is EpisodeState.FAILED


def test_traffic_before_the_request_does_not_shorten_the_wait() -> None:
    reporter = Reporter()
    reporter.graph_traffic_s = 5.0
    reporter.requested_s = 100.0
    reporter.now_s = 100.0 + TIMEOUT_S - 1.0
    assert not reporter._first_graph_overdue()
