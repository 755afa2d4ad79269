"""PROPHE-C+: the paper's structure (hallucinate, belief, look ahead n leaves, choose a first action)
with three fixes, each switchable (``PlusRule``) so an ablation can measure what each one gives.

1. *Objective* (``Objective.EXPECTED_TRAVEL``): a sequence a_1..a_n from the robot a_0 costs its
   expected travel, sum_k P(not found before a_k) d(a_{k-1}, a_k) with P = 1 - sum_{j<k} b(a_j)
   under the completion's belief b, plus a terminal estimate for the mass left after a_n: the
   belief-weighted distance from a_n to the most likely remaining leaves,
   sum_{a in T, a not visited} b(a) d(a_n, a) (T: the ``TERMINAL_LEAVES`` most likely leaves). This is
   the quantity the prior-optimal bound minimises; the paper's value, sum_k b_k(a_k) - eta d_k,
   trades belief against metres at a fixed exchange rate instead. ``Objective.PAPER`` keeps it.
2. *Search* (``Search.EXACT``): instead of m sampled trajectories, every first step (each leaf point,
   known or hallucinated) followed by every ordered choice of n - 1 leaves among the ``shortlist``
   most likely ones, vectorised; where that exceeds ``MAX_SEQUENCES`` the shortlist (then the depth)
   shrinks. ``Search.SAMPLED`` uses PROPHE-C's draws (``sampling``).
3. *Aggregation* (``Aggregate.MEAN``): completions are particles: each candidate's cost is its best
   sequence cost averaged over the g completions, and the cheapest candidate is executed (a
   hallucinated first step counts for its anchor). ``Aggregate.MODE`` is the paper's mode of the
   per-completion best first actions (needs no per-candidate value, so it works with sampling).

The completions, beliefs and point sets are PROPHE-C's own (``planner.CompletionBuilder``, same
draws). Priors plug in through the method table (``methods.METHODS``) like every other method.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum
from itertools import permutations
from typing import TYPE_CHECKING

import numpy as np
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner.decision import Decision, SearchState, derived_seed
from prophec_planner.planner import CompletionBuilder, CompletionView, mean_belief, mode_of_first_actions
from prophec_planner.rollout import rollout_values, step_distances, top_k_trajectories

if TYPE_CHECKING:
    from prophec_planner.priors import Prior

#: Leaves a sequence's later steps are chosen from (the most likely ones of the completion).
SHORTLIST = 8
#: Most likely leaves the terminal estimate spreads the remaining mass over (>= SHORTLIST).
TERMINAL_LEAVES = 32
#: Sequences scored per completion at most (first points x ordered shortlist choices); keeps a
#: decision within its 20 ms budget on data-set houses and bounded for long horizons.
MAX_SEQUENCES = 60_000

class Objective(str, Enum):
    PAPER = "paper"  # sum_k b_k(a_k) - eta d_k (PROPHE-C)
    EXPECTED_TRAVEL = "expected_travel"  # sum_k P(not found before a_k) d_k + terminal estimate


class Search(str, Enum):
    SAMPLED = "sampled"  # m trajectories (PROPHE-C's draws)
    EXACT = "exact"  # every sequence over a shortlist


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
    aggregate: Aggregate = Aggregate.MEAN
    shortlist: int = SHORTLIST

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


def sequence_plan(points: int, horizon: int, shortlist: int) -> tuple[int, int]:
    """(shortlist size K, later steps r) for ``points`` leaf points: r = min(horizon, points) - 1 and
    K = min(shortlist, points), with r < K (a shortlisted first step still has continuations), K then
    r shrunk until points x K!/(K-r)! <= MAX_SEQUENCES."""
    size = min(shortlist, points)
    rest = min(max(min(horizon, points) - 1, 0), size - 1)
    while points * math.perm(size, rest) > MAX_SEQUENCES and rest > 0:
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


def exact_costs(view: CompletionView, horizon: int, shortlist: int) -> np.ndarray:
    """Best expected-travel cost (metres) of a sequence starting at each leaf point of ``view``.

    A sequence is a first point f (any of the L leaf points) and r later steps s_1..s_r, an ordered
    choice among the K shortlisted leaves without f (``sequence_plan``). Its cost is
    d(robot, f) + (1 - b_f) d(f, s_1) + sum_{j>1} (1 - b_f - sum_{i<j} b_{s_i}) d(s_{j-1}, s_j)
    + sum over the terminal set T, minus the visited leaves, of b_a d(s_r, a). Vectorised over
    (first points) x (ordered choices); unreachable legs make a cost inf.
    """
    belief = view.belief
    count = belief.size
    size, rest = sequence_plan(count, horizon, shortlist)
    terminal = _terminal_set(belief, size)
    everyone = np.arange(count)
    # d(x, T[t]) for every leaf point x (T starts with the shortlist), and d(robot, x).
    d_ft = view.points.pair_distance(np.repeat(everyone, terminal.size), np.tile(terminal, count))
    d_ft = d_ft.reshape(count, terminal.size)
    d_rf = view.points.pair_distance(np.full(count, view.robot), everyone)
    with np.errstate(invalid="ignore"):
        w_t = d_ft @ belief[terminal]  # terminal sum from each point (its own term is d(x, x) = 0)
        if rest == 0:
            cost = d_rf + w_t
            return np.where(np.isnan(cost), math.inf, cost)
        short = terminal[:size]
        b_s = belief[short]
        d_ss = d_ft[short][:, :size]
        perms = np.array(list(permutations(range(size), rest)), dtype=int)  # (Q, r) shortlist positions
        steps = np.zeros(perms.shape[0])  # legs s_1 -> ... -> s_r, weighted, without f's share
        collected = b_s[perms[:, 0]]
        for j in range(1, rest):
            steps = steps + (1.0 - collected) * d_ss[perms[:, j - 1], perms[:, j]]
            collected = collected + b_s[perms[:, j]]
        last = perms[:, -1]
        tail = w_t[short[last]]  # terminal sum from s_r ...
        for j in range(rest - 1):  # ... minus the shortlisted leaves already visited
            tail = tail - b_s[perms[:, j]] * d_ss[perms[:, j], last]
        b_f = belief[:, None]
        # f's belief lowers every later leg's weight, and f leaves the terminal sum when it is in T
        later_legs = d_ss[perms[:, :-1], perms[:, 1:]].sum(axis=1) if rest > 1 else np.zeros(perms.shape[0])
        in_t = np.zeros(count, dtype=bool)
        in_t[terminal] = True
        cost = (
            d_rf[:, None]
            + (1.0 - b_f) * d_ft[:, perms[:, 0]]
            + steps[None, :]
            - b_f * later_legs[None, :]
            + tail[None, :]
            - np.where(in_t[:, None], b_f * d_ft[:, last], 0.0)
        )
        position = np.full(count, -1)
        position[short] = np.arange(size)
        repeats = (perms[None, :, :] == position[:, None, None]).any(axis=2)
        cost = np.where(repeats | np.isnan(cost), math.inf, cost)
    return cost.min(axis=1)


def sequence_cost(view: CompletionView, sequence: list[int], terminal: np.ndarray) -> float:
    """The expected-travel cost of one sequence of leaf points, written plainly (the twin of
    ``exact_costs`` and the scorer of sampled trajectories)."""
    belief = view.belief
    distance = view.points.pair_distance
    cost = 0.0
    searching = 1.0
    here = view.robot
    for point in sequence:
        leg = float(distance(np.array([here]), np.array([point]))[0])
        cost += searching * leg
        searching -= float(belief[point])
        here = point
    visited = set(sequence)
    for a in terminal.tolist():
        if a not in visited:
            cost += float(belief[a]) * float(distance(np.array([here]), np.array([a]))[0])
    return math.inf if math.isnan(cost) else cost


def sampled_costs(view: CompletionView, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """PROPHE-C's sampled trajectories of ``view`` and their expected-travel costs (vectorised
    ``sequence_cost``, terminal set of the default shortlist)."""
    belief = view.belief
    trajectories = top_k_trajectories(belief, view.noise, horizon)
    terminal = _terminal_set(belief, SHORTLIST)
    rows, k = trajectories.shape
    legs = step_distances(trajectories, view.robot, view.points.pair_distance)
    mass = belief[trajectories]
    searching = 1.0 - np.concatenate([np.zeros((rows, 1)), np.cumsum(mass[:, :-1], axis=1)], axis=1)
    last = trajectories[:, -1]
    d_last = view.points.pair_distance(np.repeat(last, terminal.size), np.tile(terminal, rows)).reshape(rows, -1)
    visited = (trajectories[:, :, None] == terminal[None, None, :]).any(axis=1)  # (m, |T|)
    with np.errstate(invalid="ignore"):
        tail = np.where(visited, 0.0, d_last * belief[terminal][None, :]).sum(axis=1)
        costs = (searching * legs).sum(axis=1) + tail
    return trajectories, np.where(np.isnan(costs), math.inf, costs)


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
    ) -> None:
        self.method = Method(method)
        self.config = config
        self.prior = prior
        self.rule = rule
        self.completions = CompletionBuilder(prior, link_model)

    def _costs(self, view: CompletionView, count: int) -> CompletionCosts:
        config, rule = self.config, self.rule
        per_candidate = np.full(count, math.inf)
        if rule.search is Search.EXACT:
            per_point = exact_costs(view, config.horizon, rule.shortlist)
            np.minimum.at(per_candidate, view.executable, per_point)
            best_point = int(np.argmin(per_point))
            return CompletionCosts(per_candidate, int(view.executable[best_point]), float(per_point[best_point]))
        if rule.objective is Objective.PAPER:
            trajectories = top_k_trajectories(view.belief, view.noise, config.horizon)
            values = rollout_values(trajectories, view.belief, view.robot, view.points.pair_distance, config.eta_per_m)
            costs = -values
        else:
            trajectories, costs = sampled_costs(view, config.horizon)
        best = int(np.argmin(costs))  # the first among equal costs
        first = int(view.executable[trajectories[best, 0]])
        per_candidate[first] = costs[best]
        return CompletionCosts(per_candidate, first, float(costs[best]))

    def decide(self, state: SearchState) -> Decision:
        started = time.perf_counter()
        inputs = self.completions.build(state, self.config)
        candidates = inputs.candidates
        count = len(candidates)
        results: list[CompletionCosts] = []
        plain: CompletionCosts | None = None
        for view in inputs.views:
            if view.plain and plain is not None and self.rule.search is Search.EXACT:
                results.append(plain)  # same points, same belief: the exact search gives the same
                continue
            result = self._costs(view, count)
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
        )
