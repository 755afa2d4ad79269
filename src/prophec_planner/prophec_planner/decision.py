"""What every search planner shares: the search state a decision is made from, the decision record,
the planner protocol, the per-decision seed contract and the validation of a state's candidates.

PROPHE-C (``planner``) and the baselines (``baselines``) both build on this module, so neither
imports the other.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from prophec_msgs_py.scene_graph import LeafRule, NodeClass, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner.planner_maps import PlannerMaps


class PlannerError(ValueError):
    """A search state is malformed (unknown robot node, unknown tried ids, empty target)."""


class NoCandidateLeaves(Exception):
    """``decide`` was called while every candidate leaf of the observed graph has been tried."""


@dataclass(frozen=True)
class SearchState:
    """What a decision is made from: the observed graph and the published floor plans (``maps``;
    None without a map), never ground truth."""

    graph: SceneGraph
    robot_node: str
    target: str
    tried: frozenset[str] = frozenset()
    decision_index: int = 0
    maps: PlannerMaps | None = None


@dataclass(frozen=True)
class PlanningBudget:
    """Anytime limits of one decision (POUCT-style budgets in, statistics out): stop sampling
    completions after ``max_s`` seconds of sampling them (``ProphecPlanner.plan`` starts this clock
    after the decision's setup, which every decision does in full), after ``max_completions`` completions (None: no
    count limit), or as soon as ``should_stop()`` says the decision is no longer wanted (its episode
    was cancelled or preempted). At least one completion is used.

    Why a count: a decision the clock cut after k completions is replayed (bag verification) with
    ``max_completions = k``, the count its record holds (``Decision.completions``), independent of
    how fast the replaying host is."""

    max_s: float
    should_stop: Callable[[], bool] | None = None
    max_completions: int | None = None

    def __post_init__(self) -> None:
        if self.max_completions is not None and (isinstance(self.max_completions, bool)
                                                 or not isinstance(self.max_completions, int)
                                                 or self.max_completions < 1):
            raise ValueError(f"max_completions: {self.max_completions!r} must be a whole number >= 1 or None")

    def spent(self, elapsed_s: float, completions: int = 0) -> bool:
        """Whether to stop after ``completions`` completions and ``elapsed_s`` seconds of planning."""
        if self.max_completions is not None and completions >= self.max_completions:
            return True
        return elapsed_s >= self.max_s or (self.should_stop is not None and self.should_stop())


@dataclass(frozen=True)
class Decision:
    """One decision and what it was made from (JSON-ready through ``to_dict``)."""

    leaf: str
    method: Method
    belief: Mapping[str, float]
    first_actions: tuple[str, ...] = ()
    best_values: tuple[float, ...] = ()
    planning_time_s: float = 0.0
    seed: int = 0
    #: ``PlannerMaps.digest`` of the floor plans the decision was made with (None: no map), so bags,
    #: the nodes and the runner can check that they decided on the same maps.
    map_digest: str | None = None

    @property
    def completions(self) -> int:
        """Completions the decision rests on: one first action each (PROPHE-C, PROPHE-C+); 0 for
        the planners that sample none (greedy, random). Fewer than ``hallucinations`` when a
        ``PlanningBudget`` cut the decision short."""
        return len(self.first_actions)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (``decision_record``)."""
        return decision_record(self.leaf, self.method, self.belief, self.first_actions, self.best_values,
                               self.planning_time_s, self.seed, self.map_digest)

    def same_choice(self, other: Decision) -> bool:
        """Equal in everything but the planning time (determinism checks, replay verification)."""
        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("planning_time_s")
        theirs.pop("planning_time_s")
        return mine == theirs


def decision_record(
    leaf: str, method: Method, belief: Mapping[str, float], first_actions: Sequence[str],
    best_values: Sequence[float], planning_time_s: float, seed: int, map_digest: str | None = None,
) -> dict[str, Any]:
    """A decision as plain JSON types (episode records, the demo's rebuilt records); non-finite values
    (an unreachable best trajectory: -inf) become None. ``completions``: how many completions the
    decision rests on (one first action each; ``Decision.completions``)."""
    return {
        "leaf": leaf,
        "method": method.value,
        "belief": {k: float(v) for k, v in belief.items()},
        "completions": len(first_actions),
        "first_actions": list(first_actions),
        "best_values": [float(v) if math.isfinite(v) else None for v in best_values],
        "planning_time_s": float(planning_time_s),
        "seed": int(seed),
        "map_digest": map_digest,
    }


def map_digest_of(state: SearchState) -> str | None:
    """The digest a decision on ``state`` records (``Decision.map_digest``): its maps', None without."""
    return None if state.maps is None else state.maps.digest


class SearchPlanner(Protocol):
    method: Method

    def decide(self, state: SearchState) -> Decision: ...


def decision_seed_sequence(config: PlannerConfig, state: SearchState) -> np.random.SeedSequence:
    """The decision's seed sequence: ``SeedSequence([config.seed, decision_index])`` (the contract)."""
    if not isinstance(state.decision_index, int) or state.decision_index < 0:
        raise PlannerError(f"decision_index: {state.decision_index!r} must be a whole number >= 0")
    return np.random.SeedSequence([config.seed, state.decision_index])


#: ``Decision.seed`` fits a signed 64-bit integer (the wire format's ``Seed``).
SEED_MASK = 2**63 - 1


def derived_seed(sequence: np.random.SeedSequence) -> int:
    """The integer recorded as ``Decision.seed``: the first 64-bit word of the sequence's state,
    masked to 63 bits. Informative (it identifies the streams); replay uses (config.seed, index)."""
    return int(sequence.generate_state(1, dtype=np.uint64)[0]) & SEED_MASK


def observed_target_container(graph: SceneGraph, target: str) -> str | None:
    """The container of an already observed object of the target type, if any (lowest id).

    An episode whose target is visible before any decision (an object lying in the start room) is
    found without a step; the episode runner and the planner node both apply this rule.
    """
    holders = sorted(
        parent
        for node in graph.of_class(NodeClass.OBJECT)
        if node.label == target and (parent := graph.parent(node.id)) is not None
    )
    return holders[0] if holders else None


def untried_candidates(state: SearchState, rule: LeafRule) -> tuple[str, ...]:
    """Validate ``state`` and return its untried candidate leaves under ``rule`` (graph order); raise if none."""
    graph = state.graph
    if not isinstance(state.target, str) or not state.target:
        raise PlannerError(f"target: {state.target!r} must be a non-empty object type")
    if state.robot_node not in graph:
        raise PlannerError(f"robot_node {state.robot_node!r} is not in the observed graph")
    unknown = [nid for nid in state.tried if nid not in graph]
    if unknown:
        raise PlannerError(f"tried ids not in the observed graph: {sorted(unknown)}")
    candidates = tuple(nid for nid in graph.candidate_leaves(rule) if nid not in state.tried)
    if not candidates:
        raise NoCandidateLeaves(
            f"no untried candidate leaf left in the observed graph ({len(state.tried)} tried)"
        )
    return candidates
