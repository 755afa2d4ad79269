"""Run one object-search episode without ROS: house, problem, method -> result record.

This is the reference loop that the ROS node suite must reproduce decision for decision: the
planner sees only ``World.observed``; decision ``k`` is planned with ``decision_index=k``; the robot
stands at the last checked leaf (the start room at first); tried = checked (or unreachable) leaves.
A* distances are measured on the occupancy grid between stand points (in a multi-floor building: A*
per floor plus the stairs/lift costs, ``world.building_navigation``); graph distances over the
ground-truth scene graph. A house without a grid (imported from Spark-DSG) has no A*: its "A*"
figures are the scene-graph shortest-path distances.

Maps: every decision gets the floor plans the sim publishes for the house (``SearchState.maps``,
``PlannerMaps.from_house``: the grid, or one grid per floor of a building), the maps the planner node
assembles from the map topics; a house without a grid gets none, and the planners measure on the
scene graph (said once per house in the log).

Experience: with an ``experience`` store the episode is recorded as it runs (``ExperienceRecorder``:
the start's explored containers, then every check's, each committed at once; the episode counts once
it finishes), whatever the method; an experience method's prior reads the same store, for this house
(its memory) at ``now_s`` (seconds on the store's clock; None: no time decay, records at 0 s).
The planner node does the same from the observed graph, so the same store gives the same decisions.
"""

from __future__ import annotations

import logging
import math
import dataclasses
from collections.abc import Sequence

from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig
from prophec_planner.experience.prior import ExperiencePrior
from prophec_planner.experience.recorder import ExperienceRecorder
from prophec_planner.experience.store import ExperienceStore
from prophec_planner.decision import (
    NoCandidateLeaves,
    SearchPlanner,
    SearchState,
    observed_target_container,
)
from prophec_planner import methods
from prophec_planner.factory import load_planner_models, make_planner
from prophec_planner.planner_maps import PlannerMaps

from prophec_sim.episode.record import EpisodeResult, Problem, Step, StepCallback
from prophec_sim.world.household import World
from prophec_sim.world.building_navigation import plan_route, route_costs_from
from prophec_sim.world.navigation import PathMemo

log = logging.getLogger(__name__)

#: Houses whose missing occupancy grid was already logged (one line per house, not per episode).
_MAPLESS_SAID: set[str] = set()


def planner_maps(house: House) -> PlannerMaps | None:
    """The maps a decision on ``house`` gets (``PlannerMaps.from_house``); a house without a grid
    (a Hydra graph without occupancy) gets None, said once per house."""
    maps = PlannerMaps.from_house(house)
    if maps is None and house.id not in _MAPLESS_SAID:
        _MAPLESS_SAID.add(house.id)
        log.info("house %s has no occupancy grid: the planners measure on the scene graph", house.id)
    return maps


#: Default target word of the demo and CLI.
DEFAULT_TARGET = "laptop"
#: Default method of the demo and CLI (``prophec_planner.methods.DEFAULT_METHOD``, which the planner
#: node preloads the prior of).
DEFAULT_METHOD = methods.DEFAULT_METHOD


def oracle_distances(
    house: House, start_room: str, containers: Sequence[str], paths: PathMemo | None = None
) -> tuple[float, float]:
    """Graph and A* distance from the start straight to the nearest true container of the target.

    ``paths``: a memo of a one-floor house's grid to reuse (the evaluation shares one per house)."""
    if not containers:
        return math.inf, math.inf
    graph_m = min(house.graph.distance(start_room, c) for c in containers)
    astar_m = min(route_costs_from(house, start_room, containers, paths))
    return graph_m, astar_m


