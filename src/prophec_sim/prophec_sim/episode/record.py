"""What an episode is and what it did: the problem, one step per decision, the result record
(JSON-ready)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario


@dataclass(frozen=True)
class Problem:
    """One object-search problem: where the robot starts, what it looks for, what it knows."""

    start_room: str
    target: str
    scenario: Scenario = Scenario.PARTIALLY_OBSERVED


@dataclass(frozen=True)
class Step:
    """One decision and what executing it gave."""

    index: int
    leaf: str
    reached: bool
    found: bool
    revealed: tuple[str, ...]
    astar_m: float
    graph_m: float
    planning_time_s: float
    path: tuple[Point, ...] = field(repr=False, default=())
    decision: dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class EpisodeResult:
    """What an episode did, in the units the evaluation reports (metres, seconds)."""

    house_id: str
    house_source: str
    start_room: str
    target: str
    scenario: Scenario
    method: Method
    config: PlannerConfig
    outcome: EpisodeState
    reason: str
    steps: tuple[Step, ...]
    oracle_graph_m: float
    oracle_astar_m: float

    @property
    def found(self) -> bool:
        return self.outcome is EpisodeState.FOUND

    @property
    def leaves_visited(self) -> tuple[str, ...]:
        return tuple(s.leaf for s in self.steps)

    @property
    def leaf_steps(self) -> int:
        return len(self.steps)

    @property
    def astar_distance_m(self) -> float:
        return sum(s.astar_m for s in self.steps if s.reached)

    @property
    def graph_distance_m(self) -> float:
        return sum(s.graph_m for s in self.steps if s.reached)

    @property
    def planning_times_s(self) -> tuple[float, ...]:
        return tuple(s.planning_time_s for s in self.steps)

    def to_dict(self, with_paths: bool = False) -> dict[str, Any]:
        """JSON-ready record (non-finite distances become None)."""

        def num(value: float) -> float | None:
            return value if math.isfinite(value) else None

        steps = []
        for s in self.steps:
            entry = {
                "index": s.index,
                "leaf": s.leaf,
                "reached": s.reached,
                "found": s.found,
                "revealed": list(s.revealed),
                "astar_m": num(s.astar_m),
                "graph_m": num(s.graph_m),
                "planning_time_s": s.planning_time_s,
                "decision": s.decision,
            }
            if with_paths:
                entry["path"] = [list(p) for p in s.path]
            steps.append(entry)
        return {
            "house_id": self.house_id,
            "house_source": self.house_source,
            "start_room": self.start_room,
            "target": self.target,
            "scenario": self.scenario.value,
            "method": self.method.value,
            "config": asdict(self.config),
            "outcome": self.outcome.value,
            "reason": self.reason,
            "found": self.found,
            "leaves_visited": list(self.leaves_visited),
            "leaf_steps": self.leaf_steps,
            "astar_distance_m": self.astar_distance_m,
            "graph_distance_m": self.graph_distance_m,
            "oracle_graph_m": num(self.oracle_graph_m),
            "oracle_astar_m": num(self.oracle_astar_m),
            "planning_times_s": list(self.planning_times_s),
            "steps": steps,
        }


StepCallback = Callable[[Step], None]
