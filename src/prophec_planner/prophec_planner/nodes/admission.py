"""The planner node's admission: which requests start an episode, which observations count.

Requests: an id runs once (``prophec_msgs_py.episode_ids``): a repeat of an earlier id is reported
and ignored, the same id with other contents is rejected with the fields that differ, a request
issued before the newest one seen ends PREEMPTED without running. A new id while an episode runs
preempts it: the old episode ends PREEMPTED, naming the new id. A request the planner factory
refuses is reported and changes nothing.

Observations: only the current episode's, in decision order, at the node of their goal, from the
episode's sim; history that precedes the request is buffered and replayed when it comes. An
observation counts only once an executor drive and the scene graph explain it
(``_unexplained``): the executor's ``Arrival`` of that decision names the same leaf (and reached
flag), and the graph version the observation names shows the target in that leaf exactly when it
says found. Until then it is a candidate; a candidate they contradict is reported and dropped, and
the episode goes on (the real observation of that decision still counts). Why: observations and
arrivals carry no signature, so a forged "found" at the goal's leaf would otherwise end the episode.
Arrivals: one at another leaf than this planner's goal of its decision is reported and explains
nothing; one for a decision after the last goal this planner sent is reported (kept: a restarted
planner hears an earlier process's arrivals).

Requests that never come (``prophec_msgs_py.unrequested_episodes``): scene-graph traffic of an
episode whose request this planner never received ends that episode FAILED after ``request_wait_s``,
naming the cause. The graph is the evidence because the sim publishes a snapshot for every episode it
starts, and the newest episode on it is the sim's current one; observations follow the graph, so they
add no evidence, but one that found the target shows its episode ended. A mixin of ``PlannerNode``.
"""

from __future__ import annotations

from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import RequestLedger, Verdict, lagging_clock_reason
from prophec_msgs_py.ros.adapter import Backlog, clock_s
from prophec_msgs_py.ros.request_intake import classify_request, wall_clock_ns
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph
from prophec_msgs_py.search import EpisodeState
from prophec_msgs_py.sim_identity import Source
from prophec_msgs_py.unrequested_episodes import UnrequestedEpisodes
from std_msgs.msg import String

from prophec_planner.nodes.decision_worker import describe_exception

#: Candidate observations kept per decision (a forger may send many; the real one must still count).
MAX_CANDIDATES_PER_DECISION = 16
#: Executor arrivals remembered, by (episode, decision): a whole episode's history and more.
MAX_REMEMBERED_ARRIVALS = 4 * topics.EPISODE_HISTORY_DEPTH


def target_in(graph: SceneGraph, container: str, target: str) -> bool:
    """Whether the observed ``graph`` shows an object of type ``target`` that checking ``container``
    finds: inside it, or, for a piece of furniture, lying in its room (a check of furniture in a
    room not yet entered enters the room, and the sim's world reports the room's loose objects as
    found by that check)."""
    places = {container}
    if container in graph and graph.nodes[container].node_class is NodeClass.FURNITURE:
        room = graph.parent(container)
        if room is not None:
            places.add(room)
    return any(node.label == target and graph.parent(node.id) in places
               for node in graph.of_class(NodeClass.OBJECT))


