"""The executor's admission: which requests, observations and goals it acts on.

A goal is only executed when it is consistent with what the executor knows: same episode as the
request, the next decision index, a known, unexplored container of the observed graph (after the
update carrying the previous check). Goals that cannot be judged yet (request, map or graph not
received) wait at most ``goal_wait_s``; inconsistent goals are reported on /prophec/errors. A goal of
an episode whose request never reached the executor (the planner heard it, so its publisher left
before the executor discovered it: ``prophec_msgs_py.unrequested_episodes``) is reported naming
that cause: at once when another episode runs, after ``goal_wait_s`` when none does.
A ``CancelRequest`` stops the drive where it is and drops the episode's goals. A request with a new
id while an episode runs (it is preempted) drops the old episode's drive and goals; without a start
room the new episode's first drive starts where the robot is (``_robot_at``): where the drive
stopped, else at the last reached container, else where the preempted episode itself started (a
preemption before any drive of that episode), and the same after a cancelled episode. An id runs once
(``prophec_msgs_py.episode_ids``). A mixin of ``ExecutorNode``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import RequestLedger
from prophec_msgs_py.ros.adapter import Backlog, clock_s, pose_stamped
from prophec_msgs_py.ros.request_intake import new_request
from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.sim_identity import Source
from prophec_msgs_py.unrequested_episodes import UnrequestedEpisodes, unrequested_reason
from prophec_sim.nodes.executor_config import STOP_POINT_DIGITS
from prophec_sim.nodes.executor_drive import Drive


@dataclass
class Pending:
    """A goal waiting to be judged: its text (for reports) and when it came (node clock s)."""

    goal: messages.LeafGoal
    text: str
    received_s: float


class GoalAdmission:
    """Request, observation, goal and cancel intake for ``ExecutorNode`` (see the module doc)."""

    request: messages.SearchRequest | None
    ledger: RequestLedger
    unrequested: UnrequestedEpisodes
    observations: dict[int, messages.Observation]
    early_observations: Backlog[messages.Observation]
    arrived: dict[int, str]
    sent: dict[int, tuple[messages.Arrival, float]]
    pending: list[Pending]
    drive: Drive | None
    start_point: tuple[str | None, Point] | None
    halted_at: tuple[str | None, Point] | None
    map_wait: str
    floors_wanted_s: float | None
    pose_pub: Any
    tracker: Any
    errors: Any
    cancels: Any
    ends: Any
    config: Any

    def _on_request(self, msg: String, msg_info: Any) -> None:
        """A search request; ``msg_info`` (rclpy's MessageInfo) carries its source timestamp, which
        orders it against the other requests (``RequestLedger``: the newest-issued one wins)."""
        judged = new_request(self, self.errors, self.ledger, msg.data, msg_info, self.config.max_clock_skew_s)
        if judged is None:
            return
        request, order = judged
        self.unrequested.requested(request.episode_id)
        self.start_point = self._preempted_at(request)
        self.halted_at = None
        self.map_wait, self.floors_wanted_s = "", None
        self.ledger.accept(request, order)
        self.request = request
        self.tracker.reset(request.episode_id)
        self.observations = {}
        self.arrived = {}
        self.sent = {}
        self.drive = None
        self.pending = [p for p in self.pending if p.goal.episode_id == request.episode_id]
        for observation in self.early_observations.take(lambda item: True):
            self._keep(observation)

    def _preempted_at(self, request: messages.SearchRequest) -> tuple[str | None, Point] | None:
        """Where the robot is (floor, point) when ``request`` (without a start room) follows an episode
        that runs (it is preempted) or was cancelled: ``_robot_at``. None after an episode that ended
        otherwise, or with no episode before (the new episode starts at its start room, as the episode
        runner does). The floor is None in a floor-less house."""
        old = self.request
        if old is None or request.start_room:
            return None
        cancelled = self.cancels.cancelled(old.episode_id) is not None
        if self.ends.ended(old.episode_id) and not cancelled:
            return None
        if self.drive is not None:
            self._halt(f"episode {old.episode_id} preempted by {request.episode_id}")
        return self._robot_at()

    def _robot_at(self) -> tuple[str | None, Point] | None:
        """Where the robot is between drives: where a stopped drive stopped (``halted_at``), else the
        stand point of the episode's last reached container, else where the episode started
        (``start_point``; None = its start room's stand point)."""
        if self.halted_at is not None:
            return self.halted_at
        graph = self.tracker.graph
        reached = [o.node_reached for _, o in sorted(self.observations.items()) if o.reached]
        if graph is None or not reached or reached[-1] not in graph:
            return self.start_point  # no container reached: the robot is where this episode started
        return graph.floor_of(reached[-1]), graph.node(reached[-1]).stand_point

    def _halt(self, why: str) -> None:
        """Stop the drive where it is now: logged with the stop point, its pose published, and kept
        (``halted_at``) as where the next episode's first drive starts."""
        drive = self.drive
        assert drive is not None
        floor, here = self._stop_point(drive)
        on = "" if floor is None else f" on {floor}"
        self.get_logger().warning(
            f"{why}: stopping at ({here[0]:.{STOP_POINT_DIGITS}f}, {here[1]:.{STOP_POINT_DIGITS}f}){on} during "
            f"decision {drive.goal.decision_index}")
        self.pose_pub.publish(pose_stamped(here, self._pose_on(drive)[1], self.get_clock().now().to_msg()))
        self.halted_at = (floor, here)
        self.drive = None

    def _on_observation(self, msg: String) -> None:
        observation = self.errors.decode(topics.OBSERVATION.name, msg.data, messages.Observation)
        if observation is not None and not self.tracker.reject_foreign(
                topics.OBSERVATION.name, Source(observation.sim_instance or "", observation.house_id or ""),
                f"observation {observation.decision_index} of episode {observation.episode_id!r}", msg.data):
            self._keep(observation, len(msg.data))

    def _keep(self, observation: messages.Observation, size_bytes: int = 0) -> None:
        """Record an observation of the current episode; buffer others (history may precede the request).

        The planner judges foreign observations; the executor only needs its episode's.
        """
        if self.request is None or observation.episode_id != self.request.episode_id:
            self.early_observations.append(observation, size_bytes)
            return
        self.observations.setdefault(observation.decision_index, observation)
        if observation.decision_index not in self.sent:
            # Observed before this process started: re-publish its arrival so the latched arrival history
            # stays complete (a restarted sim rebuilds its world from it). The sim answers idempotently.
            self._publish_arrival(messages.Arrival(
                episode_id=observation.episode_id,
                decision_index=observation.decision_index,
                node_id=observation.node_reached,
                path_length_m=observation.path_length_m,
                reached=observation.reached,
                reason=observation.reason,
            ))

    def _on_goal(self, msg: String) -> None:
        goal = self.errors.decode(topics.LEAF_GOAL.name, msg.data, messages.LeafGoal)
        if goal is not None and self.cancels.cancelled(goal.episode_id) is None:
            self.pending.append(Pending(goal, msg.data, clock_s(self)))

    def _on_cancel(self, cancel: messages.CancelRequest) -> None:
        """Stop driving where the robot is (the next episode starts there) and drop the episode's goals;
        its unanswered arrivals are no longer re-sent."""
        if self.drive is not None and self.drive.goal.episode_id == cancel.episode_id:
            self._halt(f"episode {cancel.episode_id} cancelled by {cancel.requester}")
        self.pending = [p for p in self.pending if p.goal.episode_id != cancel.episode_id]
        if self.request is not None and self.request.episode_id == cancel.episode_id:
            self.sent = {}

    def _judge(self, pending: Pending) -> str:
        """'go', 'wait' or 'drop' (dropping an inconsistent goal reports why)."""
        goal = pending.goal
        if self.request is None:
            return "wait"
        if self.grid is None:  # type: ignore[attr-defined]
            if self.tracker.graph is not None:
                self._building_ready()  # type: ignore[attr-defined]  # a building's missing ground floor: map_wait
            return "wait"

        def reject(reason: str) -> str:
            self.errors.report(topics.LEAF_GOAL.name, reason, pending.text)
            return "drop"

        if goal.episode_id != self.request.episode_id:
            unheard = "" if self.unrequested.was_requested(goal.episode_id) else (
                f" ({unrequested_reason(goal.episode_id, 'executor', heard_by='planner')})")
            return reject(f"goal for episode {goal.episode_id!r}, current episode is {self.request.episode_id!r}"
                          + unheard)
        index = goal.decision_index
        graph = self.tracker.graph
        executed = self.observations[index].node_reached if index in self.observations else self.arrived.get(index)
        if executed is not None:
            if goal.node_id == executed:
                return "drop"  # already done: a latched or repeated goal
            if graph is not None and goal.node_id not in graph:
                return reject(f"goal for decision {index}: unknown node {goal.node_id!r}")
            return reject(f"goal for decision {index} at {goal.node_id!r}, but it was executed at {executed!r}")
        done = len(self.observations)
        if index > done + 1:
            return reject(f"goal for decision {index} but only {done} decisions are observed")
        if index == done + 1:
            return "wait"  # the previous observation is still on its way
        previous_seq = self.observations[index - 1].graph_seq if index > 0 else 0
        if not self.tracker.wait_for(previous_seq, f"goal {index}"):
            return "wait"
        graph = self.tracker.graph
        assert graph is not None
        if goal.node_id not in graph:
            return reject(f"goal for decision {index}: unknown node {goal.node_id!r}")
        if goal.node_id not in graph.candidate_leaves():
            return reject(f"goal for decision {index}: {goal.node_id!r} is not an unexplored container")
        return "go" if self._building_ready() else "wait"
