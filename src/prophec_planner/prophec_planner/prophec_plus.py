"""PROPHE-C+: the paper's structure (hallucinate g completions, belief, look ahead n leaves, execute
the mode of the per-completion best first actions) with a better-founded score, and the candidate
fixes measured beside it, each switchable (``PlusRule``) so an ablation can tell what each gives.

The rule of the ``prophec_plus_*`` methods (``PROPHEC_PLUS_RULE``, chosen on the tuning split, see
``prophec_sim.evaluation.plus_ablation``):

- *Objective* ``EXPECTED_TRAVEL`` with ``Tail.RATIO``: a sequence a_1..a_n from the robot a_0 is
  scored by its expected travel sum_k P(not found before a_k) d(a_{k-1}, a_k), P = 1 - sum_{j<k}
  b(a_j) under the completion's belief, divided by the belief it covers, sum_k b(a_k): metres per
  unit of probability of finding the target (for n = 1 the classic d/p index of optimal search);
  lower is better. The paper's value, sum_k b_k(a_k) - eta d_k, trades belief against metres at a
  fixed exchange rate instead (``Objective.PAPER``).
- *Metric* ``STRAIGHT``: straight lines between stand points (inf where the scene graph has no
  path); in a multi-floor building, between points on different floors the scene-graph distance
  (through the stairs or lift, with its cost: a straight line through a ceiling is no route;
  ``PlusRule.floors_by_graph``). Scene-graph paths run through room centres, which makes checking the room on the way to a
  piece of furniture look free; the robot drives A* paths that do not pass room centres.
- ``Metric.GRID`` (measured, see the ablation): the metres of the house's occupancy grid
  (``grid_distances``, A* geodesics computed once per map and cached) between the stand points of
  the known leaves and the robot; a hallucinated node is reached through its anchor (straight line
  to it); two points with the same anchor, or without a finite grid length, use the straight line.
  Needs the map (``ProphecPlusPlanner(grid=...)``); without one it falls back to ``STRAIGHT``.
- *Search* ``EXACT``: instead of m sampled trajectories, every first point (known or hallucinated,
  a hallucinated one executed through its anchor) followed by every ordered choice of n - 1 leaves
  among the ``shortlist`` most likely ones, vectorised; where that exceeds ``MAX_SEQUENCES`` the
  shortlist (then the depth) shrinks.
- *Aggregate* ``MODE``: the paper's mode of the g per-completion best first actions.

Measured and not chosen (see the ablation): ``Aggregate.MEAN`` (completions as particles: each
candidate's best cost averaged over the g completions, the cheapest executed; it over-explores
frontier rooms under partial observation), ``Tail.GREEDY`` (continue after a_n with the unvisited
terminal leaves in decreasing belief, a rollout over greedy), ``hallucinated_first=False`` (first
steps at known candidates only), ``Search.SAMPLED`` with the new score, ``Metric.GRID`` (better in three of
the four tuning cells, worse for the domain prior under partial observation, and its per-map
geodesics break the decision-time budget). ``Metric.GRAPH`` is PROPHE-C's metric.

The completions, beliefs and point sets are PROPHE-C's own (``planner.CompletionBuilder``, same
draws). Priors plug in through the method table (``methods.METHODS``) like every other method.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from enum import Enum
from itertools import permutations
from typing import TYPE_CHECKING

import numpy as np
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.search import Metric, Method, PlannerConfig

from prophec_planner.decision import Decision, SearchState, derived_seed, map_digest_of
from prophec_planner.grid_distances import GridGeodesics, geodesics_for
from prophec_planner.grid_metric import anchored_grid_distance, candidate_anchors
from prophec_planner.hallucination import HallucinationGeometry
from prophec_planner.planner import CompletionBuilder, CompletionView, mean_belief, mode_of_first_actions
from prophec_planner.rollout import DistanceFn, rollout_values, step_distances, top_k_trajectories

if TYPE_CHECKING:
    from prophec_planner.priors import Prior

LOG = logging.getLogger(__name__)

#: Leaves a sequence's later steps are chosen from (the most likely ones of the completion).
SHORTLIST = 8
#: Most likely leaves the terminal estimate spreads the remaining mass over (>= SHORTLIST).
TERMINAL_LEAVES = 32
#: Sequences scored per completion at most (first points x ordered shortlist choices); keeps a
#: decision within its 20 ms budget on data-set houses and bounded for long horizons.
MAX_SEQUENCES = 60_000
#: Smallest belief mass a ratio-scored sequence is divided by (dimensionless; avoids 0/0).
MIN_COVERED_MASS = 1e-12

class Objective(str, Enum):
    PAPER = "paper"  # sum_k b_k(a_k) - eta d_k (PROPHE-C)
    EXPECTED_TRAVEL = "expected_travel"  # sum_k P(not found before a_k) d_k + terminal estimate


class Search(str, Enum):
    SAMPLED = "sampled"  # m trajectories (PROPHE-C's draws)
    EXACT = "exact"  # every sequence over a shortlist


#: A metric by name, or a distance function already bound to one completion (``grid_metric``).
MetricChoice = Metric | DistanceFn | None


def _metric(view: CompletionView, metric: MetricChoice) -> DistanceFn:
    if callable(metric):
        return metric
    graph = view.points.pair_distance
    if metric is None or metric is Metric.GRAPH:
        return graph
    positions = view.points.positions
    level = view.level

    def straight(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        delta = positions[u] - positions[v]
        return np.where(np.isinf(graph(u, v)), math.inf, np.hypot(delta[:, 0], delta[:, 1]))

    if level is None:
        return straight

    def straight_per_floor(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        through = graph(u, v)
        delta = positions[u] - positions[v]
        line = np.where(np.isinf(through), math.inf, np.hypot(delta[:, 0], delta[:, 1]))
        return np.where(level[u] == level[v], line, through)

    return straight_per_floor


def anchor_geodesics(
    geodesics: GridGeodesics, graph: SceneGraph, candidates: tuple[str, ...], robot_node: str
) -> np.ndarray:
    """(C + 1, C + 1) grid metres between the stand points of the candidates and the robot's node
    (last); nan where a stand point has no free cell, inf where no path joins two."""
    nodes = graph.nodes
    return geodesics.matrix([nodes[c].stand_point for c in candidates] + [nodes[robot_node].stand_point])


def grid_metric(view: CompletionView, anchors: np.ndarray) -> DistanceFn:
    """``Metric.GRID`` on one completion: each point is reached through its anchor (a known leaf is
    its own, a hallucinated node its frontier room's, the robot its node, row C of ``anchors``).
    Two points with the same anchor: straight line. Otherwise straight line from a hallucinated
    point to its anchor, the grid metres between the anchors' stand points (``anchor_geodesics``),
    straight line to the other point. Where the grid gives no finite length (no free cell, no
    path): the straight line; inf where the scene graph has no path (as ``Metric.STRAIGHT``)."""
    return anchored_grid_distance(view, anchors, _metric(view, Metric.STRAIGHT))


class Tail(str, Enum):
    """What a sequence's cost says about the belief mass left after its last step."""

    GREEDY = "greedy"  # + the unvisited terminal leaves visited in decreasing belief (a base policy)
    RATIO = "ratio"  # no continuation: expected travel of the sequence per unit of belief it covers


class Aggregate(str, Enum):
    MODE = "mode"  # most frequent per-completion best first action (PROPHE-C)
    MEAN = "mean"  # lowest mean cost over the completions (particles)


class PlusRuleError(ValueError):
    """An inconsistent ``PlusRule``; the message says which combination."""


@dataclass(frozen=True)
class PlusRule:
    """Which fixes a ``ProphecPlusPlanner`` applies (defaults: all of them, PROPHE-C+)."""

    objective: Objective = Objective.EXPECTED_TRAVEL
    search: Search = Search.EXACT
    aggregate: Aggregate = Aggregate.MODE
    shortlist: int = SHORTLIST
    metric: Metric = Metric.STRAIGHT
    tail: Tail = Tail.RATIO
    #: Exact search: may a hallucinated node be the first step (executed through its anchor)? The
    #: best of many randomly placed hallucinated nodes is optimistically biased (optimiser's curse).
    hallucinated_first: bool = True
    #: ``Metric.STRAIGHT`` in a multi-floor building: points on different floors at their scene-graph
    #: distance (stairs/lift costs included); False: plan-view straight lines (floor-blind).
    floors_by_graph: bool = True

    def __post_init__(self) -> None:
        if self.aggregate is Aggregate.MEAN and self.search is not Search.EXACT:
            raise PlusRuleError("aggregate 'mean' needs search 'exact' (sampling gives no value per candidate)")
        if self.search is Search.EXACT and self.objective is not Objective.EXPECTED_TRAVEL:
            raise PlusRuleError("search 'exact' is implemented for the expected-travel objective only")
        if not isinstance(self.shortlist, int) or not 1 <= self.shortlist <= TERMINAL_LEAVES:
            raise PlusRuleError(f"shortlist: {self.shortlist!r} must be a whole number in [1, {TERMINAL_LEAVES}]")

    @property
    def label(self) -> str:
        return f"{self.objective.value}/{self.search.value}/{self.aggregate.value}"


#: The rule of the ``prophec_plus_*`` methods.
PROPHEC_PLUS_RULE = PlusRule()


@dataclass(frozen=True)
class CompletionCosts:
    """One completion's result: the best cost (metres, lower is better) of each candidate as a first
    action (inf where no sequence starts there), and the candidate of its overall best sequence."""

    per_candidate: np.ndarray  # (C,)
    best_candidate: int
    best_cost: float


# -- exact search ---------------------------------------------------------------------------------


def sequence_plan(points: int, horizon: int, shortlist: int, firsts: int | None = None) -> tuple[int, int]:
    """(shortlist size K, later steps r) for ``points`` leaf points of which ``firsts`` (default all)
    may start a sequence: r = min(horizon, points) - 1 and K = min(shortlist, points), with r < K (a
    shortlisted first step still has continuations), K then r shrunk until
    firsts x K!/(K-r)! <= MAX_SEQUENCES."""
    firsts = points if firsts is None else firsts
    size = min(shortlist, points)
    rest = min(max(min(horizon, points) - 1, 0), size - 1)
    while firsts * math.perm(size, rest) > MAX_SEQUENCES and rest > 0:
        if size > rest + 1:
            size -= 1
        else:
            rest -= 1
    return size, rest


def _terminal_set(belief: np.ndarray, shortlist: int) -> np.ndarray:
    """Indices of the ``TERMINAL_LEAVES`` most likely leaves in decreasing belief (ties: lower index
    first), so its first ``shortlist`` entries are the shortlist."""
    order = np.lexsort((np.arange(belief.size), -belief))
    return order[: max(TERMINAL_LEAVES, shortlist)]


def _continue_greedily(
    cost: np.ndarray, collected: np.ndarray, here: np.ndarray, visited: np.ndarray, d_to_t: np.ndarray,
    b_t: np.ndarray, terminal: np.ndarray,
) -> np.ndarray:
    """Add, per sequence, the expected travel of visiting the unvisited terminal leaves in decreasing
    belief after the sequence's last point (the base policy the look-ahead improves on).

    ``cost``, ``collected`` (belief mass visited), ``here`` (last point): (N,); ``visited``: (N, |T|);
    ``d_to_t``: (L + 1, |T|) distances from every point to the terminal leaves."""
    for t in range(terminal.size):
        todo = ~visited[:, t]
        leg = d_to_t[here, t]
        cost = cost + np.where(todo, (1.0 - collected) * leg, 0.0)
        collected = collected + np.where(todo, b_t[t], 0.0)
        here = np.where(todo, terminal[t], here)
    return cost


def _distances_to_terminal(view: CompletionView, terminal: np.ndarray, metric: MetricChoice) -> np.ndarray:
    """(L + 1, |T|) distances from every point (the robot last) to the terminal leaves."""
    points = view.robot + 1
    distance = _metric(view, metric)
    return distance(np.repeat(np.arange(points), terminal.size), np.tile(terminal, points)).reshape(points, -1)


def exact_costs(
    view: CompletionView, horizon: int, shortlist: int, metric: MetricChoice = None, tail: Tail = Tail.GREEDY,
    first_points: int | None = None,
) -> np.ndarray:
    """Best expected-travel cost (metres) of a sequence starting at each leaf point of ``view``.

    A sequence is a first point f (any of the L leaf points), r later steps among the K shortlisted
    leaves without f (``sequence_plan``), then the remaining terminal leaves in decreasing belief.
    Its cost is sum_k P(not found before step k) d(step k-1, step k) from the robot (``Tail.RATIO``:
    without the continuation, divided by the belief the sequence covers). ``first_points``: only the
    first that many points may start a sequence (the known candidates come first; None: all).
    Vectorised over (first points) x (ordered shortlist choices); unreachable legs make a cost inf.
    """
    belief = view.belief
    firsts = belief.size if first_points is None else min(first_points, belief.size)
    size, rest = sequence_plan(belief.size, horizon, shortlist, firsts)
    terminal = _terminal_set(belief, size)
    d_to_t = _distances_to_terminal(view, terminal, metric)
    count = belief.size
    d_rf = _metric(view, metric)(np.full(count, view.robot), np.arange(count))
    b_t = belief[terminal]
    # (Q, r) T positions of the later steps; one empty choice when there are none
    perms = np.array(list(permutations(range(size), rest)), dtype=int) if rest else np.zeros((1, 0), dtype=int)
    q = perms.shape[0]
    first = np.repeat(np.arange(firsts), q)
    later = np.tile(perms, (firsts, 1))  # (N, r)
    in_t = np.full(count, -1)
    in_t[terminal] = np.arange(terminal.size)
    visited = np.zeros((first.size, terminal.size), dtype=bool)
    rows = np.arange(first.size)
    first_t = in_t[first]
    visited[rows[first_t >= 0], first_t[first_t >= 0]] = True
    repeats = np.zeros(first.size, dtype=bool)
    with np.errstate(invalid="ignore"):
        cost = d_rf[first]
        collected = belief[first]
        here = first
        for j in range(rest):
            step = later[:, j]
            repeats |= visited[rows, step]
            visited[rows, step] = True
            cost = cost + (1.0 - collected) * d_to_t[here, step]
            collected = collected + b_t[step]
            here = terminal[step]
        if tail is Tail.GREEDY:
            cost = _continue_greedily(cost, collected, here, visited, d_to_t, b_t, terminal)
        else:
            cost = cost / np.maximum(collected, MIN_COVERED_MASS)
    cost = np.where(repeats | np.isnan(cost), math.inf, cost)
    return cost.reshape(firsts, q).min(axis=1)


def sequence_cost(
    view: CompletionView, sequence: list[int], terminal: np.ndarray, metric: MetricChoice = None,
    tail: Tail = Tail.GREEDY,
) -> float:
    """The expected-travel cost of one sequence of leaf points followed by the unvisited terminal
    leaves in decreasing belief, written plainly (the twin of ``exact_costs`` and ``sampled_costs``)."""
    belief = view.belief
    distance = _metric(view, metric)
    visited = set(sequence)
    order = list(sequence)
    if tail is Tail.GREEDY:
        order += [a for a in terminal.tolist() if a not in visited]
    cost = 0.0
    searching = 1.0
    here = view.robot
    for point in order:
        cost += searching * float(distance(np.array([here]), np.array([point]))[0])
        searching -= float(belief[point])
        here = point
    if tail is Tail.RATIO:
        cost /= max(float(sum(belief[a] for a in sequence)), MIN_COVERED_MASS)
    return math.inf if math.isnan(cost) else cost


def sampled_costs(
    view: CompletionView, horizon: int, metric: MetricChoice = None, tail: Tail = Tail.GREEDY
) -> tuple[np.ndarray, np.ndarray]:
    """PROPHE-C's sampled trajectories of ``view`` and their expected-travel costs (``sequence_cost``
    vectorised, terminal set of the default shortlist)."""
    belief = view.belief
    trajectories = top_k_trajectories(belief, view.noise, horizon)
    terminal = _terminal_set(belief, SHORTLIST)
    rows = trajectories.shape[0]
    legs = step_distances(trajectories, view.robot, _metric(view, metric))
    mass = belief[trajectories]
    searching = 1.0 - np.concatenate([np.zeros((rows, 1)), np.cumsum(mass[:, :-1], axis=1)], axis=1)
    with np.errstate(invalid="ignore"):
        cost = (searching * legs).sum(axis=1)
        if tail is Tail.GREEDY:
            visited = (trajectories[:, :, None] == terminal[None, None, :]).any(axis=1)  # (m, |T|)
            d_to_t = _distances_to_terminal(view, terminal, metric)
            cost = _continue_greedily(
                cost, mass.sum(axis=1), trajectories[:, -1], visited, d_to_t, belief[terminal], terminal
            )
        else:
            cost = cost / np.maximum(mass.sum(axis=1), MIN_COVERED_MASS)
    return trajectories, np.where(np.isnan(cost), math.inf, cost)


# -- the planner ----------------------------------------------------------------------------------


class ProphecPlusPlanner:
    """PROPHE-C+ (see the module doc); ``rule`` selects the fixes (default: all)."""

    def __init__(
        self,
        method: Method,
        config: PlannerConfig,
        prior: Prior,
        link_model: LinkModel,
        rule: PlusRule = PROPHEC_PLUS_RULE,
        geometry: HallucinationGeometry | None = None,
        grid: OccupancyGrid | None = None,
    ) -> None:
        """``Metric.GRID`` measures on the decision's maps (``SearchState.maps``: the geodesic table of
        their digest, every floor); ``grid`` (one floor) serves states without maps; with neither,
        straight lines (said once)."""
        self.method = Method(method)
        self.config = config
        self.prior = prior
        self.rule = rule
        self.completions = CompletionBuilder(prior, link_model, geometry)
        self.geodesics: GridGeodesics | None = None
        #: Whether decisions read grid geodesics (the planner node then fills them ahead, ``TableWorker``).
        self.uses_geodesics = rule.metric is Metric.GRID
        self._mapless_said = False
        if rule.metric is Metric.GRID and grid is not None:
            self.geodesics = geodesics_for(grid)

    def _anchors(self, state: SearchState, candidates: tuple[str, ...]) -> np.ndarray | None:
        """The grid metres between the candidates and the robot of ``Metric.GRID`` (None: no map)."""
        if not self.uses_geodesics:
            return None
        if state.maps is not None:
            return candidate_anchors(state.maps, state.graph, candidates, state.robot_node)
        if self.geodesics is not None:
            return anchor_geodesics(self.geodesics, state.graph, candidates, state.robot_node)
        if not self._mapless_said:
            self._mapless_said = True
            LOG.info("%s: metric 'grid' without an occupancy grid: straight lines instead", self.method.value)
        return None

    def _costs(self, view: CompletionView, count: int, anchors: np.ndarray | None) -> CompletionCosts:
        config, rule = self.config, self.rule
        if not rule.floors_by_graph and view.level is not None:
            view = dataclasses.replace(view, level=None)
        metric: MetricChoice = rule.metric
        if metric is Metric.GRID:
            metric = Metric.STRAIGHT if anchors is None else grid_metric(view, anchors)
        per_candidate = np.full(count, math.inf)
        if rule.search is Search.EXACT:
            firsts = None if rule.hallucinated_first else count
            per_point = exact_costs(view, config.horizon, rule.shortlist, metric, rule.tail, firsts)
            np.minimum.at(per_candidate, view.executable[: per_point.size], per_point)
            best_point = int(np.argmin(per_point))
            return CompletionCosts(per_candidate, int(view.executable[best_point]), float(per_point[best_point]))
        if rule.objective is Objective.PAPER:
            trajectories = top_k_trajectories(view.belief, view.noise, config.horizon)
            values = rollout_values(trajectories, view.belief, view.robot, _metric(view, metric), config.eta_per_m)
            costs = -values
        else:
            trajectories, costs = sampled_costs(view, config.horizon, metric, rule.tail)
        best = int(np.argmin(costs))  # the first among equal costs
        first = int(view.executable[trajectories[best, 0]])
        per_candidate[first] = costs[best]
        return CompletionCosts(per_candidate, first, float(costs[best]))

    def decide(self, state: SearchState) -> Decision:
        started = time.perf_counter()
        inputs = self.completions.build(state, self.config)
        candidates = inputs.candidates
        count = len(candidates)
        anchors = self._anchors(state, candidates)
        results: list[CompletionCosts] = []
        plain: CompletionCosts | None = None
        for view in inputs.views:
            if view.plain and plain is not None and self.rule.search is Search.EXACT:
                results.append(plain)  # same points, same belief: the exact search gives the same
                continue
            result = self._costs(view, count, anchors)
            if view.plain:
                plain = result
            results.append(result)
        first = [r.best_candidate for r in results]
        values = [-r.best_cost for r in results]
        if self.rule.aggregate is Aggregate.MEAN:
            mean = np.mean([r.per_candidate for r in results], axis=0).tolist()
            leaf = min(range(count), key=lambda i: (mean[i], candidates[i]))  # ties: the lowest leaf id
        else:
            leaf = mode_of_first_actions(first, values, candidates)
        return Decision(
            leaf=candidates[leaf],
            method=self.method,
            belief=mean_belief(inputs),
            first_actions=tuple(candidates[i] for i in first),
            best_values=tuple(values),
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(inputs.sequence),
            map_digest=map_digest_of(state),
        )
