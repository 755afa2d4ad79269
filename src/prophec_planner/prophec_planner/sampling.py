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
from prophec_msgs_py.search import FloorHallucination, HallucinationModel, PlannerConfig

from prophec_planner.fitted_floor_hallucination import FloorKnowledge, floor_fitted_tables, hallucinate_fitted_floors
from prophec_planner.fitted_hallucination import fitted_tables, hallucinate_fitted
from prophec_planner.hallucination import Completion, FloorLayout, HallucinationTables, floor_layout, hallucinate
from prophec_planner.planner_maps import PlannerMaps
from prophec_planner.unseen_space import FrontierSpace, frontier_space

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class KnownFloors:
    """What ``fitted_floors`` conditions on in a building: the graph's ``FloorLayout`` (taken under
    every ``floor_hallucination`` setting: the known floors are completed per floor under each) and
    the known rooms per floor."""

    layout: FloorLayout
    knowledge: FloorKnowledge


def _centre(points: list[tuple[float, float]]) -> tuple[float, float] | None:
    if not points:
        return None
    return (sum(p[0] for p in points) / len(points), sum(p[1] for p in points) / len(points))


@dataclass(frozen=True)
class KnownRooms:
    """What the ``fitted`` model conditions on besides the frontier: the table rows of every known
    room (and of the explored ones), the mean position (metres) of the explored rooms (None: none explored), the map's unseen
    space behind the frontier rooms (``space``; None: no grid, ``unseen_space``) and, for
    ``fitted_floors``, the same per floor (``floors``; None: a floor-less graph, a link model without
    per-floor tables, or not asked for)."""

    rows: tuple[int, ...]
    seen_centre: tuple[float, float] | None
    floors: KnownFloors | None = None
    space: FrontierSpace | None = None
    explored_rows: tuple[int, ...] = ()  # the rows of the explored rooms among ``rows``

    @classmethod
    def of(cls, graph: SceneGraph, tables: HallucinationTables, frontier: Sequence[str] | None = None,
           grid: OccupancyGrid | None = None, per_floor: bool = False) -> KnownRooms:
        """``frontier``: the frontier room ids in the order the sampler gets their rows; ``grid``: the
        occupancy grid of the robot's floor (with ``frontier``, gives ``space``); ``per_floor``: also
        the per-floor knowledge of ``fitted_floors`` (compiling the per-floor tables adds table rows,
        so it is done only when asked)."""
        rooms = graph.of_class(NodeClass.ROOM)
        centre = _centre([room.position for room in rooms if room.explored])
        rows = tuple(tables.row(room.label) for room in rooms)
        floors = None
        model = tables.link_model
        if per_floor and frontier and model.floor_completion is not None and model.floor_labels is not None:
            # Compiled first: they give every room type of their sets a table row, which the scorer's
            # vocabulary (built from the table rows before the completions are drawn) must cover.
            floor_fitted_tables(tables)
            layout = floor_layout(graph, frontier, model, FloorHallucination.ALL)
            if layout is not None:
                level_of = {floor_id: level for level, floor_id in layout.floor_ids.items()}
                levels = tuple(level_of[graph.floor_of(room.id) or ""] for room in rooms)
                explored: dict[int, list[tuple[float, float]]] = {}
                for room, level in zip(rooms, levels):
                    if room.explored:
                        explored.setdefault(level, []).append(room.position)
                centres = {level: c for level, points in explored.items() if (c := _centre(points)) is not None}
                floors = KnownFloors(layout, FloorKnowledge(rows, levels, centres, centre))
        space = frontier_space(grid, graph, frontier) if grid is not None and frontier else None
        explored_rows = tuple(row for row, room in zip(rows, rooms) if room.explored)
        return cls(rows, centre, floors, space, explored_rows)


def completion_layout(config: PlannerConfig, floors: FloorLayout | None, known: KnownRooms | None) -> FloorLayout | None:
    """The ``FloorLayout`` a decision's completions are drawn (and scored, and drawn as a graph) with:
    under ``fitted_floors`` with per-floor tables, ``known.floors``' (every setting completes the
    known floors per floor); else ``floors`` (``floor_layout`` under ``config.floor_hallucination``)."""
    if config.hallucination_model is HallucinationModel.FITTED_FLOORS and known is not None and known.floors is not None:
        return known.floors.layout
    return floors


#: The models that place their completion on the map where there is one (``decision_grid``).
_MAP_PLACED = (HallucinationModel.FITTED, HallucinationModel.FITTED_FLOORS)


def places_on_map(config: PlannerConfig) -> bool:
    """Whether ``config``'s completions are placed on the map's unseen space (``fitted`` models)."""
    return config.hallucination_model in _MAP_PLACED


def decision_grid(maps: PlannerMaps | None, graph: SceneGraph, robot_node: str, config: PlannerConfig,
                  floors: FloorLayout | None) -> OccupancyGrid | None:
    """The grid the ``fitted`` model (and ``fitted_floors`` on a floor-less graph) places on: the
    house's one plan in ``maps``. None without maps, wherever ``complete`` does not take the fitted path on a house (another model, a building's
    ``floors``: no unseen space is computed for nothing), and in a graph with floor nodes (a
    building drawn as one house: its frontier rooms lie on several plans, one grid cannot hold them)."""
    if maps is None or floors is not None or config.hallucination_model not in _MAP_PLACED:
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

    ``fitted_floors`` in a building with per-floor tables (``known.floors``) completes floor by floor
    (``fitted_floor_hallucination``); elsewhere it is ``fitted``. ``fitted`` takes the ``independent``
    path in buildings (``floors``), when the link model has no completion tables, or without
    ``known`` (nothing to condition on); it places its rooms and furniture on the map when
    ``known.space`` is set."""
    model = config.hallucination_model
    if model is HallucinationModel.OFF:
        return empty_completion(np.asarray(frontier_rows, dtype=int))
    if model is HallucinationModel.FITTED_FLOORS and known is not None and known.floors is not None:
        per_floor = floor_fitted_tables(tables)
        if per_floor is not None:
            return hallucinate_fitted_floors(tables, per_floor, known.floors.layout, frontier_rows, frontier_positions,
                                             known.floors.knowledge, config, rng)
    if model in (HallucinationModel.FITTED, HallucinationModel.FITTED_FLOORS) and floors is None and known is not None:
        compiled = fitted_tables(tables)
        if compiled is not None:
            return hallucinate_fitted(compiled, frontier_rows, frontier_positions, known.rows, config, rng,
                                      known.seen_centre, known.space, known.explored_rows)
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
