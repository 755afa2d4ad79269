"""The paper's baselines behind the same ``SearchPlanner`` interface as PROPHE-C.

- ``RandomPlanner``: a uniformly random untried candidate leaf (seeded per decision like PROPHE-C).
- ``GreedyPlanner``: the maximum-likelihood leaf of the prior's belief over the observed candidates,
  ignoring distance; ties go to the lowest leaf id (string order) so decisions are deterministic.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner.decision import (
    Decision,
    SearchState,
    decision_seed_sequence,
    derived_seed,
    map_digest_of,
    untried_candidates,
)
from prophec_planner.leaf_scoring import ContextScorer, StructureCache
from prophec_planner.priors import softmax_belief

if TYPE_CHECKING:
    from prophec_planner.priors import Prior


class RandomPlanner:
    """Uniform random search over the untried candidate leaves."""

    method = Method.RANDOM

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config

    def decide(self, state: SearchState) -> Decision:
        started = time.perf_counter()
        sequence = decision_seed_sequence(self.config, state)
        candidates = untried_candidates(state, self.config.leaf_rule)
        rng = np.random.default_rng(sequence)
        choice = int(rng.integers(len(candidates)))
        share = 1.0 / len(candidates)
        return Decision(
            leaf=candidates[choice],
            method=self.method,
            belief={c: share for c in candidates},
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(sequence),
            map_digest=map_digest_of(state),
        )


class GreedyPlanner:
    """Greedy maximum likelihood under a prior (domain or language)."""

    def __init__(self, method: Method, config: PlannerConfig, prior: Prior) -> None:
        self.method = Method(method)
        self.config = config
        self.prior = prior
        self.scorer = ContextScorer(prior)
        self._structures = StructureCache()
        self._softmax = softmax_belief

    def decide(self, state: SearchState) -> Decision:
        started = time.perf_counter()
        sequence = decision_seed_sequence(self.config, state)
        candidates = untried_candidates(state, self.config.leaf_rule)
        graph = state.graph
        structure = self._structures.get(graph)
        logits = self.scorer.known(
            graph, candidates, self._structures.leaf_keys(structure, graph, candidates), state.target
        )
        belief = self._softmax(logits, self.config.temperature)
        best = belief.max()
        leaf = min(c for c, b in zip(candidates, belief.tolist()) if b == best)
        return Decision(
            leaf=leaf,
            method=self.method,
            belief=dict(zip(candidates, belief.tolist())),
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(sequence),
            map_digest=map_digest_of(state),
        )
