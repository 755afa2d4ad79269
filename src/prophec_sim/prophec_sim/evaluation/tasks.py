"""One evaluation episode in a worker process: the worker's start-up (models loaded once), the
prior's optimal bound of a layout, and the CSV row of one (problem, scenario, method).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import signal
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, LeafRule, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_sim.evaluation.bounds import (
    BoundInterval,
    bounded_expected_distance,
    expected_cost,
    nearest_neighbour_completion,
)
from prophec_sim.evaluation.problems import (
    HOUSE_CACHE_SIZE,
    EvaluationError,
    HouseSource,
    ProblemSpec,
    _HouseCache,
)
from prophec_sim.evaluation.metric_choice import PlannerMetric, metric_planner
from prophec_sim.evaluation.results import LIST_SEPARATOR
from prophec_sim.world.navigation import PathMemo

#: Ratios with a denominator below this (metres) are not reported (a target next to the start).
RATIO_MIN_DENOMINATOR_M = 1e-6


#: A bound interval counts as the bound when (upper - lower) / upper is at most this.
BOUND_GAP_TOLERANCE = 0.02


#: Tolerance of the "DP never exceeds an order's expected cost" check (metres, float rounding).
BOUND_CHECK_TOLERANCE_M = 1e-6


BOUND_CACHE_SIZE = 64


@dataclass(frozen=True)
class LayoutBound:
    """The prior's optimal expected distance for one problem (see the module docstring)."""

    leaves: tuple[str, ...]
    belief: np.ndarray
    start_m: np.ndarray
    leaf_m: np.ndarray
    interval: BoundInterval

    @property
    def usable(self) -> bool:
        return math.isfinite(self.interval.lower_m) and self.interval.relative_gap <= BOUND_GAP_TOLERANCE

    def order_expected_m(self, visited: Sequence[str]) -> float:
        """Expected cost of the realised visiting order (completed by nearest neighbour)."""
        index = {leaf: i for i, leaf in enumerate(self.leaves)}
        prefix = [index[leaf] for leaf in visited if leaf in index]
        order = nearest_neighbour_completion(prefix, self.start_m, self.leaf_m)
        return expected_cost(order, self.belief, self.start_m, self.leaf_m)


def layout_bound(
    house: House, spec: ProblemSpec, prior: Any, temperature: float, max_leaves: int, rule: LeafRule = LeafRule.PAPER
) -> LayoutBound:
    """Belief of ``prior`` over the layout's candidate leaves (under the planners' ``rule``) and the
    optimal expected distance."""
    from prophec_planner.priors import softmax_belief

    from prophec_sim.world.household import World

    layout = World(house, Scenario.FULLY_KNOWN, spec.start_room, spec.target).observed
    leaves = layout.candidate_leaves(rule)
    if not leaves:
        raise EvaluationError(f"{spec.problem_id}: house {spec.house_id} has no container besides the start room")
    belief = softmax_belief(np.asarray(prior.logits(layout, list(leaves), spec.target), dtype=float), temperature)
    ids, matrix = house.graph.distance_matrix()
    position = {nid: i for i, nid in enumerate(ids)}
    cols = np.array([position[leaf] for leaf in leaves])
    start_m = np.asarray(matrix[position[spec.start_room], cols], dtype=float)
    leaf_m = np.asarray(matrix[np.ix_(cols, cols)], dtype=float)
    interval = bounded_expected_distance(belief, start_m, leaf_m, max_leaves)
    return LayoutBound(tuple(leaves), belief, start_m, leaf_m, interval)


@dataclass
class _WorkerState:
    source: HouseSource
    base_config: PlannerConfig
    bound_max_leaves: int
    link_model: LinkModel
    priors: dict[tuple[str, str], Any]  # (link model source, prior kind) -> prior
    houses: _HouseCache
    metric: PlannerMetric
    bounds: OrderedDict[tuple[str, str], LayoutBound] = field(default_factory=OrderedDict)
    paths: OrderedDict[str, PathMemo] = field(default_factory=OrderedDict)  # per house ref, LRU


_STATE: _WorkerState | None = None


def _warm_up(prior: Any, target: str) -> None:
    """One logits call on a two-node graph: loads (and self-checks) a language prior's model now, not mid-run."""
    graph = SceneGraph(
        [Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)), Node("kitchen0", NodeClass.ROOM, "kitchen", (1.0, 1.0))],
        [Edge("house", "kitchen0", Relation.CONTAINS)],
    )
    prior.logits(graph, ["kitchen0"], target)


def init_worker(
    source: HouseSource, base_config: PlannerConfig, bound_max_leaves: int, methods: Sequence[str], log_level: int,
    metric: PlannerMetric = PlannerMetric.OWN,
) -> None:
    """Process initialiser: link model, the priors the methods need (models loaded once), caches;
    ``metric``: what the hallucinating planners measure travel with (``evaluation.metric_choice``)."""
    global _STATE
    from prophec_planner.methods import prior_for_method
    from prophec_planner.priors import make_prior

    if multiprocessing.parent_process() is not None:  # a pool worker: its logging is unconfigured
        logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
        # Ctrl-C reaches the whole process group: the parent alone handles it (it stops the workers);
        # a worker interrupted mid-task left the pool's exit hanging.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    link_model = source.link_model()
    priors: dict[tuple[str, str], Any] = {}
    for method in methods:
        kind = prior_for_method(Method(method))
        if (link_model.source, kind.value) not in priors:
            prior = priors[(link_model.source, kind.value)] = make_prior(kind, link_model, base_config.similarity_scale)
            _warm_up(prior, sorted(link_model.object_types)[0])
    _STATE = _WorkerState(source, base_config, bound_max_leaves, link_model, priors, _HouseCache(source),
                          PlannerMetric(metric))


