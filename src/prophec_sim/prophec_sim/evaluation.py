"""The paper's evaluation: every method on the same seeded object-search problems, two scenarios.

Protocol (one master seed makes the whole run reproduce):

* **Problems.** Problem ``i`` is drawn from its own stream ``SeedSequence([seed, i])``, so the first N
  problems do not depend on how many are asked for (a run can be extended). A draw picks a house of
  the source (data-set files, or generator seeds ``0 .. house_pool-1``), a start room, and a target
  object type present in the house but not lying directly in the start room (it must not be visible
  at the start), whose nearest container is reachable by A* from the start (else the draw is
  repeated). The same problems are used in both scenarios and by every method (paired comparisons).
  The planner seed of the problem (``PlannerConfig.seed``) comes from the same stream and is written
  into the CSV.
* **Episodes** run through ``prophec_sim.episode.run_episode`` (the reference loop the ROS nodes
  reproduce) until the target is observed, with the paper's parameters (``PlannerConfig`` defaults:
  horizon 3, 50 trajectories, 10 hallucinations).
* **Bounds.** The *oracle* distance goes straight to the nearest true container. The *prior's optimal
  bound* is the smallest expected distance achievable by a robot that knows the layout (every room
  and furniture piece: the fully known start, in BOTH scenarios, because the partially observed robot
  does not know the full leaf set and no order over unknown leaves can be scored) but not the
  object: belief = ``softmax_belief(prior logits on the layout graph, temperature)`` over the
  candidate leaves (all containers but the explored start room), minimised over visiting orders by
  the exact programme of ``prophec_sim.bounds`` (metric: the ground-truth scene-graph distance,
  ``SceneGraph.distance_matrix``, the metric of the episode's ``graph_distance_m``). Above
  ``bound_max_leaves`` leaves it is a certified interval; a ratio is reported only when the
  interval's relative gap is at most ``BOUND_GAP_TOLERANCE`` (exact instances have gap 0).
* **Ratios** (found episodes only): realised A* distance / oracle A* distance; realised scene-graph
  distance / bound; and the expected cost (under the same belief) of the method's realised visiting
  order, completed by nearest neighbour, / bound: the DP can never exceed that expected cost (checked
  and reported).

Outputs in ``--out``: ``episodes.csv`` (one row per episode, appended as episodes finish: an
interrupted run resumes by skipping (problem, scenario, method) rows already there), ``problems.csv``,
``run.json`` (what the run was; a resume must match it), ``summary.md`` + ``summary.json`` (per
scenario: success rate, leaf steps, distance, ratios with seeded percentile-bootstrap 95% confidence
intervals, decision times), and PNG figures: leaf-step histograms per method (paper fig. 5) and leaf
steps against distance with a linear fit per method (paper fig. 6).

Parallelism: a ``ProcessPoolExecutor`` (spawned workers); each worker loads the link model and the
spaCy models its methods need once, in its initialiser, and keeps small per-process caches of houses
and bounds.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import multiprocessing
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_sim.bounds import (
    DEFAULT_MAX_LEAVES,
    HARD_MAX_LEAVES,
    BoundInterval,
    bounded_expected_distance,
    expected_cost,
    nearest_neighbour_completion,
)

LOG = logging.getLogger(__name__)

#: The paper's methods, in table order.
DEFAULT_METHODS: tuple[Method, ...] = (
    Method.RANDOM,
    Method.GREEDY_DOMAIN,
    Method.GREEDY_LANG_SM,
    Method.GREEDY_LANG_MD,
    Method.PROPHEC_SM,
    Method.PROPHEC_MD,
)
DEFAULT_SCENARIOS: tuple[Scenario, ...] = (Scenario.FULLY_KNOWN, Scenario.PARTIALLY_OBSERVED)
#: Problems per scenario (the paper's count).
DEFAULT_PROBLEMS = 250
#: Generated houses are drawn from generator seeds 0 .. pool-1 (as many as the data set has houses).
DEFAULT_HOUSE_POOL = 700
DEFAULT_OUT_DIR = Path("out/evaluation")
#: Bootstrap resamples per confidence interval, and the interval's coverage.
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE_LEVEL = 0.95
#: Draws per problem before the source is declared unable to give a valid problem.
MAX_PROBLEM_DRAWS = 200
#: Ratios with a denominator below this (metres) are not reported (a target next to the start).
RATIO_MIN_DENOMINATOR_M = 1e-6
#: A bound interval counts as the bound when (upper - lower) / upper is at most this.
BOUND_GAP_TOLERANCE = 0.02
#: Tolerance of the "DP never exceeds an order's expected cost" check (metres, float rounding).
BOUND_CHECK_TOLERANCE_M = 1e-6
#: Houses and bounds kept per worker process (tasks of one problem run back to back).
HOUSE_CACHE_SIZE = 8
BOUND_CACHE_SIZE = 64
#: Output file names.
EPISODES_CSV = "episodes.csv"
PROBLEMS_CSV = "problems.csv"
MANIFEST_JSON = "run.json"
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"
#: Version of the run manifest and CSV layout (a resume refuses other versions).
RUN_FORMAT = "prophec-evaluation/1"
#: Joins lists inside one CSV cell.
LIST_SEPARATOR = ";"

CSV_FIELDS: tuple[str, ...] = (
    "problem_id", "house", "house_ref", "start_room", "target", "scenario", "method", "seed",
    "found", "outcome", "leaf_steps", "astar_m", "graph_m", "oracle_graph_m", "oracle_astar_m",
    "bound_leaves", "bound_solved_leaves", "bound_exact", "bound_lower_m", "bound_upper_m",
    "bound_dropped_mass", "bound_usable", "order_expected_m",
    "ratio_oracle_astar", "ratio_oracle_graph", "ratio_bound", "ratio_order_bound",
    "decisions", "planning_median_ms", "planning_p95_ms", "episode_s", "leaves_visited", "planning_ms",
)
#: Columns that legitimately differ between two runs of the same (problem, method) (timings).
TIMING_FIELDS = frozenset({"planning_median_ms", "planning_p95_ms", "episode_s", "planning_ms"})

TaskKey = tuple[str, str, str]  # (problem_id, scenario, method)


class EvaluationError(ValueError):
    """Bad evaluation input (options, houses source, a CSV that does not match the run)."""


# -- houses source ---------------------------------------------------------------------------------

GENERATOR_PREFIX = "generator:"


@dataclass(frozen=True)
class HouseSource:
    """Where problems' houses come from: a data-set folder, or generator seeds 0 .. pool-1."""

    dataset_dir: Path | None = None
    pool: int = DEFAULT_HOUSE_POOL

    def __post_init__(self) -> None:
        if self.dataset_dir is None and (not isinstance(self.pool, int) or self.pool < 1):
            raise EvaluationError(f"house pool: {self.pool!r} must be a whole number >= 1")

    def refs(self) -> tuple[str, ...]:
        """House references, in a fixed order: data-set file names or ``generator:<seed>``."""
        if self.dataset_dir is None:
            return tuple(f"{GENERATOR_PREFIX}{seed}" for seed in range(self.pool))
        from prophec_msgs_py.dataset import list_houses

        files = list_houses(self.dataset_dir)
        if not files:
            raise EvaluationError(f"data set {self.dataset_dir}: no house_NNNN.json files")
        return tuple(p.name for p in files)

    def load(self, ref: str) -> House:
        if ref.startswith(GENERATOR_PREFIX):
            from prophec_sim.generator import generate_house

            try:
                seed = int(ref[len(GENERATOR_PREFIX):])
            except ValueError:
                raise EvaluationError(f"house reference {ref!r}: expected generator:<seed>") from None
            return generate_house(seed)
        if self.dataset_dir is None:
            raise EvaluationError(f"house reference {ref!r} names a data-set file but no --dataset is given")
        from prophec_msgs_py.dataset import load_house

        return load_house(Path(self.dataset_dir) / ref, dataset_dir=self.dataset_dir)

    def describe(self) -> dict[str, Any]:
        if self.dataset_dir is None:
            return {"kind": "generator", "pool": self.pool}
        return {"kind": "dataset", "dir": str(Path(self.dataset_dir).resolve())}


