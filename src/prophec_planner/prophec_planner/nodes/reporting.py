"""The planner node's reporting: episode statuses, what it waits for, and episodes it cannot run.

Why here: the planner owns the episode status (latched on /prophec/episode_status, the last
``STATUS_HISTORY_DEPTH`` kept), so every terminal state of every episode, including episodes it
never ran (superseded requests, requests that reached only the sim), is published from one place.
A mixin of ``PlannerNode``: it reads the node's episode state (``request``, ``observations``,
``goals``) and sets ``final`` when it publishes a terminal status.
"""

from __future__ import annotations

from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import superseded_reason
from prophec_msgs_py.ros.adapter import clock_s, string_msg
from prophec_msgs_py.search import EpisodeState
from prophec_msgs_py.unrequested_episodes import unrequested_reason

from prophec_planner.nodes.config import WAITING_REPORT_S


class EpisodeReporting:
    """Status publishing for ``PlannerNode`` (see the module doc)."""

    request: messages.SearchRequest | None
    observations: dict[int, messages.Observation]
    final: messages.EpisodeStatus | None
    waiting_said: set[str]
    status_pub: Any
    errors: Any
    config: Any
    requested_s: float
    graph_traffic_s: float
    record: Any

    def goals_made(self) -> list[int]:
        raise NotImplementedError

    def _publish_status(self, status: messages.EpisodeStatus) -> None:
        """Publish ``status``; a terminal one is first written to the episode record, and a second
        terminal status of an episode that already ended is logged, never published."""
        if status.state.terminal:
            if not self.record.add(status):
                ended = self.record.get(status.episode_id)
                self.get_logger().error(  # type: ignore[attr-defined]
                    f"episode {status.episode_id}: terminal status {status.state.value} ({status.reason}) not published: "
                    f"the episode already ended {ended.state.value if ended else '?'}")
                return
            self.get_logger().info(f"episode {status.summary()}")  # type: ignore[attr-defined]
        self.status_pub.publish(string_msg(status))

    def _status(self, state: EpisodeState, reason: str = "", found_at: str | None = None) -> None:
        """A status of the current episode; a terminal one ends it (``final``)."""
        assert self.request is not None
        status = messages.EpisodeStatus(
            episode_id=self.request.episode_id,
            state=state,
            reason=reason,
            decisions=len(self.observations) if state.terminal else len(self.goals_made()),
            found_at=found_at,
            stamp_s=clock_s(self),  # type: ignore[arg-type]
        )
        if state.terminal:
            self.final = status
        self._publish_status(status)
        if state.terminal:
            self._experience_ended(status)  # type: ignore[attr-defined]  (nodes.experience_wiring)

    def _end_superseded(self, request: messages.SearchRequest, newer: str, why: str) -> None:
        """A request issued before the newest one seen never runs; its terminal status (PREEMPTED,
        naming the newer request, latched like every status) tells a client waiting on it."""
        self.get_logger().warning(why)  # type: ignore[attr-defined]
        self._publish_status(messages.EpisodeStatus(
            episode_id=request.episode_id, state=EpisodeState.PREEMPTED, reason=superseded_reason(
                request.episode_id, newer), decisions=0, found_at=None, stamp_s=clock_s(self)))  # type: ignore[arg-type]

    def _end_unrequested(self, episode_id: str, topic: str) -> None:
        """An episode whose traffic (on ``topic``) came but whose request never did: FAILED with the
        cause, and reported on /prophec/errors. The current episode, if any, is untouched."""
        reason = unrequested_reason(episode_id, "planner")
        self.get_logger().error(reason)  # type: ignore[attr-defined]
        self.errors.report(topic, reason)
        self._publish_status(messages.EpisodeStatus(
            episode_id=episode_id, state=EpisodeState.FAILED, reason=reason, decisions=0, found_at=None,
            stamp_s=clock_s(self)))  # type: ignore[arg-type]

    def _say_waiting(self, what: str, state: EpisodeState, reason: str) -> None:
        """Say once per episode, in a status and the log, what the planner waits for (``what``)."""
        if what in self.waiting_said:
            return
        self.waiting_said.add(what)
        self.get_logger().warning(reason)  # type: ignore[attr-defined]
        self._status(state, reason)

    def _executor_listens(self) -> bool:
        """Whether an executor node subscribes to the goals (monitors and recorders do not count)."""
        return any(info.node_name == topics.EXECUTOR_NODE
                   for info in self.get_subscriptions_info_by_topic(topics.LEAF_GOAL.name))  # type: ignore[attr-defined]

    def _first_graph_overdue(self) -> bool:
        """Before the first graph: say what is missing after ``WAITING_REPORT_S``, fail the episode after
        ``first_graph_timeout_s`` of silence on the scene-graph topic (counted from the request or the
        last scene-graph message taken, whichever is later). True when the episode failed."""
        assert self.request is not None
        waited = clock_s(self) - max(self.requested_s, self.graph_traffic_s)  # type: ignore[arg-type]
        timeout = self.config.first_graph_timeout_s
        if waited > timeout:
            self._status(EpisodeState.FAILED, f"no scene graph of episode {self.request.episode_id} within "
                                              f"{timeout:g} s (first_graph_timeout_s) of silence on the scene-graph "
                                              "topic: is a household_sim running on this ROS domain?")
            return True
        if waited > WAITING_REPORT_S:
            self._say_waiting("graph", EpisodeState.REQUESTED,
                              f"no scene graph yet after {waited:.0f} s: waiting for the household_sim "
                              f"(the episode fails after {timeout:g} s)")
        return False