def _prior_for(state: _WorkerState, link_model: LinkModel, kind: str) -> Any:
    """The bound's prior of ``kind`` under ``link_model`` (a building's own model is made on first use)."""
    from prophec_planner.priors import make_prior

    key = (link_model.source, kind)
    prior = state.priors.get(key)
    if prior is None:
        prior = state.priors[key] = make_prior(kind, link_model, state.base_config.similarity_scale)
    return prior


def _bound_for(state: _WorkerState, house: House, spec: ProblemSpec, kind: str, link_model: LinkModel) -> LayoutBound:
    key = (spec.problem_id, kind)
    bound = state.bounds.get(key)
    if bound is None:
        config = state.base_config
        prior = _prior_for(state, link_model, kind)
        bound = layout_bound(house, spec, prior, config.temperature, state.bound_max_leaves, config.leaf_rule)
        state.bounds[key] = bound
        while len(state.bounds) > BOUND_CACHE_SIZE:
            state.bounds.popitem(last=False)
    return bound


def _paths_for(state: _WorkerState, ref: str, house: House) -> PathMemo:
    """The house's A* memo: every method and scenario of a problem shares its paths."""
    memo = state.paths.get(ref)
    if memo is None or memo.grid is not house.grid:
        memo = state.paths[ref] = PathMemo(house.grid)
        while len(state.paths) > HOUSE_CACHE_SIZE:
            state.paths.popitem(last=False)
    else:
        state.paths.move_to_end(ref)
    return memo


def _ratio(numerator: float, denominator: float) -> float:
    if not (math.isfinite(numerator) and math.isfinite(denominator)) or denominator < RATIO_MIN_DENOMINATOR_M:
        return math.nan
    return numerator / denominator


def run_task(spec: ProblemSpec, scenario: str, method: str) -> dict[str, Any]:
    """Run one (problem, scenario, method) episode and its bound; returns the CSV row (typed values)."""
    from prophec_planner.methods import prior_for_method

    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    state = _STATE
    if state is None:
        raise EvaluationError("run_task called in a process without init_worker")
    started = time.perf_counter()
    house = state.houses.get(spec.house_ref)
    link_model = state.source.link_model_of(house)
    config = replace(state.base_config, seed=spec.seed)
    result = run_episode(
        house, Problem(spec.start_room, spec.target, Scenario(scenario)), Method(method), config, link_model,
        planner=metric_planner(Method(method), config, link_model, state.metric),
        paths=_paths_for(state, spec.house_ref, house),
    )
    episode_s = time.perf_counter() - started
    bound = _bound_for(state, house, spec, prior_for_method(Method(method)).value, link_model)
    visited = [s.leaf for s in result.steps if s.reached]
    order_m = bound.order_expected_m(visited)
    times_ms = np.asarray(result.planning_times_s, dtype=float) * 1e3
    found = result.found
    interval = bound.interval
    lower = interval.lower_m if bound.usable else math.nan
    return {
        "problem_id": spec.problem_id,
        "house": spec.house_id,
        "house_ref": spec.house_ref,
        "start_room": spec.start_room,
        "target": spec.target,
        "placement": spec.placement,
        "scenario": scenario,
        "method": method,
        "seed": spec.seed,
        "found": found,
        "outcome": result.outcome.value,
        "leaf_steps": result.leaf_steps,
        "astar_m": result.astar_distance_m,
        "graph_m": result.graph_distance_m,
        "oracle_graph_m": result.oracle_graph_m,
        "oracle_astar_m": result.oracle_astar_m,
        "bound_leaves": interval.leaves,
        "bound_solved_leaves": interval.solved_leaves,
        "bound_exact": interval.exact,
        "bound_lower_m": interval.lower_m,
        "bound_upper_m": interval.upper_m,
        "bound_dropped_mass": interval.dropped_mass,
        "bound_usable": bound.usable,
        "order_expected_m": order_m,
        "ratio_oracle_astar": _ratio(result.astar_distance_m, result.oracle_astar_m) if found else math.nan,
        "ratio_oracle_graph": _ratio(result.graph_distance_m, result.oracle_graph_m) if found else math.nan,
        "ratio_bound": _ratio(result.graph_distance_m, lower) if found else math.nan,
        "ratio_order_bound": _ratio(order_m, lower),
        "decisions": len(times_ms),
        "planning_median_ms": float(np.median(times_ms)) if times_ms.size else math.nan,
        "planning_p95_ms": float(np.percentile(times_ms, 95)) if times_ms.size else math.nan,
        "episode_s": episode_s,
        "leaves_visited": LIST_SEPARATOR.join(result.leaves_visited),
        "planning_ms": LIST_SEPARATOR.join(f"{t:.3f}" for t in times_ms),
    }


def run_batch(batch: Sequence[tuple[ProblemSpec, str, str]]) -> list[tuple[dict[str, Any] | None, str]]:
    """Episodes of one problem in this worker, back to back (they share its house, A* memo and bound).

    Per task (row, "") or (None, why it failed): one broken episode must not lose the others."""
    out: list[tuple[dict[str, Any] | None, str]] = []
    for spec, scenario, method in batch:
        try:
            out.append((run_task(spec, scenario, method), ""))
        except Exception as err:  # reported by the harness with the task's name
            out.append((None, f"{type(err).__name__}: {err}"))
    return out