class _HouseCache:
    """A few recently used houses (problems of one house run back to back)."""

    def __init__(self, source: HouseSource, size: int = HOUSE_CACHE_SIZE) -> None:
        self.source = source
        self.size = size
        self._houses: OrderedDict[str, House] = OrderedDict()

    def get(self, ref: str) -> House:
        house = self._houses.get(ref)
        if house is None:
            house = self._houses[ref] = self.source.load(ref)
            while len(self._houses) > self.size:
                self._houses.popitem(last=False)
        else:
            self._houses.move_to_end(ref)
        return house


# -- problems ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProblemSpec:
    """One problem, shared by both scenarios and every method."""

    problem_id: str
    index: int
    house_ref: str
    house_id: str
    start_room: str
    target: str
    seed: int


def problem_id(index: int) -> str:
    return f"p{index:04d}"


def target_containers(graph: SceneGraph, target: str) -> tuple[str, ...]:
    """Ground truth: the containers holding an object of type ``target`` (graph order)."""
    found: dict[str, None] = {}
    for node in graph.of_class(NodeClass.OBJECT):
        if node.label == target:
            parent = graph.parent(node.id)
            if parent is not None:
                found[parent] = None
    return tuple(found)


def candidate_targets(house: House, start_room: str) -> tuple[str, ...]:
    """Object types present in the house except those lying directly in the start room (visible at start)."""
    graph = house.graph
    visible = {graph.node(c).label for c in graph.children(start_room) if graph.node(c).node_class is NodeClass.OBJECT}
    return tuple(t for t in house.object_types() if t not in visible)


def sample_problems(source: HouseSource, count: int, seed: int) -> list[ProblemSpec]:
    """The first ``count`` problems of master ``seed`` (problem i depends on (seed, i) only)."""
    from prophec_sim.episode import oracle_distances

    if not isinstance(count, int) or count < 0:
        raise EvaluationError(f"problems: {count!r} must be a whole number >= 0")
    refs = source.refs()
    houses = _HouseCache(source)
    problems = []
    for index in range(count):
        draw_stream, seed_stream = np.random.SeedSequence([seed, index]).spawn(2)
        rng = np.random.default_rng(draw_stream)
        planner_seed = int(seed_stream.generate_state(1, np.uint64)[0] >> np.uint64(1))  # < 2^63
        for _ in range(MAX_PROBLEM_DRAWS):
            ref = refs[int(rng.integers(len(refs)))]
            house = houses.get(ref)
            rooms = house.rooms()
            if not rooms:
                continue
            start = rooms[int(rng.integers(len(rooms)))]
            targets = candidate_targets(house, start)
            if not targets:
                continue
            target = targets[int(rng.integers(len(targets)))]
            _, astar_m = oracle_distances(house, start, target_containers(house.graph, target))
            if not math.isfinite(astar_m):
                LOG.debug("problem %d: %s in %s unreachable from %s; drawing again", index, target, ref, start)
                continue
            problems.append(ProblemSpec(problem_id(index), index, ref, house.id, start, target, planner_seed))
            break
        else:
            raise EvaluationError(f"problem {index}: no valid problem in {MAX_PROBLEM_DRAWS} draws from {source.describe()}")
    return problems


