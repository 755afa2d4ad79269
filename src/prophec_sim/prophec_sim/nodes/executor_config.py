"""The executor node's parameters (frozen into ``ExecutorConfig``) and its timing constants.

Why apart from the node: the parameter file test and the tooling read them without starting a node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from prophec_msgs_py.episode_ids import DEFAULT_MAX_CLOCK_SKEW_S, MAX_CLOCK_SKEW_LIMIT_S
from prophec_msgs_py.ros.adapter import DEFAULT_SNAPSHOT_WAIT_S
from prophec_msgs_py.ros.graph_tracker import DEFAULT_MAX_SEQ_GAP, MAX_SEQ_GAP_LIMIT

#: Period of the executor's control loop (s): goal checks and pose updates while driving.
TICK_PERIOD_S = 0.05
#: Default seconds an episode's goals may wait for a building's floor plans before the executor ends
#: the episode naming the missing floors: a sim publishes every floor's grid at activation, latched, so
#: a floor missing this long (twice the default ``goal_wait_s``) is not on its way.
DEFAULT_FLOOR_WAIT_S = 30.0
#: Default seconds an arrival may stay unanswered by an observation before it is re-sent.
DEFAULT_ARRIVAL_RESEND_S = 2.0
#: Seconds a received grid may wait for the MapInfo that announces it before it is reported (a sim
#: publishes its MapInfo first; a grid is never used unless announced).
MAP_CLAIM_WAIT_S = 1.0
#: Highest driving speed accepted (m/s): well above any indoor robot, low enough to catch typos.
MAX_SPEED_MPS = 10.0
#: Longest wait or re-send period accepted (s): one day.
MAX_WAIT_S = 86_400.0
#: Most floor map topics the executor subscribes to (announced floors of every sim it heard).
MAX_FLOOR_SUBSCRIPTIONS = 64
#: Decimals of the stop point in the preemption log line (m): 1 um, finer than any grid cell, so the
#: logged point is where the next drive starts.
STOP_POINT_DIGITS = 6


@dataclass(frozen=True)
class ExecutorConfig:
    """Parameters of the executor node."""

    # All five are changeable at run time (``ros2 param set executor speed_mps 1.0``).
    speed_mps: float = field(default=0.0, metadata={
        "description": "driving speed in m/s; 0 = arrive at once", "range": (0.0, MAX_SPEED_MPS), "runtime": True})
    goal_wait_s: float = field(
        default=15.0,
        metadata={"description": "seconds a goal may wait for the request, map and graph update it needs",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    floor_wait_s: float = field(
        default=DEFAULT_FLOOR_WAIT_S,
        metadata={"description": "seconds an episode's goals may wait for a building's floor plans before the "
                                 "episode is ended naming the missing floors", "range": (0.0, MAX_WAIT_S),
                  "runtime": True},
    )
    arrival_resend_s: float = field(
        default=DEFAULT_ARRIVAL_RESEND_S,
        metadata={"description": "seconds without the observation answering an arrival before it is re-sent "
                                 "(repeated every arrival_resend_s)", "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    graph_wait_s: float = field(
        default=DEFAULT_SNAPSHOT_WAIT_S,
        metadata={"description": "seconds a goal waits for the graph version it needs before the executor asks "
                                 "the sim for a snapshot (repeated every graph_wait_s)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    max_clock_skew_s: float = field(default=DEFAULT_MAX_CLOCK_SKEW_S, metadata={
        "description": "seconds a search request's source timestamp may be ahead of this node's clock; a "
                       "request stamped further ahead is rejected and reported (it would supersede every "
                       "later request)", "range": (0.0, MAX_CLOCK_SKEW_LIMIT_S), "runtime": True})
    max_seq_gap: int = field(default=DEFAULT_MAX_SEQ_GAP, metadata={
        "description": "graph versions a scene-graph snapshot may be ahead of the held one; one further ahead "
                       "is not applied, it is reported and a snapshot is asked for (resync)",
        "range": (1, MAX_SEQ_GAP_LIMIT), "runtime": True})

    def validate(self) -> ExecutorConfig:
        if not (math.isfinite(self.speed_mps) and self.speed_mps >= 0):
            raise ValueError(f"speed_mps: {self.speed_mps} must be a finite number >= 0")
        if self.max_seq_gap < 1:
            raise ValueError(f"max_seq_gap: {self.max_seq_gap} must be >= 1")
        for name in ("goal_wait_s", "floor_wait_s", "arrival_resend_s", "graph_wait_s", "max_clock_skew_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: {value} must be a finite number > 0")
        return self