def run_episode(
    house: House,
    problem: Problem,
    method: Method,
    config: PlannerConfig = PlannerConfig(),
    link_model: LinkModel | None = None,
    planner: SearchPlanner | None = None,
    on_step: StepCallback | None = None,
    paths: PathMemo | None = None,
    experience: ExperienceStore | None = None,
    now_s: float | None = None,
    episode_id: str = "",
) -> EpisodeResult:
    """Search for ``problem.target`` until found, exhausted, or ``config.max_decisions`` decisions.

    ``paths``: a ``PathMemo`` of ``house.grid`` shared between episodes of the house (A* once per pair).
    ``experience``, ``now_s``, ``episode_id`` (its name in the store; default house:target:seed): the
    module docstring."""
    world = World(house, problem.scenario, problem.start_room, problem.target)
    planner = planner or make_planner(method, config, link_model, store=experience, home_id=house.id)
    prior = getattr(planner, "prior", None)
    if isinstance(prior, ExperiencePrior):
        prior.start_episode(house.id, now_s)
    recorder = None
    record_s = 0.0 if now_s is None else float(now_s)
    if experience is not None and not experience.read_only:
        recorder = ExperienceRecorder(experience, house.id)
        recorder.begin(episode_id or f"{house.id}:{problem.target}:{config.seed}", problem.target, record_s)
        recorder.observe(world.observed, record_s)
    if paths is not None and paths.grid is not house.grid:
        raise ValueError(f"paths: a memo of another grid than house {house.id}'s")
    if paths is None and house.grid is not None and not house.is_multi_floor:
        paths = PathMemo(house.grid)
    oracle_graph_m, oracle_astar_m = oracle_distances(house, problem.start_room, world.target_containers(), paths)
    steps: list[Step] = []
    tried: set[str] = set()
    robot_node = problem.start_room
    outcome, reason = EpisodeState.FAILED, f"step limit of {config.max_decisions} decisions reached"
    visible_at = observed_target_container(world.observed, problem.target)
    if not visible_at:
        # The model loads before the first decision's clock starts, as in the planner node: every
        # step's planning_time_s is planning, comparable with the node's.
        load_planner_models(planner)
    maps = planner_maps(house)
    for index in range(0 if visible_at else config.max_decisions):
        state = SearchState(world.observed, robot_node, problem.target, frozenset(tried), index, maps)
        try:
            decision = planner.decide(state)
        except NoCandidateLeaves:
            outcome, reason = EpisodeState.EXHAUSTED, "no untried leaf remains"
            break
        path = plan_route(house, robot_node, decision.leaf, paths)
        tried.add(decision.leaf)
        if path.ok:
            reveal = world.check(decision.leaf)
            robot_node = decision.leaf
            if recorder is not None:
                recorder.observe(world.observed, record_s)
            step = Step(
                index=index,
                leaf=decision.leaf,
                reached=True,
                found=reveal.found,
                revealed=reveal.revealed_ids,
                astar_m=path.cost_m,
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
    if recorder is not None:
        recorder.finish(outcome.value, record_s)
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


def record_of_steps(
    house: House,
    problem: Problem,
    method: Method,
    config: PlannerConfig,
    outcome: EpisodeState,
    reason: str,
    steps: Sequence[Step],
) -> EpisodeResult:
    """The record ``run_episode`` writes, for steps decided and driven elsewhere (the ROS nodes).

    Why: one record format. The nodes report leaves, reveals and A* metres; the graph distance of each
    step (from the last reached leaf, the start room at first) and the oracle distances are filled in
    exactly as ``run_episode`` computes them, so the same decisions give the same record.
    """
    world = World(house, problem.scenario, problem.start_room, problem.target)
    oracle_graph_m, oracle_astar_m = oracle_distances(house, problem.start_room, world.target_containers())
    robot_node = problem.start_room
    filled = []
    for step in steps:
        graph_m = house.graph.distance(robot_node, step.leaf) if step.reached else math.inf
        filled.append(dataclasses.replace(step, graph_m=graph_m, astar_m=step.astar_m if step.reached else math.inf))
        if step.reached:
            robot_node = step.leaf
    return EpisodeResult(
        house_id=house.id, house_source=house.source, start_room=problem.start_room, target=problem.target,
        scenario=problem.scenario, method=method, config=config, outcome=outcome, reason=reason,
        steps=tuple(filled), oracle_graph_m=oracle_graph_m, oracle_astar_m=oracle_astar_m,
    )