# -- the bound under a prior ------------------------------------------------------------------------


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


def layout_bound(house: House, spec: ProblemSpec, prior: Any, temperature: float, max_leaves: int) -> LayoutBound:
    """Belief of ``prior`` over the layout's candidate leaves and the optimal expected distance."""
    from prophec_planner.priors import softmax_belief

    from prophec_sim.world import World

    layout = World(house, Scenario.FULLY_KNOWN, spec.start_room, spec.target).observed
    leaves = layout.candidate_leaves()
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


# -- one episode (runs in a worker) ------------------------------------------------------------------


@dataclass
class _WorkerState:
    source: HouseSource
    base_config: PlannerConfig
    bound_max_leaves: int
    link_model: LinkModel
    priors: dict[str, Any]
    houses: _HouseCache
    bounds: OrderedDict[tuple[str, str], LayoutBound] = field(default_factory=OrderedDict)


_STATE: _WorkerState | None = None


def _warm_up(prior: Any, target: str) -> None:
    """One logits call on a two-node graph: loads a language prior's spaCy model now, not mid-run."""
    graph = SceneGraph(
        [Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)), Node("kitchen0", NodeClass.ROOM, "kitchen", (1.0, 1.0))],
        [Edge("house", "kitchen0", Relation.CONTAINS)],
    )
    prior.logits(graph, ["kitchen0"], target)


def init_worker(
    source: HouseSource, base_config: PlannerConfig, bound_max_leaves: int, methods: Sequence[str], log_level: int
) -> None:
    """Process initialiser: link model, the priors the methods need (models loaded once), caches."""
    global _STATE
    from prophec_planner.priors import make_prior, prior_for_method

    if multiprocessing.parent_process() is not None:  # a pool worker: its logging is unconfigured
        logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    link_model = default_link_model()
    priors: dict[str, Any] = {}
    for method in methods:
        kind = prior_for_method(Method(method))
        if kind.value not in priors:
            priors[kind.value] = make_prior(kind, link_model, base_config.similarity_scale)
            _warm_up(priors[kind.value], sorted(link_model.object_types)[0])
    _STATE = _WorkerState(source, base_config, bound_max_leaves, link_model, priors, _HouseCache(source))


def _bound_for(state: _WorkerState, house: House, spec: ProblemSpec, kind: str) -> LayoutBound:
    key = (spec.problem_id, kind)
    bound = state.bounds.get(key)
    if bound is None:
        bound = layout_bound(house, spec, state.priors[kind], state.base_config.temperature, state.bound_max_leaves)
        state.bounds[key] = bound
        while len(state.bounds) > BOUND_CACHE_SIZE:
            state.bounds.popitem(last=False)
    return bound


def _ratio(numerator: float, denominator: float) -> float:
    if not (math.isfinite(numerator) and math.isfinite(denominator)) or denominator < RATIO_MIN_DENOMINATOR_M:
        return math.nan
    return numerator / denominator


def run_task(spec: ProblemSpec, scenario: str, method: str) -> dict[str, Any]:
    """Run one (problem, scenario, method) episode and its bound; returns the CSV row (typed values)."""
    from prophec_planner.priors import prior_for_method

    from prophec_sim.episode import Problem, run_episode

    state = _STATE
    if state is None:
        raise EvaluationError("run_task called in a process without init_worker")
    started = time.perf_counter()
    house = state.houses.get(spec.house_ref)
    config = replace(state.base_config, seed=spec.seed)
    result = run_episode(
        house, Problem(spec.start_room, spec.target, Scenario(scenario)), Method(method), config, state.link_model
    )
    episode_s = time.perf_counter() - started
    bound = _bound_for(state, house, spec, prior_for_method(Method(method)).value)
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


# -- CSV ---------------------------------------------------------------------------------------------


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)  # round-trips exactly; inf / nan parse back with float()
    return str(value)


INT_FIELDS = frozenset({"seed", "leaf_steps", "bound_leaves", "bound_solved_leaves", "decisions"})
BOOL_FIELDS = frozenset({"found", "bound_exact", "bound_usable"})
TEXT_FIELDS = frozenset(
    {"problem_id", "house", "house_ref", "start_room", "target", "scenario", "method", "outcome",
     "leaves_visited", "planning_ms"}
)


def parse_row(raw: Mapping[str, str]) -> dict[str, Any]:
    """A CSV row with its types back (ints, bools, floats incl. inf/nan)."""
    row: dict[str, Any] = {}
    for name in CSV_FIELDS:
        text = raw[name]
        if name in TEXT_FIELDS:
            row[name] = text
        elif name in INT_FIELDS:
            row[name] = int(text)
        elif name in BOOL_FIELDS:
            row[name] = text == "1"
        else:
            row[name] = float(text)
    return row


