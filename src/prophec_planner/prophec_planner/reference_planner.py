"""PROPHE-C written plainly: the readable twin of ``planner.ProphecPlanner``, for reading and testing.

Same algorithm, same random draws (``sampling.draw_completions``), none of the fast path's
machinery: each completion is a real ``SceneGraph`` (``completion_graph.to_scene_graph``, built with
``SceneGraph.with_changes``), its belief is the prior called on the completed graph's leaves, every
distance is ``SceneGraph.distance`` on the completed graph, and trajectories, values and the mode
are explicit loops. Slow (a distance matrix per completion); never used to plan an episode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import LeafRule, NodeClass, SceneGraph
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig

from prophec_planner.decision import (
    Decision,
    SearchState,
    decision_seed_sequence,
    derived_seed,
    map_digest_of,
    untried_candidates,
)
from prophec_planner.completion_graph import hallucinated_ids, to_scene_graph
from prophec_planner.hallucination import HallucinationTables, floor_layout
from prophec_planner.planner import is_frontier_room
from prophec_planner.rollout import MIN_REMAINING_MASS
from prophec_planner.sampling import KnownRooms, completion_layout, decision_grid, draw_completions

if TYPE_CHECKING:
    from prophec_planner.priors import Prior


@dataclass(frozen=True)
class ReferenceCompletion:
    """One completion, in the same point order as ``planner.CompletionTrace``."""

    graph: SceneGraph  # the completed graph
    leaves: tuple[str, ...]  # known candidates, then hallucinated node ids
    anchors: tuple[str, ...]  # per leaf: the candidate it is executed through
    belief: tuple[float, ...]
    trajectories: tuple[tuple[int, ...], ...]  # leaf indices
    values: tuple[float, ...]
    best: int


@dataclass(frozen=True)
class ReferenceTrace:
    decision: Decision
    candidates: tuple[str, ...]
    completions: tuple[ReferenceCompletion, ...]


def plain_softmax(logits: list[float], temperature: float) -> list[float]:
    """softmax(logits / temperature), the largest logit subtracted first (no overflow)."""
    top = max(logits)
    weights = [math.exp((x - top) / temperature) for x in logits]
    total = sum(weights)
    return [w / total for w in weights]


def furnished_room(graph: SceneGraph, node_id: str) -> bool:
    """A room with at least one furniture child (not a leaf under ``LeafRule.PAPER``)."""
    return graph.nodes[node_id].node_class is NodeClass.ROOM and any(
        graph.nodes[child].node_class is NodeClass.FURNITURE for child in graph.children(node_id)
    )


def sampled_trajectory(belief: list[float], noise: list[float], horizon: int) -> tuple[int, ...]:
    """Leaves ordered by belief / exponential noise, the first min(horizon, positive leaves) kept:
    Gumbel-top-k, i.e. sequential sampling without replacement (``rollout`` proves the equivalence)."""
    positive = sum(1 for b in belief if b > 0)
    order = sorted(range(len(belief)), key=lambda a: belief[a] / noise[a], reverse=True)
    return tuple(order[: min(horizon, positive)])


def trajectory_value(
    trajectory: tuple[int, ...], belief: list[float], leaves: tuple[str, ...], start: str, graph: SceneGraph,
    eta_per_m: float,
) -> float:
    """sum_k [ b(a_k) / (1 - mass of earlier steps) - eta d(a_{k-1}, a_k) ], a_0 = the robot's node;
    an unreachable step makes the trajectory worthless (-inf)."""
    value = 0.0
    collected = 0.0
    here = start
    for a in trajectory:
        distance = graph.distance(here, leaves[a])
        if math.isinf(distance):
            return -math.inf
        value += belief[a] / max(1.0 - collected, MIN_REMAINING_MASS) - eta_per_m * distance
        collected += belief[a]
        here = leaves[a]
    return value


def mode_of_first_actions(first: list[str], values: list[float]) -> str:
    """Most frequent first action; ties: the highest summed best value, then the lowest leaf id."""
    counts: dict[str, int] = {}
    summed: dict[str, float] = {}
    for action, value in zip(first, values):
        counts[action] = counts.get(action, 0) + 1
        summed[action] = summed.get(action, 0.0) + value
    return sorted(counts, key=lambda a: (-counts[a], -summed[a], a))[0]


class ReferencePlanner:
    """PROPHE-C, plainly (see the module doc); ``decide`` matches ``ProphecPlanner.decide``."""

    def __init__(self, method: Method, config: PlannerConfig, prior: Prior, link_model: LinkModel) -> None:
        self.method = Method(method)
        self.config = config
        self.prior = prior
        self.tables = HallucinationTables(link_model)

    def decide(self, state: SearchState) -> Decision:
        return self.plan(state).decision

    def plan(self, state: SearchState) -> ReferenceTrace:
        started = time.perf_counter()
        config = self.config
        graph = state.graph
        candidates = untried_candidates(state, config.leaf_rule)
        frontier = [c for c in candidates if is_frontier_room(graph, c)]
        frontier_rows = [self.tables.row(graph.nodes[c].label) for c in frontier]
        frontier_positions = [graph.nodes[c].position for c in frontier]
        known_rooms = sum(1 for node in graph if node.node_class is NodeClass.ROOM)
        sequence = decision_seed_sequence(config, state)
        per_floor = config.hallucination_model is HallucinationModel.FITTED_FLOORS
        layout = floor_layout(graph, frontier, self.tables.link_model, config.floor_hallucination)
        grid = decision_grid(state.maps, graph, state.robot_node, config, layout)
        known = KnownRooms.of(graph, self.tables, frontier, grid, per_floor=per_floor)
        floors = completion_layout(config, layout, known)  # None: one house
        draws = draw_completions(
            self.tables, frontier_rows, frontier_positions, known_rooms, len(candidates), config, sequence, floors, known,
        )

        completions = []
        for draw in draws:
            completion = draw.completion
            extra = hallucinated_ids(completion)
            completed = to_scene_graph(graph, frontier, completion, self.tables, floors) if extra else graph
            leaves = tuple(candidates) + tuple(extra)
            anchors = tuple(candidates) + tuple(frontier[int(a)] for a in completion.anchor)
            logits = [float(x) for x in self.prior.logits(completed, list(leaves), state.target)]
            if config.leaf_rule is LeafRule.PAPER:
                # The paper's leaves of the completed graph: a room holding (hallucinated) furniture is
                # none; its furniture are. Those rooms get no belief, the others share the softmax.
                kept = [i for i, leaf in enumerate(leaves) if not furnished_room(completed, leaf)]
                kept_belief = plain_softmax([logits[i] for i in kept], config.temperature)
                belief = [0.0] * len(leaves)
                for i, b in zip(kept, kept_belief):
                    belief[i] = b
            else:
                belief = plain_softmax(logits, config.temperature)
            trajectories = []
            values = []
            for noise in draw.noise.tolist():
                trajectory = sampled_trajectory(belief, noise, config.horizon)
                trajectories.append(trajectory)
                values.append(trajectory_value(trajectory, belief, leaves, state.robot_node, completed, config.eta_per_m))
            best = max(range(len(values)), key=lambda i: (values[i], -i))  # the first among equal values
            completions.append(
                ReferenceCompletion(completed, leaves, anchors, tuple(belief), tuple(trajectories), tuple(values), best)
            )

        first = [c.anchors[c.trajectories[c.best][0]] for c in completions]
        best_values = [c.values[c.best] for c in completions]
        mean_belief = {leaf: 0.0 for leaf in candidates}
        for c in completions:
            for anchor, mass in zip(c.anchors, c.belief):
                mean_belief[anchor] += mass / config.hallucinations
        decision = Decision(
            leaf=mode_of_first_actions(first, best_values),
            method=self.method,
            belief=mean_belief,
            first_actions=tuple(first),
            best_values=tuple(best_values),
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(sequence),
            map_digest=map_digest_of(state),
        )
        return ReferenceTrace(decision, candidates, tuple(completions))
