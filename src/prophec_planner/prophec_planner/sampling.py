"""The random draws of one PROPHE-C decision, apart from what is computed from them.

A decision consumes, per completion, one stream ``SeedSequence([seed, decision_index]).spawn(g)[i]``:
first the hallucinated completion (``hallucination.hallucinate``), then an (m, L) array of standard
exponentials, L = known candidate leaves + hallucinated nodes, from which the trajectories follow
once the belief is known (``rollout.top_k_trajectories``). Drawing them here, before any belief is
computed, lets the fast planner (``planner``) and its readable twin (``reference_planner``) consume
exactly the same samples, so their beliefs, trajectory values and decisions can be compared.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from prophec_msgs_py.search import PlannerConfig

from prophec_planner.hallucination import Completion, FloorLayout, HallucinationTables, hallucinate


@dataclass(frozen=True)
class CompletionDraw:
    """One completion's samples: the hallucinated nodes and the trajectory noise."""

    completion: Completion
    noise: np.ndarray  # (trajectories, known leaves + completion.size) standard exponentials


def draw_completions(
    tables: HallucinationTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_rooms: int,
    known_leaves: int,
    config: PlannerConfig,
    sequence: np.random.SeedSequence,
    floors: FloorLayout | None = None,
) -> list[CompletionDraw]:
    """The g completion draws of one decision (see the module doc), in stream order."""
    return list(iter_completion_draws(tables, frontier_rows, frontier_positions, known_rooms, known_leaves, config,
                                      sequence, floors))


def iter_completion_draws(
    tables: HallucinationTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_rooms: int,
    known_leaves: int,
    config: PlannerConfig,
    sequence: np.random.SeedSequence,
    floors: FloorLayout | None = None,
) -> Iterator[CompletionDraw]:
    """The same draws one at a time: completion i depends only on stream i (``spawn`` keys do not
    depend on g), so an anytime planner that stops after k draws used exactly the first k of g."""
    for child in sequence.spawn(config.hallucinations):
        rng = np.random.default_rng(child)
        completion = hallucinate(tables, frontier_rows, frontier_positions, known_rooms, config, rng, floors)
        noise = rng.standard_exponential(size=(config.trajectories, known_leaves + completion.size))
        yield CompletionDraw(completion, noise)
