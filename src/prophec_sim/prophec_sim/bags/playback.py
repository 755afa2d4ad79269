"""Playing a bag back: the schedule of recorded messages at a rate and offset, the live goal each
message waits for in lock-step play, a signal-driven stop flag, and the ROS environment line the CLI
prints.

Lock-step and causality: in a recording, everything the sim published after the planner's goal of
decision k (the scene-graph delta of that check, its observation) was caused by that goal. Holding
back only the observation is not enough: the delta would then reach a live planner that has not
decided k yet, and a planner that sees a graph newer than the version decision k needs rightly waits
for the observation explaining it, which the player holds back for the goal: each waits on the
other. So every played message waits for the live goal of the last recorded goal before it.

Recorded times are not causal within a burst: the recorder stamps each message when its own process
receives it, and under CPU load a stalled recorder receives a goal, the arrival, the delta and the
observation it caused in one burst, stamped in whatever order its readers are drained (an
observation of decision k was seen stamped before goal k). Played that way, observation k reached a
live planner before it decided k; the planner took it as decision k's outcome and skipped decision
k. So a message that names its cause waits for at least that goal, whatever its time: an
observation, arrival or goal ack of decision k for goal k; a scene-graph update of version ``seq``
for the goal whose recorded observation first reports that version.
"""

from __future__ import annotations

import bisect
import math
import os
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType

from prophec_msgs_py import messages, topics
from prophec_sim.bags.storage import NS_PER_S, BagError, BagMessage


class StopFlag:
    """Set by SIGINT/SIGTERM; the loops poll it so the bag writer always closes normally."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __bool__(self) -> bool:
        return self.signal is not None

    def install(self) -> Callable[[], None]:
        """Handle SIGINT and SIGTERM; returns a function restoring the previous handlers."""
        def handler(signum: int, frame: FrameType | None) -> None:
            self.signal = signum

        previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}

        def restore() -> None:
            for sig, old in previous.items():
                signal.signal(sig, old)

        return restore


@dataclass(frozen=True)
class ScheduledMessage:
    """A message and when to publish it, in seconds after play starts."""

    at_s: float
    message: BagMessage


def play_schedule(items: Sequence[BagMessage], rate: float = 1.0, start_offset_s: float = 0.0) -> list[ScheduledMessage]:
    """Publication times that keep the recorded spacing, scaled by ``1/rate``.

    Messages recorded before ``start_offset_s`` (seconds after the bag's first message) are
    skipped; the first kept message is published at once.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise BagError(f"--rate {rate!r}: must be a finite number > 0")
    if not (math.isfinite(start_offset_s) and start_offset_s >= 0):
        raise BagError(f"--start-offset {start_offset_s!r}: must be a finite number >= 0")
    if not items:
        return []
    ordered = sorted(items, key=lambda m: m.log_time_ns)
    origin = ordered[0].log_time_ns + int(round(start_offset_s * NS_PER_S))
    kept = [m for m in ordered if m.log_time_ns >= origin]
    if not kept:
        return []
    first = kept[0].log_time_ns
    return [ScheduledMessage((m.log_time_ns - first) / NS_PER_S / rate, m) for m in kept]


DecisionKey = tuple[str, int]


def goal_key(item: BagMessage) -> DecisionKey | None:
    """(episode id, decision index) of a recorded leaf goal; None for any other (or unreadable) message."""
    if item.topic != topics.LEAF_GOAL.resolved():
        return None
    try:
        payload = item.payload()
    except (messages.MessageError, BagError):
        return None
    if isinstance(payload, messages.LeafGoal):
        return payload.episode_id, payload.decision_index
    return None


#: Messages that name the decision whose goal caused them (``decision_index``).
CAUSED_BY_DECISION = (messages.Observation, messages.Arrival, messages.GoalAck)


def _payload(item: BagMessage) -> object | None:
    """The decoded prophec message of ``item``; None for other topics and unreadable payloads."""
    try:
        return item.payload()
    except (messages.MessageError, BagError):
        return None


def _version_causes(recorded: Sequence[BagMessage]) -> dict[str, list[tuple[int, int]]]:
    """Per episode, (graph_seq, decision index) of its first recorded observations, by decision index:
    the check of decision k made the graph versions up to observation k's ``graph_seq``."""
    observed: dict[str, dict[int, int]] = {}
    for item in recorded:
        payload = _payload(item) if item.topic == topics.OBSERVATION.resolved() else None
        if isinstance(payload, messages.Observation):
            observed.setdefault(payload.episode_id, {}).setdefault(payload.decision_index, payload.graph_seq)
    return {episode: [(seqs[k], k) for k in sorted(seqs)] for episode, seqs in observed.items()}


def causal_goal(item: BagMessage, version_causes: dict[str, list[tuple[int, int]]]) -> DecisionKey | None:
    """The recorded goal ``item`` itself names as its cause (see the module doc); None when it names none."""
    payload = _payload(item)
    if isinstance(payload, CAUSED_BY_DECISION):
        return payload.episode_id, payload.decision_index
    if isinstance(payload, messages.SceneGraphUpdate) and payload.seq > 0:
        for graph_seq, k in version_causes.get(payload.episode_id, []):
            if graph_seq >= payload.seq:
                return payload.episode_id, k
    return None


def lockstep_gates(schedule: Sequence[ScheduledMessage], recorded: Sequence[BagMessage]) -> list[DecisionKey | None]:
    """For each scheduled message, the recorded goal it must wait for: the last goal recorded before it,
    or the later goal it names as its cause (``causal_goal``) when its recorded time is too early.

    ``recorded`` is every message of the bag (the goals among them set the gates; a re-sent goal
    counts from its first recording). ``None``: nothing to wait for (before the first goal).
    """
    first_seen: dict[DecisionKey, int] = {}
    for item in recorded:
        key = goal_key(item)
        if key is not None and (key not in first_seen or item.log_time_ns < first_seen[key]):
            first_seen[key] = item.log_time_ns
    goals = sorted((t, key) for key, t in first_seen.items())
    times = [t for t, _ in goals]
    causes = _version_causes(recorded)
    gates: list[DecisionKey | None] = []
    for scheduled in schedule:
        before = bisect.bisect_left(times, scheduled.message.log_time_ns)  # goals strictly earlier
        gate = goals[before - 1][1] if before else None
        cause = causal_goal(scheduled.message, causes)
        if cause in first_seen and (gate is None or first_seen[cause] > first_seen[gate]):
            gate = cause
        gates.append(gate)
    return gates


def environment_summary() -> str:
    """ROS domain and discovery range in use (printed by the CLI so runs are traceable)."""
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
            f"discovery {os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')}")
