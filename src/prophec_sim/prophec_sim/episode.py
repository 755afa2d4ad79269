"""Run one object-search episode without ROS: house, problem, method -> result record.

This is the reference loop that the ROS node suite must reproduce decision for decision: the
planner sees only ``World.observed``; decision ``k`` is planned with ``decision_index=k``; the robot
stands at the last checked leaf (the start room at first); tried = checked (or unreachable) leaves.
A* distances are measured on the occupancy grid between stand points; graph distances over the
ground-truth scene graph.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_planner.decision import (
    NoCandidateLeaves,
    SearchPlanner,
    SearchState,
    observed_target_container,
)
from prophec_planner.factory import make_planner

from prophec_sim.generator import DEFAULT_HOUSE_SEED
from prophec_sim.navigation import plan_path, plan_paths_from
from prophec_sim.world import World

log = logging.getLogger(__name__)

#: Default target word of the demo and CLI.
DEFAULT_TARGET = "laptop"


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


def oracle_distances(house: House, start_room: str, containers: Sequence[str]) -> tuple[float, float]:
    """Graph and A* distance from the start straight to the nearest true container of the target."""
    if not containers:
        return math.inf, math.inf
    start = house.graph.node(start_room).stand_point
    graph_m = min(house.graph.distance(start_room, c) for c in containers)
    goals = [house.graph.node(c).stand_point for c in containers]
    astar_m = min(r.length_m for r in plan_paths_from(house.grid, start, goals))
    return graph_m, astar_m


def run_episode(
    house: House,
    problem: Problem,
    method: Method,
    config: PlannerConfig = PlannerConfig(),
    link_model: LinkModel | None = None,
    planner: SearchPlanner | None = None,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    """Search for ``problem.target`` until found, exhausted, or ``config.max_decisions`` decisions."""
    world = World(house, problem.scenario, problem.start_room, problem.target)
    planner = planner or make_planner(method, config, link_model)
    oracle_graph_m, oracle_astar_m = oracle_distances(house, problem.start_room, world.target_containers())
    steps: list[Step] = []
    tried: set[str] = set()
    robot_node = problem.start_room
    outcome, reason = EpisodeState.FAILED, f"step limit of {config.max_decisions} decisions reached"
    visible_at = observed_target_container(world.observed, problem.target)
    for index in range(0 if visible_at else config.max_decisions):
        state = SearchState(world.observed, robot_node, problem.target, frozenset(tried), index)
        try:
            decision = planner.decide(state)
        except NoCandidateLeaves:
            outcome, reason = EpisodeState.EXHAUSTED, "no untried leaf remains"
            break
        start = house.graph.node(robot_node).stand_point
        goal = house.graph.node(decision.leaf).stand_point
        path = plan_path(house.grid, start, goal)
        tried.add(decision.leaf)
        if path.ok:
            reveal = world.check(decision.leaf)
            robot_node = decision.leaf
            step = Step(
                index=index,
                leaf=decision.leaf,
                reached=True,
                found=reveal.found,
                revealed=reveal.revealed_ids,
                astar_m=path.length_m,
                graph_m=house.graph.distance(state.robot_node, decision.leaf),
                planning_time_s=decision.planning_time_s,
                path=path.points,
                decision=decision.to_dict(),
            )
        else:
            log.warning("decision %d: %s is unreachable (%s); marked tried", index, decision.leaf, path.reason)
            step = Step(index, decision.leaf, False, False, (), math.inf, math.inf, decision.planning_time_s,
                        (), decision.to_dict())
        steps.append(step)
        if on_step is not None:
            on_step(step)
        if step.found:
            outcome, reason = EpisodeState.FOUND, f"{problem.target} found at {decision.leaf}"
            break
    if visible_at:
        outcome, reason = EpisodeState.FOUND, f"{problem.target} found at {visible_at} (visible at the start)"
    return EpisodeResult(
        house_id=house.id,
        house_source=house.source,
        start_room=problem.start_room,
        target=problem.target,
        scenario=problem.scenario,
        method=method,
        config=config,
        outcome=outcome,
        reason=reason,
        steps=tuple(steps),
        oracle_graph_m=oracle_graph_m,
        oracle_astar_m=oracle_astar_m,
    )


# -- command line --------------------------------------------------------------------------------


def load_house_from_args(seed: int | None, dataset_file: str | None) -> House:
    """The house named on a command line: a data-set file, else a generated house (default seed)."""
    if dataset_file:
        from prophec_msgs_py.dataset import load_house

        return load_house(Path(dataset_file))
    from prophec_sim.generator import generate_house

    return generate_house(DEFAULT_HOUSE_SEED if seed is None else seed)


def default_start_room(house: House) -> str:
    """First room in node order: deterministic, and the living room in most data-set houses."""
    rooms = house.rooms()
    if not rooms:
        raise ValueError(f"house {house.id} has no rooms")
    return rooms[0]


def add_problem_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by the episode CLI and the demo."""
    parser.add_argument("--house-seed", type=int, default=None, help=f"generated house seed (default {DEFAULT_HOUSE_SEED})")
    parser.add_argument("--dataset-file", default=None, help="a data-set house_NNNN.json instead of a generated house")
    parser.add_argument("--start-room", default=None, help="start room id (default: the first room)")
    parser.add_argument("--target", default=DEFAULT_TARGET, help="object type to find")
    parser.add_argument("--scenario", default=Scenario.PARTIALLY_OBSERVED.value, choices=[s.value for s in Scenario])
    parser.add_argument("--method", default=Method.PROPHEC_MD.value, choices=[m.value for m in Method])
    defaults = PlannerConfig()
    for f in fields(PlannerConfig):
        parser.add_argument(
            f"--{f.name.replace('_', '-')}", type=type(getattr(defaults, f.name)), default=getattr(defaults, f.name),
            help=f"planner parameter {f.name} (default {getattr(defaults, f.name)})",
        )


def config_from_args(args: argparse.Namespace) -> PlannerConfig:
    return PlannerConfig(**{f.name: getattr(args, f.name) for f in fields(PlannerConfig)})


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run one prophec search episode without ROS.")
    add_problem_arguments(parser)
    parser.add_argument("--out-json", default=None, help="write the result record here")
    parser.add_argument("--out-png", default=None, help="draw the episode here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        house = load_house_from_args(args.house_seed, args.dataset_file)
        config = config_from_args(args)
        problem = Problem(args.start_room or default_start_room(house), args.target, Scenario(args.scenario))
    except (ValueError, OSError) as err:
        parser.exit(2, f"episode: {err}\n")

    def report(step: Step) -> None:
        log.info(
            "decision %d: go to %s (%.2f m A*, planned in %.1f ms) -> %s",
            step.index, step.leaf, step.astar_m, 1e3 * step.planning_time_s,
            "FOUND" if step.found else ("unreachable" if not step.reached else "not here"),
        )

    started = time.perf_counter()
    result = run_episode(house, problem, Method(args.method), config, on_step=report)
    log.info(
        "%s: %s after %d leaf steps, %.2f m A* (oracle %.2f m), %.2f s",
        result.outcome.value, result.reason, result.leaf_steps, result.astar_distance_m,
        result.oracle_astar_m, time.perf_counter() - started,
    )
    if args.out_json:
        Path(args.out_json).write_text(json.dumps(result.to_dict(with_paths=True), indent=1), encoding="utf-8")
    if args.out_png:
        from prophec_sim.drawing import draw_episode

        draw_episode(house, result, Path(args.out_png))
    return 0


if __name__ == "__main__":
    sys.exit(main())
