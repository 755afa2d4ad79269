"""The random draws of one PROPHE-C decision, apart from what is computed from them.

A decision consumes, per completion, one stream ``SeedSequence([seed, decision_index]).spawn(g)[i]``:
first the hallucinated completion (``complete``: the model ``PlannerConfig.hallucination_model``
names), then an (m, L) array of standard
exponentials, L = known candidate leaves + hallucinated nodes, from which the trajectories follow
once the belief is known (``rollout.top_k_trajectories``). Drawing them here, before any belief is
computed, lets the fast planner (``planner``) and its readable twin (``reference_planner``) consume
exactly the same samples, so their beliefs, trajectory values and decisions can be compared.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph
from prophec_msgs_py.search import HallucinationModel, PlannerConfig

from prophec_planner.fitted_hallucination import fitted_tables, hallucinate_fitted
from prophec_planner.hallucination import Completion, FloorLayout, HallucinationTables, hallucinate
from prophec_planner.planner_maps import PlannerMaps
from prophec_planner.unseen_space import FrontierSpace, frontier_space

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class KnownRooms:
    """What the ``fitted`` model conditions on besides the frontier: the table rows of every known
    room, the mean position (metres) of the explored rooms (None: none explored) and the map's unseen
    space behind the frontier rooms (None: no grid; ``unseen_space``)."""

    rows: tuple[int, ...]
    seen_centre: tuple[float, float] | None
    space: FrontierSpace | None = None

    @classmethod
    def of(cls, graph: SceneGraph, tables: HallucinationTables, grid: OccupancyGrid | None = None,
           frontier: Sequence[str] = ()) -> KnownRooms:
        """``grid``: the occupancy grid of the robot's floor, ``frontier``: the frontier room ids in
        the order the sampler gets their rows (both needed for ``space``)."""
        rooms = graph.of_class(NodeClass.ROOM)
        explored = [room.position for room in rooms if room.explored]
        centre = None
        if explored:
            centre = (sum(p[0] for p in explored) / len(explored), sum(p[1] for p in explored) / len(explored))
        space = frontier_space(grid, graph, frontier) if grid is not None and frontier else None
        return cls(tuple(tables.row(room.label) for room in rooms), centre, space)


def decision_grid(maps: PlannerMaps | None, graph: SceneGraph, robot_node: str, config: PlannerConfig,
                  floors: FloorLayout | None) -> OccupancyGrid | None:
    """The grid the ``fitted`` model places on: the house's one plan in ``maps``. None without maps,
    wherever ``complete`` does not take the fitted path on a house (another model, a building's
    ``floors``: no unseen space is computed for nothing), and in a graph with floor nodes (a
    building drawn as one house: its frontier rooms lie on several plans, one grid cannot hold them)."""
    if maps is None or floors is not None or config.hallucination_model is not HallucinationModel.FITTED:
        return None
    if graph.of_class(NodeClass.FLOOR):
        return None
    return maps.grid(graph.floor_of(robot_node))


def empty_completion(frontier_rows: np.ndarray) -> Completion:
    """The ``off`` model's completion: nothing hallucinated (the frontier slots only)."""
    none = np.zeros(0, dtype=int)
    frontier_size = frontier_rows.size
    return Completion(
        is_room=np.zeros(0, dtype=bool), room_row=none, furniture_col=none, anchor=none, offset=np.zeros(0),
        slot=none, positions=np.zeros((0, 2)), slot_parent=np.full(frontier_size, -1), slot_row=frontier_rows.astype(int),
        slot_shared=np.zeros((frontier_size + 1, frontier_size + 1)),
    )


def complete(
    tables: HallucinationTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_rooms: int,
    config: PlannerConfig,
    rng: np.random.Generator,
    floors: FloorLayout | None = None,
    known: KnownRooms | None = None,
) -> Completion:
    """One completion by the model ``config.hallucination_model`` names (``HallucinationModel``).

    ``fitted`` takes the ``independent`` path in buildings (``floors``), when the link model has no
    completion tables, or without ``known`` (nothing to condition on); it places its rooms and
    furniture on the map when ``known.space`` is set."""
    model = config.hallucination_model
    if model is HallucinationModel.OFF:
        return empty_completion(np.asarray(frontier_rows, dtype=int))
    if model is HallucinationModel.FITTED and floors is None and known is not None:
        compiled = fitted_tables(tables)
        if compiled is not None:
            return hallucinate_fitted(compiled, frontier_rows, frontier_positions, known.rows, config, rng,
                                      known.seen_centre, known.space)
        LOG.debug("link model %s has no completion tables: independent hallucination", tables.link_model.source)
    return hallucinate(tables, frontier_rows, frontier_positions, known_rooms, config, rng, floors)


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
    known: KnownRooms | None = None,
) -> list[CompletionDraw]:
    """The g completion draws of one decision (see the module doc), in stream order."""
    return list(iter_completion_draws(tables, frontier_rows, frontier_positions, known_rooms, known_leaves, config,
                                      sequence, floors, known))


def iter_completion_draws(
    tables: HallucinationTables,
    frontier_rows: np.ndarray,
    frontier_positions: np.ndarray,
    known_rooms: int,
    known_leaves: int,
    config: PlannerConfig,
    sequence: np.random.SeedSequence,
    floors: FloorLayout | None = None,
    known: KnownRooms | None = None,
) -> Iterator[CompletionDraw]:
    """The same draws one at a time: completion i depends only on stream i (``spawn`` keys do not
    depend on g), so an anytime planner that stops after k draws used exactly the first k of g."""
    for child in sequence.spawn(config.hallucinations):
        rng = np.random.default_rng(child)
        completion = complete(tables, frontier_rows, frontier_positions, known_rooms, config, rng, floors, known)
        noise = rng.standard_exponential(size=(config.trajectories, known_leaves + completion.size))
        yield CompletionDraw(completion, noise)