def read_episode_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Complete rows of an episodes CSV, and how many broken rows (an interrupted write) were dropped."""
    if not path.exists():
        return [], 0
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            return [], 0
        if tuple(reader.fieldnames) != CSV_FIELDS:
            raise EvaluationError(
                f"{path}: columns {reader.fieldnames} differ from this version's; start over with --fresh"
            )
        rows, broken = [], 0
        for raw in reader:
            if None in raw or any(raw.get(name) is None for name in CSV_FIELDS):
                broken += 1
                continue
            try:
                rows.append(parse_row(raw))
            except ValueError:
                broken += 1
    return rows, broken


def _write_rows(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_FIELDS)
        for row in rows:
            writer.writerow([_cell(row[name]) for name in CSV_FIELDS])
    tmp.replace(path)


def row_key(row: Mapping[str, Any]) -> TaskKey:
    return (str(row["problem_id"]), str(row["scenario"]), str(row["method"]))


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row without its timing columns (what two runs of the same task must agree on); NaN as "nan"
    so that equal rows compare equal."""
    return {
        k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items() if k not in TIMING_FIELDS
    }


# -- statistics -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """A mean with its percentile-bootstrap confidence interval (NaN when there are no values)."""

    mean: float
    low: float
    high: float
    n: int

    def text(self, digits: int = 2, scale: float = 1.0) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        m, lo, hi = (scale * v for v in (self.mean, self.low, self.high))
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def bootstrap_mean(
    values: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    resamples: int = BOOTSTRAP_RESAMPLES,
    level: float = CONFIDENCE_LEVEL,
) -> Estimate:
    """Mean and percentile-bootstrap interval of the finite values (resamples drawn from ``rng``)."""
    if not isinstance(resamples, int) or resamples < 1:
        raise EvaluationError(f"bootstrap resamples: {resamples!r} must be a whole number >= 1")
    if not 0 < level < 1:
        raise EvaluationError(f"confidence level: {level!r} must be in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return Estimate(float(x.mean()), float(low), float(high), int(x.size))


@dataclass(frozen=True)
class MethodSummary:
    scenario: str
    method: str
    episodes: int
    success: Estimate
    leaf_steps: Estimate
    median_leaf_steps: float
    distance_m: Estimate
    ratio_oracle: Estimate
    ratio_bound: Estimate
    ratio_order_bound: Estimate
    decision_median_ms: float
    decision_p95_ms: float
    bound_violations: int
    bound_checked: int


def summarise(
    rows: Sequence[Mapping[str, Any]],
    seed: int,
    resamples: int = BOOTSTRAP_RESAMPLES,
    methods: Sequence[str] | None = None,
    scenarios: Sequence[str] | None = None,
) -> list[MethodSummary]:
    """Per (scenario, method): the statistics of the summary table (bootstrap seeded per cell)."""
    scenarios = list(scenarios or dict.fromkeys(r["scenario"] for r in rows))
    methods = list(methods or dict.fromkeys(r["method"] for r in rows))
    out = []
    for si, scenario in enumerate(scenarios):
        for mi, method in enumerate(methods):
            cell = [r for r in rows if r["scenario"] == scenario and r["method"] == method]
            if not cell:
                continue
            rng = np.random.default_rng(np.random.SeedSequence([seed, si, mi]))
            found = [r for r in cell if r["found"]]

            def col(name: str, subset: Sequence[Mapping[str, Any]] = found) -> np.ndarray:
                return np.array([float(r[name]) for r in subset], dtype=float)

            times = np.array(
                [float(t) for r in cell for t in str(r["planning_ms"]).split(LIST_SEPARATOR) if t], dtype=float
            )
            checked = [r for r in cell if math.isfinite(float(r["bound_lower_m"]))]
            violations = sum(
                1 for r in checked if float(r["bound_lower_m"]) > float(r["order_expected_m"]) + BOUND_CHECK_TOLERANCE_M
            )
            out.append(
                MethodSummary(
                    scenario=scenario,
                    method=method,
                    episodes=len(cell),
                    success=bootstrap_mean(col("found", cell), rng, resamples),
                    leaf_steps=bootstrap_mean(col("leaf_steps"), rng, resamples),
                    median_leaf_steps=float(np.median(col("leaf_steps"))) if found else math.nan,
                    distance_m=bootstrap_mean(col("astar_m"), rng, resamples),
                    ratio_oracle=bootstrap_mean(col("ratio_oracle_astar"), rng, resamples),
                    ratio_bound=bootstrap_mean(col("ratio_bound"), rng, resamples),
                    ratio_order_bound=bootstrap_mean(col("ratio_order_bound", cell), rng, resamples),
                    decision_median_ms=float(np.median(times)) if times.size else math.nan,
                    decision_p95_ms=float(np.percentile(times, 95)) if times.size else math.nan,
                    bound_violations=violations,
                    bound_checked=len(checked),
                )
            )
    return out


def markdown_summary(summaries: Sequence[MethodSummary], header: Mapping[str, Any], resamples: int) -> str:
    """The summary tables (one per scenario) with the notes needed to read them."""
    lines = ["# prophec evaluation", ""]
    for key, value in header.items():
        lines.append(f"- {key}: {value}")
    lines += [
        "",
        f"Cells: mean [{int(100 * CONFIDENCE_LEVEL)}% percentile-bootstrap CI, {resamples} resamples, seeded]. "
        "Leaf steps, distance and ratios over found episodes; distance = A* path length (m). "
        "Ratio to oracle = A* distance / A* distance straight to the nearest true container. "
        "Ratio to bound = realised scene-graph distance / the prior's optimal expected scene-graph distance "
        "(robot knowing the layout, not the object; exact DP, or a certified interval with gap <= "
        f"{100 * BOUND_GAP_TOLERANCE:g}%; n = problems with a usable bound); a single realised episode can beat "
        "an expectation, so values < 1 occur. E-order / bound = expected cost under the same belief of the "
        "method's realised visiting order (completed by nearest neighbour) / bound: >= 1 by construction. "
        "Decision time: median / p95 over all decisions.",
        "",
    ]
    for scenario in dict.fromkeys(s.scenario for s in summaries):
        lines += [
            f"## {scenario}",
            "",
            "| method | episodes | success % | leaf steps | median steps | distance m | ratio to oracle "
            "| ratio to bound (n) | E-order / bound | decision ms median / p95 |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for s in (s for s in summaries if s.scenario == scenario):
            lines.append(
                f"| {s.method} | {s.episodes} | {s.success.text(1, 100.0)} | {s.leaf_steps.text()} "
                f"| {s.median_leaf_steps:g} | {s.distance_m.text()} | {s.ratio_oracle.text()} "
                f"| {s.ratio_bound.text()} ({s.ratio_bound.n}) | {s.ratio_order_bound.text()} "
                f"| {s.decision_median_ms:.2f} / {s.decision_p95_ms:.2f} |"
            )
        checked = sum(s.bound_checked for s in summaries if s.scenario == scenario)
        bad = sum(s.bound_violations for s in summaries if s.scenario == scenario)
        lines += ["", f"DP check: bound <= expected cost of the realised order in {checked - bad} of {checked} episodes.", ""]
    return "\n".join(lines)


# -- figures ------------------------------------------------------------------------------------------


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_figures(rows: Sequence[Mapping[str, Any]], methods: Sequence[str], out_dir: Path) -> list[Path]:
    """Per scenario: leaf-step histograms per method (fig. 5) and steps vs distance with fits (fig. 6)."""
    plt = _pyplot()
    written = []
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        cell = {m: [r for r in rows if r["scenario"] == scenario and r["method"] == m and r["found"]] for m in methods}
        cell = {m: v for m, v in cell.items() if v}
        if not cell:
            continue
        most = max(int(r["leaf_steps"]) for v in cell.values() for r in v)
        bins = np.arange(0.5, most + 1.5)
        fig, axes = plt.subplots(len(cell), 1, figsize=(6.4, 1.6 * len(cell) + 0.8), sharex=True, squeeze=False)
        for ax, (method, subset) in zip(axes[:, 0], cell.items()):
            steps = [int(r["leaf_steps"]) for r in subset]
            ax.hist(steps, bins=bins, color="tab:blue", edgecolor="white")
            ax.set_ylabel("episodes")
            ax.set_title(f"{method} (mean {np.mean(steps):.2f})", fontsize=9)
        axes[-1, 0].set_xlabel("leaf steps until the target is found")
        fig.suptitle(f"Leaf steps per method: {scenario}")
        fig.tight_layout()
        path = out_dir / f"leaf_steps_hist_{scenario}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        colours = plt.get_cmap("tab10")
        for i, (method, subset) in enumerate(cell.items()):
            x = np.array([float(r["leaf_steps"]) for r in subset])
            y = np.array([float(r["astar_m"]) for r in subset])
            ax.scatter(x, y, s=10, alpha=0.5, color=colours(i))
            label = method
            if np.unique(x).size >= 2:
                slope, intercept = np.polyfit(x, y, 1)
                grid = np.linspace(x.min(), x.max(), 2)
                ax.plot(grid, slope * grid + intercept, color=colours(i))
                label = f"{method}: {slope:.2f} m/step"
            ax.plot([], [], color=colours(i), marker="o", label=label)
        ax.set_xlabel("leaf steps")
        ax.set_ylabel("A* distance (m)")
        ax.set_title(f"Leaf steps against distance: {scenario}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out_dir / f"steps_vs_distance_{scenario}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


# -- the run ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EvaluationOptions:
    out_dir: Path = DEFAULT_OUT_DIR
    problems: int = DEFAULT_PROBLEMS
    methods: tuple[Method, ...] = DEFAULT_METHODS
    scenarios: tuple[Scenario, ...] = DEFAULT_SCENARIOS
    source: HouseSource = HouseSource()
    seed: int = 0
    workers: int = 1
    resume: bool = True
    bound_max_leaves: int = DEFAULT_MAX_LEAVES
    bootstrap_resamples: int = BOOTSTRAP_RESAMPLES
    config: PlannerConfig = PlannerConfig()
    progress: bool = True
    log_level: int = logging.WARNING

    def validate(self) -> EvaluationOptions:
        if not isinstance(self.workers, int) or self.workers < 1:
            raise EvaluationError(f"workers: {self.workers!r} must be a whole number >= 1")
        if not 1 <= self.bound_max_leaves <= HARD_MAX_LEAVES:
            raise EvaluationError(f"bound max leaves: {self.bound_max_leaves!r} must be in 1..{HARD_MAX_LEAVES}")
        if not self.methods or not self.scenarios:
            raise EvaluationError("need at least one method and one scenario")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise EvaluationError(f"seed: {self.seed!r} must be a whole number >= 0")
        return self

    def manifest(self) -> dict[str, Any]:
        """What a resumed run must share with the rows already written."""
        planner = asdict(self.config)
        planner.pop("seed")  # per problem
        return {
            "format": RUN_FORMAT,
            "seed": self.seed,
            "source": self.source.describe(),
            "planner": planner,
            "bound_max_leaves": self.bound_max_leaves,
        }


@dataclass
class EvaluationReport:
    rows: list[dict[str, Any]]
    summaries: list[MethodSummary]
    ran: int
    skipped: int
    errors: list[str]
    wall_s: float
    files: list[Path]


def _prepare_out(options: EvaluationOptions) -> tuple[Path, list[dict[str, Any]]]:
    out = Path(options.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / EPISODES_CSV
    manifest_path = out / MANIFEST_JSON
    manifest = options.manifest()
    if not options.resume:
        for name in (EPISODES_CSV, MANIFEST_JSON):
            (out / name).unlink(missing_ok=True)
    rows: list[dict[str, Any]] = []
    if csv_path.exists():
        if not manifest_path.exists():
            raise EvaluationError(f"{csv_path} exists without {MANIFEST_JSON}: cannot tell what it holds; use --fresh")
        previous = json.loads(manifest_path.read_text(encoding="utf-8"))
        if previous != manifest:
            raise EvaluationError(
                f"{out} holds a different run ({previous}); this run is {manifest}: use --fresh or another --out"
            )
        rows, broken = read_episode_rows(csv_path)
        seen: dict[TaskKey, dict[str, Any]] = {}
        for row in rows:
            seen.setdefault(row_key(row), row)
        if broken or len(seen) != len(rows):
            LOG.warning("%s: dropping %d broken and %d duplicate rows", csv_path, broken, len(rows) - len(seen))
        rows = list(seen.values())
        _write_rows(csv_path, rows)  # always: also ends a complete last row that lost its line break
    else:
        _write_rows(csv_path, [])
    manifest_path.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return csv_path, rows


def _check_stored(rows: Sequence[Mapping[str, Any]], problems: Sequence[ProblemSpec]) -> None:
    by_id = {p.problem_id: p for p in problems}
    for row in rows:
        spec = by_id.get(row["problem_id"])
        if spec is None:
            continue
        stored = (row["house_ref"], row["start_room"], row["target"], row["seed"])
        wanted = (spec.house_ref, spec.start_room, spec.target, spec.seed)
        if stored != wanted:
            raise EvaluationError(
                f"{row['problem_id']}: stored row {stored} differs from the sampled problem {wanted}; use --fresh"
            )


def _write_problems(path: Path, problems: Sequence[ProblemSpec]) -> None:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        names = [f.name for f in ProblemSpec.__dataclass_fields__.values()]
        writer.writerow(names)
        for spec in problems:
            writer.writerow([getattr(spec, n) for n in names])


Task = tuple[ProblemSpec, str, str]


def _execute(
    tasks: Sequence[Task],
    options: EvaluationOptions,
    on_row: Callable[[dict[str, Any]], None],
    errors: list[str],
) -> None:
    """Run the tasks (in-process for one worker, else in a spawned pool), calling ``on_row`` in order of completion."""
    from tqdm import tqdm

    methods = [m.value for m in options.methods]
    init_args = (options.source, options.config, options.bound_max_leaves, methods, options.log_level)
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not options.progress, smoothing=0.05)

    def failed(task: Task, err: BaseException) -> None:
        message = f"{task[0].problem_id} {task[1]} {task[2]}: {type(err).__name__}: {err}"
        LOG.error("episode failed: %s", message)
        errors.append(message)

    try:
        if options.workers == 1:
            init_worker(*init_args)
            for task in tasks:
                try:
                    on_row(run_task(*task))
                except Exception as err:  # one broken episode must not lose the run
                    failed(task, err)
                bar.update()
            return
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(options.workers, mp_context=context, initializer=init_worker, initargs=init_args) as pool:
            pending: dict[Future[dict[str, Any]], Task] = {}
            queue = iter(tasks)
            window = 4 * options.workers  # bounded queue: an interrupt loses little, Ctrl-C is quick
            try:
                for task in queue:
                    pending[pool.submit(run_task, *task)] = task
                    if len(pending) >= window:
                        break
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        task = pending.pop(future)
                        try:
                            on_row(future.result())
                        except Exception as err:
                            failed(task, err)
                        bar.update()
                        nxt = next(queue, None)
                        if nxt is not None:
                            pending[pool.submit(run_task, *nxt)] = nxt
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    finally:
        bar.close()


def run_evaluation(options: EvaluationOptions) -> EvaluationReport:
    """Sample, run what is missing (resuming), summarise, draw. See the module docstring."""
    options.validate()
    started = time.perf_counter()
    csv_path, stored = _prepare_out(options)
    out = csv_path.parent
    LOG.info("sampling %d problems (seed %d) from %s", options.problems, options.seed, options.source.describe())
    problems = sample_problems(options.source, options.problems, options.seed)
    _write_problems(out / PROBLEMS_CSV, problems)
    _check_stored(stored, problems)
    done = {row_key(r) for r in stored}
    tasks = [
        (spec, scenario.value, method.value)
        for spec in problems
        for scenario in options.scenarios
        for method in options.methods
        if (spec.problem_id, scenario.value, method.value) not in done
    ]
    skipped = len(problems) * len(options.scenarios) * len(options.methods) - len(tasks)
    if skipped:
        LOG.info("resuming: %d episodes already in %s, %d to run", skipped, csv_path, len(tasks))
    errors: list[str] = []
    rows = list(stored)
    with csv_path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)

        def on_row(row: dict[str, Any]) -> None:
            writer.writerow([_cell(row[name]) for name in CSV_FIELDS])
            handle.flush()
            rows.append(row)

        _execute(tasks, options, on_row, errors)
    wanted_ids = {p.problem_id for p in problems}
    scenarios = [s.value for s in options.scenarios]
    methods = [m.value for m in options.methods]
    selected = [r for r in rows if r["problem_id"] in wanted_ids and r["scenario"] in scenarios and r["method"] in methods]
    order = {key: i for i, key in enumerate((p.problem_id, s, m) for p in problems for s in scenarios for m in methods)}
    selected.sort(key=lambda r: order[row_key(r)])
    summaries = summarise(selected, options.seed, options.bootstrap_resamples, methods, scenarios)
    wall_s = time.perf_counter() - started
    header = {
        "problems per scenario": len(problems),
        "houses": json.dumps(options.source.describe()),
        "master seed": options.seed,
        "planner": json.dumps(options.manifest()["planner"]),
        "bound": f"exact DP up to {options.bound_max_leaves} leaves, scene-graph metric",
        "episodes": f"{len(selected)} ({len(tasks) - len(errors)} run now, {skipped} resumed, {len(errors)} failed)",
        "wall time this invocation": f"{wall_s:.1f} s with {options.workers} worker(s)",
    }
    (out / SUMMARY_MD).write_text(markdown_summary(summaries, header, options.bootstrap_resamples), encoding="utf-8")
    (out / SUMMARY_JSON).write_text(
        json.dumps({"header": header, "cells": [_summary_dict(s) for s in summaries]}, indent=1) + "\n",
        encoding="utf-8",
    )
    files = [csv_path, out / PROBLEMS_CSV, out / MANIFEST_JSON, out / SUMMARY_MD, out / SUMMARY_JSON]
    files += plot_figures(selected, methods, out)
    return EvaluationReport(selected, summaries, len(tasks), skipped, errors, wall_s, files)


def _summary_dict(summary: MethodSummary) -> dict[str, Any]:
    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        return value

    return clean(asdict(summary))


# -- via ROS ------------------------------------------------------------------------------------------

#: Seconds for the three nodes to start and discover the probe, and for one episode over DDS.
ROS_STARTUP_TIMEOUT_S = 60.0
ROS_EPISODE_TIMEOUT_S = 120.0
#: The node modules and their log names (each started as ``python -m <module> --ros-args ...``).
ROS_NODE_MODULES = (
    ("prophec_sim.sim_node", "sim"),
    ("prophec_sim.executor_node", "executor"),
    ("prophec_planner.planner_node", "planner"),
)


def _sim_parameters(source: HouseSource, spec: ProblemSpec) -> dict[str, Any]:
    if spec.house_ref.startswith(GENERATOR_PREFIX):
        return {"house_seed": int(spec.house_ref[len(GENERATOR_PREFIX):])}
    assert source.dataset_dir is not None
    return {"dataset_file": str((Path(source.dataset_dir) / spec.house_ref).resolve())}


def verify_via_ros(
    problems: Sequence[ProblemSpec], options: EvaluationOptions, rows: Sequence[Mapping[str, Any]], log_dir: Path
) -> list[str]:
    """Run every (scenario, method) of ``problems`` through the three ROS nodes and compare with ``rows``.

    Per problem the sim, executor and planner nodes start as processes (``prophec_sim.suite``; a
    private ROS_DOMAIN_ID unless the caller chose one, loopback discovery) and the episodes are
    requested one after another; the leaf goals in decision order, the terminal state and the decision
    count must equal the pure-Python runner's. Returns one line per mismatch (empty: all equal).
    Imports rclpy, so only called on request.
    """
    from prophec_msgs_py import messages, topics
    from prophec_sim.ros_env import claim_domain, private_ros_environment

    domain_lock = None
    if "ROS_DOMAIN_ID" in os.environ:  # the caller (e.g. tools/run_tests.py) chose one
        private_ros_environment(int(os.environ["ROS_DOMAIN_ID"]), log_dir / "ros")
    else:
        domain, domain_lock = claim_domain()
        private_ros_environment(domain, log_dir / "ros")
    LOG.info("via ROS: ROS_DOMAIN_ID=%s, discovery LOCALHOST, node logs in %s", os.environ["ROS_DOMAIN_ID"], log_dir)
    from prophec_sim.suite import ProcessGroup, SuiteMonitor, distinct_by_index

    by_key = {row_key(r): r for r in rows}
    mismatches: list[str] = []
    monitor = SuiteMonitor("prophec_evaluate_probe")
    try:
        for spec in problems:
            group = ProcessGroup(log_dir / spec.problem_id)
            try:
                for module, name in ROS_NODE_MODULES:
                    params = _sim_parameters(options.source, spec) if name == "sim" else {}
                    group.start(module, name, params=params)
                if not monitor.wait_for_subscribers(topics.SEARCH_REQUEST, len(ROS_NODE_MODULES), ROS_STARTUP_TIMEOUT_S):
                    mismatches.append(f"{spec.problem_id}: the nodes did not subscribe within {ROS_STARTUP_TIMEOUT_S} s (logs in {log_dir})")
                    continue
                for scenario in options.scenarios:
                    for method in options.methods:
                        key = (spec.problem_id, scenario.value, method.value)
                        episode_id = f"{spec.problem_id}-{scenario.value}-{method.value}"
                        request = messages.SearchRequest(
                            episode_id=episode_id, target=spec.target, method=method, scenario=scenario,
                            start_room=spec.start_room, planner=replace(options.config, seed=spec.seed),
                        )
                        monitor.publish(topics.SEARCH_REQUEST, request)
                        status = monitor.spin_until(lambda: monitor.terminal_status(episode_id), ROS_EPISODE_TIMEOUT_S)
                        row = by_key.get(key)
                        if status is None:
                            mismatches.append(f"{episode_id}: no terminal status within {ROS_EPISODE_TIMEOUT_S} s")
                            continue
                        if row is None:
                            mismatches.append(f"{episode_id}: no pure-Python row to compare with")
                            continue
                        goals = distinct_by_index(monitor.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))
                        ros_leaves = [goal.node_id for goal in goals.values()]
                        runner_leaves = [v for v in str(row["leaves_visited"]).split(LIST_SEPARATOR) if v]
                        if ros_leaves != runner_leaves:
                            mismatches.append(f"{episode_id}: ROS goals {ros_leaves} != runner {runner_leaves}")
                        if status.state.value != row["outcome"] or status.decisions != row["leaf_steps"]:
                            mismatches.append(
                                f"{episode_id}: ROS {status.state.value} after {status.decisions} decisions != "
                                f"runner {row['outcome']} after {row['leaf_steps']}"
                            )
                        LOG.info("via ROS: %s %s after %d decisions", episode_id, status.state.value, status.decisions)
            finally:
                group.close()
    finally:
        monitor.close()
        if domain_lock is not None:
            domain_lock.close()
    return mismatches


# -- command line --------------------------------------------------------------------------------------


def _names(text: str, kind: type, what: str) -> tuple[Any, ...]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    try:
        return tuple(kind(v) for v in values)
    except ValueError:
        known = ", ".join(k.value for k in kind)
        raise argparse.ArgumentTypeError(f"{what}: {text!r} holds an unknown name; known: {known}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Evaluate the search methods on seeded object-search problems (the paper's protocol).",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_DIR, help=f"output folder (default {DEFAULT_OUT_DIR})")
    parser.add_argument("--problems", type=int, default=DEFAULT_PROBLEMS, help=f"problems per scenario (default {DEFAULT_PROBLEMS})")
    parser.add_argument(
        "--methods", type=lambda t: _names(t, Method, "--methods"), default=DEFAULT_METHODS,
        help="comma-separated methods (default: " + ",".join(m.value for m in DEFAULT_METHODS) + ")",
    )
    parser.add_argument(
        "--scenarios", type=lambda t: _names(t, Scenario, "--scenarios"), default=DEFAULT_SCENARIOS,
        help="comma-separated scenarios (default: both)",
    )
    parser.add_argument("--dataset", type=Path, default=None, help="data-set folder of house_NNNN.json (default: generated houses)")
    parser.add_argument("--house-pool", type=int, default=DEFAULT_HOUSE_POOL, help="generated houses: seeds 0..N-1")
    parser.add_argument("--seed", type=int, default=0, help="master seed (problems and planner seeds derive from it)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: all cores)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--resume", dest="resume", action="store_true", default=True, help="skip episodes already in the CSV (default)")
    group.add_argument("--fresh", dest="resume", action="store_false", help="delete earlier results in --out and start over")
    parser.add_argument("--bound-max-leaves", type=int, default=DEFAULT_MAX_LEAVES, help=f"exact DP up to this many leaves (default {DEFAULT_MAX_LEAVES}, at most {HARD_MAX_LEAVES})")
    parser.add_argument("--bootstrap-resamples", type=int, default=BOOTSTRAP_RESAMPLES, help=f"bootstrap resamples per interval (default {BOOTSTRAP_RESAMPLES})")
    parser.add_argument("--max-decisions", type=int, default=PlannerConfig().max_decisions, help="decisions before an episode fails")
    parser.add_argument("--via-ros", type=int, default=0, metavar="K", help="also run the first K problems through the ROS nodes and compare")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = getattr(logging, args.log_level)
    logging.basicConfig(level=min(level, logging.INFO), format="%(levelname)s %(name)s: %(message)s")
    try:
        options = EvaluationOptions(
            out_dir=args.out,
            problems=args.problems,
            methods=tuple(args.methods),
            scenarios=tuple(args.scenarios),
            source=HouseSource(args.dataset, args.house_pool),
            seed=args.seed,
            workers=args.workers,
            resume=args.resume,
            bound_max_leaves=args.bound_max_leaves,
            bootstrap_resamples=args.bootstrap_resamples,
            config=replace(PlannerConfig(), max_decisions=args.max_decisions),
            progress=not args.no_progress,
            log_level=level,
        ).validate()
        report = run_evaluation(options)
    except (EvaluationError, ValueError, OSError) as err:
        parser.exit(2, f"prophec_evaluate: {err}\n")
    except KeyboardInterrupt:
        sys.stderr.write(f"interrupted: finished episodes are in {args.out / EPISODES_CSV}; run again to resume\n")
        return 130
    LOG.info("%d episodes run, %d resumed, %.1f s; summary in %s", report.ran, report.skipped, report.wall_s, args.out / SUMMARY_MD)
    sys.stdout.write((args.out / SUMMARY_MD).read_text(encoding="utf-8") + "\n")
    status = 0
    if report.errors:
        sys.stderr.write(f"{len(report.errors)} episodes failed:\n" + "\n".join(report.errors) + "\n")
        status = 1
    if args.via_ros:
        problems = sample_problems(options.source, min(args.via_ros, options.problems), options.seed)
        mismatches = verify_via_ros(problems, options, report.rows, args.out / "ros_logs")
        if mismatches:
            sys.stderr.write("via ROS: results differ from the pure-Python runner:\n" + "\n".join(mismatches) + "\n")
            status = 1
        else:
            sys.stdout.write(f"via ROS: {len(problems)} problems x {len(options.scenarios)} scenarios x "
                             f"{len(options.methods)} methods match the pure-Python runner\n")
    return status


if __name__ == "__main__":
    sys.exit(main())