class RequestAdmission:
    """Request and observation intake for ``PlannerNode`` (see the module doc)."""

    request: messages.SearchRequest | None
    ledger: RequestLedger
    unrequested: UnrequestedEpisodes
    observations: dict[int, messages.Observation]
    early_observations: Backlog[tuple[messages.Observation, str]]
    goals: dict[int, messages.LeafGoal]
    acks: dict[int, tuple[messages.GoalAck, float]]
    final: messages.EpisodeStatus | None
    tracker: Any
    errors: Any
    config: Any
    _foreign_reported: set[str]
    candidates: dict[int, list[tuple[messages.Observation, str]]]
    arrivals: dict[tuple[str, int], set[tuple[str, bool]]]

    def _on_request(self, msg: String, msg_info: Any) -> None:
        """A search request; ``msg_info`` (rclpy's MessageInfo) carries its source timestamp, which
        orders it against the other requests (``RequestLedger``: the newest-issued one wins)."""
        judged = classify_request(self.errors, self.ledger, msg.data, msg_info, self.config.max_clock_skew_s)
        if judged is None:
            return
        request, order, verdict, why = judged
        late = self.unrequested.judged(request.episode_id)
        self.unrequested.requested(request.episode_id)
        if verdict is Verdict.CURRENT:
            return  # the latched request again
        if late and verdict is Verdict.NEW:
            why = (f"request {request.episode_id!r} ignored: it arrived after the planner ended that episode "
                   f"FAILED (its scene graph came more than {self.config.request_wait_s:g} s before it, request_wait_s)")
            self.get_logger().warning(why)  # type: ignore[attr-defined]
            self.errors.report(topics.SEARCH_REQUEST.name, why, msg.data)
            return
        if verdict is Verdict.SUPERSEDED:
            lagging = lagging_clock_reason(request.episode_id, order.source_ns, wall_clock_ns(),
                                           self.config.max_clock_skew_s)
            if lagging:
                self.errors.report(topics.SEARCH_REQUEST.name, lagging, msg.data)
            self._end_superseded(request, self.ledger.supersede(request), why)  # type: ignore[attr-defined]
            return
        if verdict is not Verdict.NEW:
            self.get_logger().warning(why)  # type: ignore[attr-defined]
            self.errors.report(topics.SEARCH_REQUEST.name, why, msg.data)
            return
        try:
            planner = self._checked_planner(request)  # type: ignore[attr-defined]
        except Exception as exc:  # noqa: BLE001 (a request the factory refuses must not stop the node)
            self.errors.report(topics.SEARCH_REQUEST.name,
                               f"request {request.episode_id!r}: {describe_exception(exc)}", msg.data)
            return
        if self.request is not None and self.final is None:
            self.get_logger().warning(  # type: ignore[attr-defined]
                f"episode {self.request.episode_id} preempted by request {request.episode_id}")
            self._status(EpisodeState.PREEMPTED, f"preempted by request {request.episode_id!r}")  # type: ignore[attr-defined]
        self.ledger.accept(request, order)
        self._start_episode(request, planner)  # type: ignore[attr-defined]
        for observation, text in self.early_observations.take(lambda item: True):
            self._accept(observation, text, replayed=True)
        self.get_logger().info(f"episode {request.episode_id}: {messages.describe(request)}")  # type: ignore[attr-defined]
        # Acknowledge at once (the first decision may wait for the sim's graph).
        self._status(EpisodeState.REQUESTED, "received" if self.tracker.graph is not None else  # type: ignore[attr-defined]
                     f"received; waiting for the scene graph of episode {request.episode_id} from the household_sim")

    def _note_traffic(self, topic: str, episode_id: str) -> None:
        """``topic`` carried a message of ``episode_id``: a candidate until its request comes."""
        self.unrequested.seen(topic, episode_id, clock_s(self))  # type: ignore[arg-type]

    def _end_overdue_unrequested(self) -> None:
        """End every episode whose traffic waited ``request_wait_s`` for a request that never came."""
        for episode_id in self.unrequested.overdue(clock_s(self), self.config.request_wait_s):  # type: ignore[arg-type]
            self._end_unrequested(episode_id, topics.SEARCH_REQUEST.name)  # type: ignore[attr-defined]

    def _on_observation(self, msg: String) -> None:
        observation = self.errors.decode(topics.OBSERVATION.name, msg.data, messages.Observation)
        if observation is None:
            return
        if observation.found:
            self.unrequested.ended(observation.episode_id)  # an episode that ended is no lost request
        self._accept(observation, msg.data)

    def _accept(self, observation: messages.Observation, text: str, replayed: bool = False) -> None:
        """Validate and record one observation (the caller's state is unchanged when it is rejected)."""
        request = self.request
        if request is None:
            self.early_observations.append((observation, text), len(text))  # history may precede the request
            return
        if observation.episode_id != request.episode_id:
            if replayed or observation.episode_id in self._foreign_reported:
                return  # older history buffered before the request, or already reported: not a new error
            self._foreign_reported.add(observation.episode_id)  # once per episode: a restart replays history
            self.errors.report(
                topics.OBSERVATION.name,
                f"observation for episode {observation.episode_id!r}, current episode is {request.episode_id!r}",
                text,
            )
            return
        index = observation.decision_index
        source = Source(observation.sim_instance or "", observation.house_id or "")
        if self.tracker.reject_foreign(topics.OBSERVATION.name, source, f"observation {index} of episode "
                                       f"{observation.episode_id!r}", text):
            return
        known = self.observations.get(index)
        if known is not None:
            if known != observation:
                self.errors.report(
                    topics.OBSERVATION.name, f"observation {index} contradicts the one received before", text
                )
            return
        if index != len(self.observations) and index - 1 not in self.candidates:
            self.errors.report(
                topics.OBSERVATION.name,
                f"observation for decision {index} out of order: the next is {len(self.observations)}"
                + (f" (candidates wait for decisions {sorted(self.candidates)})" if self.candidates else ""),
                text,
            )
            return
        goal = self.goals.get(index)
        if goal is not None and goal.node_id != observation.node_reached:
            self.errors.report(
                topics.OBSERVATION.name,
                f"observation {index} is at {observation.node_reached!r} but goal {index} was {goal.node_id!r}",
                text,
            )
            return
        waiting = self.candidates.setdefault(index, [])
        if any(candidate == observation for candidate, _ in waiting):
            return
        if len(waiting) >= MAX_CANDIDATES_PER_DECISION:
            self.errors.report(topics.OBSERVATION.name, f"observation {index} dropped: {len(waiting)} candidates for "
                               "that decision already wait for an executor arrival and graph version explaining them",
                               text)
            return
        waiting.append((observation, text))
        self._promote()

    def _promote(self) -> None:
        """Count the next decision's first candidate observation that a drive and the graph explain;
        report and drop the ones they contradict. Called on every tick and intake."""
        index = len(self.observations)
        waiting = self.candidates.get(index)
        if not waiting:
            return
        kept = []
        for observation, text in waiting:
            if index in self.observations:
                if observation != self.observations[index]:
                    self.errors.report(topics.OBSERVATION.name, f"observation {index} dropped: it differs from the "
                                       "one the executor's drive and the scene graph explain", text)
                continue
            why = self._unexplained(observation)
            if why is None:
                kept.append((observation, text))  # cannot be judged yet
            elif why:
                self.errors.report(topics.OBSERVATION.name, why, text)
            else:
                self.observations[index] = observation
                self.progress_s = clock_s(self)  # type: ignore[arg-type]
        if index in self.observations:
            self.candidates.pop(index, None)
            self._promote()
        elif kept:
            self.candidates[index] = kept
        else:
            self.candidates.pop(index, None)

    def _unexplained(self, observation: messages.Observation) -> str | None:
        """'' when an executor arrival and the graph explain ``observation``; None while they cannot
        tell yet (no arrival for its decision at its leaf, or its graph version not here); else why not."""
        index, node = observation.decision_index, observation.node_reached
        what = f"observation {index} of episode {observation.episode_id!r} ({node}, found={observation.found})"
        goal = self.goals.get(index)
        if goal is not None and goal.node_id != node:
            return f"{what} rejected: goal {index} was {goal.node_id!r}"
        drives = self.arrivals.get((observation.episode_id, index), set())
        if (node, observation.reached) not in drives:
            return None
        if not observation.reached:
            return f"{what} rejected: an unreached leaf cannot find anything" if observation.found else ""
        if not self.tracker.wait_for(observation.graph_seq, f"observation {index}"):
            return None
        graph = self.tracker.graph
        assert graph is not None and self.request is not None
        if node not in graph:
            return f"{what} rejected: {node!r} is not in the scene graph version {self.tracker.seq}"
        there = target_in(graph, node, self.request.target)
        if there != observation.found:
            return (f"{what} rejected: the scene graph version {self.tracker.seq} shows "
                    f"{'a' if there else 'no'} {self.request.target} in {node} (no executor drive and sim check "
                    "explain it); the episode goes on")
        return ""

    def _on_arrival(self, msg: String) -> None:
        """An executor's arrival: the evidence that a drive explains an observation (``_unexplained``)."""
        arrival = self.errors.decode(topics.ARRIVAL.name, msg.data, messages.Arrival)
        if arrival is None:
            return
        request = self.request
        if request is not None and arrival.episode_id == request.episode_id and self.final is None:
            index = arrival.decision_index
            goal = self.goals.get(index)
            made = max(self.goals) if self.goals else None
            if goal is not None and goal.node_id != arrival.node_id:
                self.errors.report(topics.ARRIVAL.name, f"arrival {index} at {arrival.node_id!r} rejected: goal "
                                   f"{index} was {goal.node_id!r} (no executor drive explains it)", msg.data)
                return
            if goal is None and made is not None and index > made and index > len(self.observations):
                # Reported, still kept: a restarted planner may hear an earlier process's arrivals
                # before their observations; an observation counts only at its goal's leaf anyway.
                self.errors.report(topics.ARRIVAL.name, f"arrival {index} at {arrival.node_id!r}: no goal was sent "
                                   f"for decision {index} by this planner (its last was {made}; no executor drive "
                                   "of this planner's explains it)", msg.data)
        key = (arrival.episode_id, arrival.decision_index)
        self.arrivals.setdefault(key, set()).add((arrival.node_id, arrival.reached))
        while len(self.arrivals) > MAX_REMEMBERED_ARRIVALS:
            self.arrivals.pop(next(iter(self.arrivals)))

    def _on_ack(self, msg: String) -> None:
        ack = self.errors.decode(topics.GOAL_ACK.name, msg.data, messages.GoalAck)
        goal = self.goals.get(ack.decision_index) if ack is not None else None
        if (ack is not None and goal is not None and self.request is not None
                and ack.episode_id == self.request.episode_id and ack.node_id == goal.node_id):
            self.acks[ack.decision_index] = (ack, clock_s(self))  # type: ignore[arg-type]
