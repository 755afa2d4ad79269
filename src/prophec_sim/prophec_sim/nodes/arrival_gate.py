"""Which arrivals the sim checks: only those a goal of the planner explains.

Why: the sim is the authority on observations, and it checks whatever an ``Arrival`` names. Anyone on
the domain may publish one (without message signing): a forged arrival for the running decision at
another unexplored container would make the sim check that container and answer with an observation
the planner rejects (it is not the goal's leaf), and the executor's real arrival would then find the
decision already observed: the episode would stall until ``decision_timeout_s``. The planner's ``LeafGoal``
names the one leaf each decision drives to, so the sim checks an arrival only at its decision's goal
leaf: an arrival at another leaf is reported and checked nothing, and the real one is checked at once
when it comes.

Order: the executor's arrival may reach the sim before the planner's goal it answers (other writers,
other topics); it waits (bounded) until that goal is heard. An arrival for a decision before the
newest goal heard of its episode is history (a restarted sim replays the executor's latched arrivals;
the goal topic keeps only the last goal) and is checked without a goal. Not covered: a forged arrival at
the goal's own leaf (the drive's outcome cannot be told from outside): message signing (``secure``)
covers it. Plain Python (no rclpy): the sim node feeds it.
"""

from __future__ import annotations

from collections import OrderedDict
from enum import Enum

from prophec_msgs_py import messages
from prophec_msgs_py.topics import EPISODE_HISTORY_DEPTH

#: Episodes whose goals are remembered (the newest; a restarted planner re-sends its current goal).
MAX_EPISODES = 16
#: Goals remembered per episode (one per decision; more than any episode's decision limit needs).
MAX_DECISIONS = EPISODE_HISTORY_DEPTH
#: Arrivals kept per decision while they wait for its goal (a forger may send many; the real one stays).
MAX_WAITING_PER_DECISION = 8


class Verdict(Enum):
    CHECK = "check"  # a goal explains it (or it is history): check it
    WAIT = "wait"  # its decision's goal was not heard yet
    REJECT = "reject"  # its decision's goal names another leaf


class GoalBook:
    """The leaves the planner's goals named, per episode and decision."""

    def __init__(self) -> None:
        self._goals: OrderedDict[str, dict[int, set[str]]] = OrderedDict()

    def add(self, goal: messages.LeafGoal) -> None:
        decisions = self._goals.setdefault(goal.episode_id, {})
        self._goals.move_to_end(goal.episode_id)
        if goal.decision_index in decisions or len(decisions) < MAX_DECISIONS:
            decisions.setdefault(goal.decision_index, set()).add(goal.node_id)
        while len(self._goals) > MAX_EPISODES:
            self._goals.popitem(last=False)

    def judge(self, arrival: messages.Arrival) -> tuple[Verdict, str]:
        """Whether the sim checks ``arrival`` now, later, or never (then why, for the report)."""
        decisions = self._goals.get(arrival.episode_id, {})
        leaves = decisions.get(arrival.decision_index)
        if leaves is not None:
            if arrival.node_id in leaves:
                return Verdict.CHECK, ""
            return Verdict.REJECT, (
                f"arrival {arrival.decision_index} of episode {arrival.episode_id!r} at {arrival.node_id!r} not "
                f"checked: goal {arrival.decision_index} was {', '.join(sorted(map(repr, leaves)))} (no executor "
                "drive explains it); the episode goes on")
        if decisions and max(decisions) > arrival.decision_index:
            return Verdict.CHECK, ""  # history before the newest goal heard
        return Verdict.WAIT, ""


def keep_waiting(waiting: list[tuple[messages.Arrival, str]], arrival: messages.Arrival, text: str) -> bool:
    """Add ``arrival`` to a decision's waiting arrivals (bounded, duplicates once); False when full."""
    if any(held == arrival for held, _ in waiting):
        return True
    if len(waiting) >= MAX_WAITING_PER_DECISION:
        return False
    waiting.append((arrival, text))
    return True
