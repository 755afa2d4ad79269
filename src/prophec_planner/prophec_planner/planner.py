"""The PROPHE-C search planner: one decision = hallucinate g completions, roll out m trajectories of
n leaves in each, execute the most frequent first action.

Per decision (``ProphecPlanner.decide``):

1. *Leaves*: the untried candidate leaves of the observed graph (``SceneGraph.candidate_leaves``).
   None left raises ``NoCandidateLeaves``.
2. *Hallucination* (``hallucination.hallucinate``): g completions, each from its own stream
   (``SeedSequence([config.seed, decision_index]).spawn(g)``), as array overlays on the observed graph;
   in a building with a floor-aware link model, as ``config.floor_hallucination`` says (``floor_layout``).
3. *Belief*: per completion, softmax(logits / temperature) over the known leaves plus the
   hallucinated rooms and furniture. Under the paper's leaf rule (``LeafRule.PAPER``, the default) a
   room that received hallucinated furniture is no leaf of that completion (belief 0, the rest
   renormalised): its furniture are, as in the observed graph. Under ``LeafRule.CONTAINERS`` a
   frontier room stays a leaf beside its hallucinated furniture (objects lie directly in rooms too).
4. *Rollouts* (``rollout.best_rollout``): m trajectories of n leaves, the best one's first action;
   a hallucinated first action is executed through its anchor, the known frontier room it hangs off.
5. *Execution*: the mode of the g executable first actions. Ties: the highest summed best value
   among the tied leaves, then the lowest leaf id (string order), so decisions are deterministic.

``Decision.belief`` of PROPHE-C is the belief mass each executable leaf stands for, averaged over
the g completions: a hallucinated node's mass is credited to its anchor. It sums to 1 and reduces to
the plain observed-graph belief when nothing is hallucinated (fully known scenario).

Prior logits are cached per (target, node class, context labels): the contract of the priors is that
a leaf's logit depends only on those (its label and its ancestors' labels), so hallucinated nodes,
whose contexts come from small vocabularies, cost a table look-up each.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import LeafRule, NodeClass, SceneGraph
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig

from prophec_planner.decision import (
    Decision,
    PlanningBudget,
    SearchState,
    decision_seed_sequence,
    derived_seed,
    map_digest_of,
    untried_candidates,
)
from prophec_planner.grid_metric import anchored_grid_distance, candidate_anchors
from prophec_planner.hallucination import (
    Completion,
    HallucinationGeometry,
    HallucinationTables,
    floor_layout,
)
from prophec_planner.leaf_scoring import ContextScorer, StructureCache, VocabularyLogits
from prophec_planner.priors import softmax_belief
from prophec_planner.rollout import GraphMetric, PointSet, rollout_values, top_k_trajectories
from prophec_planner.sampling import CompletionDraw, KnownRooms, completion_layout, decision_grid, iter_completion_draws

if TYPE_CHECKING:
    from prophec_planner.priors import Prior

LOG = logging.getLogger(__name__)


def is_frontier_room(graph: SceneGraph, node_id: str) -> bool:
    """A room whose contents were never observed (``SceneGraph.is_frontier_room``)."""
    return graph.is_frontier_room(node_id)


# -- completions as point sets (shared with PROPHE-C+) ---------------------------------------------


@dataclass(frozen=True)
class CompletionView:
    """One completion as a rollout sees it. Points: the known candidate leaves (candidate order), the
    completion's hallucinated nodes (completion order), then the robot (index ``belief.size``)."""

    points: PointSet
    belief: np.ndarray  # (L,) over the leaf points
    executable: np.ndarray  # (L,) candidate index each point is executed through (its anchor)
    noise: np.ndarray  # (m, L) the draw's trajectory noise
    plain: bool  # nothing hallucinated: the observed graph's own points and belief (shared objects)
    #: Floor code of every point, robot included (a link-model level where the model knows the
    #: floor's label); None in a floor-less graph. PROPHE-C+'s straight metric reads it.
    level: np.ndarray | None = None

    @property
    def robot(self) -> int:
        return int(self.belief.size)


@dataclass(frozen=True)
class DecisionInputs:
    candidates: tuple[str, ...]
    sequence: np.random.SeedSequence
    views: tuple[CompletionView, ...]


class CompletionBuilder:
    """Steps 1-3 of the module doc: candidates, g completions (``sampling.draw_completions``) and
    each completion's belief and points, as array overlays on the observed graph."""

    def __init__(self, prior: Prior, link_model: LinkModel, geometry: HallucinationGeometry | None = None) -> None:
        self.prior = prior
        self.tables = HallucinationTables(link_model, geometry)
        self.scorer = ContextScorer(prior)
        self._structures = StructureCache()
        self._softmax = softmax_belief

    def build(self, state: SearchState, config: PlannerConfig) -> DecisionInputs:
        candidates, sequence, views = self.build_lazily(state, config)
        return DecisionInputs(candidates, sequence, tuple(views))

    def build_lazily(
        self, state: SearchState, config: PlannerConfig
    ) -> tuple[tuple[str, ...], np.random.SeedSequence, Iterator[CompletionView]]:
        """Candidates, seed sequence and the completion views one at a time (an anytime planner stops
        early: each view's draws and distance matrices are made only when it is taken)."""
        sequence = decision_seed_sequence(config, state)
        candidates = untried_candidates(state, config.leaf_rule)
        graph = state.graph
        structure = self._structures.get(graph)
        metric = structure.metric
        index = metric.index
        known = np.fromiter((index[c] for c in candidates), dtype=int, count=len(candidates))
        count = known.size
        known_logits = self.scorer.known(
            graph, candidates, self._structures.leaf_keys(structure, graph, candidates), state.target
        )

        frontier_idx = np.array([i for i, c in enumerate(candidates) if is_frontier_room(graph, c)], dtype=int)
        frontier_rows = np.array([self.tables.row(graph.nodes[candidates[i]].label) for i in frontier_idx], dtype=int)
        frontier_positions = metric.positions[known[frontier_idx]]
        frontier_ids = [candidates[i] for i in frontier_idx]
        floors = floor_layout(graph, frontier_ids, self.tables.link_model, config.floor_hallucination)
        grid = decision_grid(state.maps, graph, state.robot_node, config, floors)
        known_rooms = None
        if config.hallucination_model is HallucinationModel.FITTED_FLOORS and frontier_idx.size:
            known_rooms = KnownRooms.of(graph, self.tables, frontier_ids, grid, per_floor=True)
            floors = completion_layout(config, floors, known_rooms)
        vocabulary: VocabularyLogits | FloorVocabulary | None = None
        if frontier_idx.size:
            root = graph.root
            suffix = (graph.nodes[root].label,) if root is not None else ()
            if floors is None:
                vocabulary = self.scorer.vocabulary(self.tables, suffix, state.target)
            else:
                vocabulary = FloorVocabulary.build(self.scorer, self.tables, suffix, state.target)

        robot = index[state.robot_node]
        known_slot = np.full(count, -1)
        known_slot[frontier_idx] = np.arange(frontier_idx.size)
        # Points: the known leaves, then (per completion) the hallucinated nodes, then the robot.
        known_points = (
            metric.port[known], metric.offset[known], metric.group[known], known_slot, metric.positions[known]
        )
        one = slice(robot, robot + 1)
        robot_points = (metric.port[one], metric.offset[one], metric.group[one], np.full(1, -1), metric.positions[one])
        # Frontier rooms carry their slot index even when a completion adds nothing: the matrix must
        # cover those slots (frontier slots share no tree, so it is all zeros).
        plain_points = _point_set(known_points, robot_points, None, metric, np.zeros((frontier_idx.size + 1,) * 2))
        plain_belief = self._softmax(known_logits, config.temperature)
        plain_executable = np.arange(count)
        known_level = _floor_codes(graph, (*candidates, state.robot_node), self.tables.link_model)
        draws = iter_completion_draws(
            self.tables, frontier_rows, frontier_positions, structure.room_count, count, config, sequence, floors,
            known_rooms if known_rooms is not None or not frontier_idx.size
            else KnownRooms.of(graph, self.tables, frontier_ids, grid),
        )
        return candidates, sequence, self._views(draws, config, known, known_points, robot_points, metric, frontier_idx,
                                                 known_logits, vocabulary, plain_points, plain_belief, plain_executable,
                                                 known_level)

    def _views(self, draws: Iterator[CompletionDraw], config: PlannerConfig, known: np.ndarray, known_points: Any,
               robot_points: Any, metric: Any, frontier_idx: np.ndarray, known_logits: np.ndarray, vocabulary: Any,
               plain_points: Any, plain_belief: np.ndarray, plain_executable: np.ndarray,
               known_level: np.ndarray | None) -> Iterator[CompletionView]:
        count = known.size
        for draw in draws:
            completion = draw.completion
            if completion.size == 0 or vocabulary is None:
                yield CompletionView(plain_points, plain_belief, plain_executable, draw.noise, True, known_level)
                continue
            hallucinated = (
                metric.port[known[frontier_idx[completion.anchor]]],
                completion.offset,
                np.where(completion.is_room, -1, metric.group_count + completion.slot),
                completion.slot,
                completion.positions,
            )
            points = _point_set(known_points, robot_points, hallucinated, metric, completion.slot_shared)
            belief = self._softmax(
                _completion_logits(known_logits, frontier_idx, completion, vocabulary), config.temperature
            )
            if config.leaf_rule is LeafRule.PAPER:
                belief = paper_leaf_belief(belief, count, frontier_idx, completion)
            executable = np.concatenate([plain_executable, frontier_idx[completion.anchor]])
            level = None
            if known_level is not None:
                hallucinated_level = (known_level[frontier_idx[completion.anchor]] if completion.slot_level is None
                                      else completion.slot_level[completion.slot])
                level = np.concatenate([known_level[:count], hallucinated_level, known_level[count:]])
            yield CompletionView(points, belief, executable, draw.noise, False, level)


def _floor_codes(graph: SceneGraph, ids: Sequence[str], link_model: LinkModel) -> np.ndarray | None:
    """Floor code of each node: its floor's level in ``link_model.floor_labels`` (the levels a
    building's completion uses), else a code of its own per floor; None in a floor-less graph."""
    floors = graph.of_class(NodeClass.FLOOR)
    if not floors:
        return None
    labels = link_model.floor_labels or ()
    code = {f.id: labels.index(f.label) if f.label in labels else len(labels) + i for i, f in enumerate(floors)}
    return np.array([code.get(graph.floor_of(node) or "", -1) for node in ids], dtype=int)


def mean_belief(inputs: DecisionInputs) -> dict[str, float]:
    """Belief mass each candidate stands for (a hallucinated node's credited to its anchor),
    averaged over the completions (see the module doc)."""
    count = len(inputs.candidates)
    total = np.zeros(count)
    for view in inputs.views:
        total += np.bincount(view.executable, weights=view.belief, minlength=count)
    return dict(zip(inputs.candidates, (total / len(inputs.views)).tolist()))


# -- PROPHE-C -------------------------------------------------------------------------------------


class ProphecPlanner:
    """PROPHE-C (see the module doc). ``prior`` implements ``priors.Prior``."""

    def __init__(
        self,
        method: Method,
        config: PlannerConfig,
        prior: Prior,
        link_model: LinkModel,
        geometry: HallucinationGeometry | None = None,
        grid_metric: bool = False,
    ) -> None:
        """``geometry``: where hallucinated nodes go (default: the tuned distances; ``prophec_tune``
        sweeps them). ``grid_metric``: measure between points on the decision's maps
        (``grid_metric.anchored_grid_distance``: the geodesic table's metres between anchors, the
        scene-graph metric where the grid gives none or without maps) instead of the scene graph."""
        self.method = Method(method)
        self.config = config
        self.prior = prior
        self.completions = CompletionBuilder(prior, link_model, geometry)
        #: Whether decisions read grid geodesics (the planner node then fills them ahead, ``TableWorker``).
        self.uses_geodesics = grid_metric
        self._mapless_said = False

    @property
    def tables(self) -> HallucinationTables:
        return self.completions.tables

    @property
    def scorer(self) -> ContextScorer:
        return self.completions.scorer

    def decide(self, state: SearchState, budget: PlanningBudget | None = None) -> Decision:
        return self.plan(state, budget).decision

    def plan(self, state: SearchState, budget: PlanningBudget | None = None) -> DecisionTrace:
        """The decision with what it was computed from, per completion (see ``CompletionTrace``).

        ``budget`` (anytime): completions are processed one at a time and the loop stops once the
        budget is spent (at least one is used; its clock starts after the decision's setup, which
        every decision does in full); the decision then rests on the first k of g completions,
        exactly what ``hallucinations = k`` would give. Without a budget, or when it is
        not hit, the decision is the plain one. Used: ``len(decision.first_actions)``.
        """
        started = time.perf_counter()
        config = self.config
        candidates, sequence, views = self.completions.build_lazily(state, config)
        # The budget cuts the sampling of completions, so it counts from here: the setup above (the
        # candidates' and the hallucination vocabulary's logits, whose phrase embeddings a language
        # model computes on first use) is done in full by every decision and must not decide, by
        # how long it took on a busy host, how many completions are left.
        sampling = time.perf_counter()
        used: list[CompletionView] = []
        traces: list[CompletionTrace] = []
        anchors = None
        if self.uses_geodesics and state.maps is not None:
            anchors = candidate_anchors(state.maps, state.graph, candidates, state.robot_node)
        elif self.uses_geodesics and not self._mapless_said:
            self._mapless_said = True
            LOG.info("%s: metric 'grid' without an occupancy grid: the scene-graph metric instead", self.method.value)
        for view in views:
            trajectories = top_k_trajectories(view.belief, view.noise, config.horizon)
            distance = view.points.pair_distance
            if anchors is not None:
                distance = anchored_grid_distance(view, anchors, distance)
            values = rollout_values(trajectories, view.belief, view.robot, distance, config.eta_per_m)
            best = int(np.argmax(values))
            traces.append(CompletionTrace(view.belief, view.executable, trajectories, values, best))
            used.append(view)
            if budget is not None and budget.spent(time.perf_counter() - sampling, len(used)):
                LOG.info("planning budget spent after %d of %d completions", len(used), config.hallucinations)
                break
        inputs = DecisionInputs(candidates, sequence, tuple(used))

        first = [trace.first_action for trace in traces]
        best_values = [trace.best_value for trace in traces]
        leaf = mode_of_first_actions(first, best_values, candidates)
        decision = Decision(
            leaf=candidates[leaf],
            method=self.method,
            belief=mean_belief(inputs),
            first_actions=tuple(candidates[i] for i in first),
            best_values=tuple(best_values),
            planning_time_s=time.perf_counter() - started,
            seed=derived_seed(inputs.sequence),
            map_digest=map_digest_of(state),
        )
        return DecisionTrace(decision, candidates, tuple(traces))


@dataclass(frozen=True)
class CompletionTrace:
    """What one completion contributed: its points are the known candidate leaves (in candidate
    order) followed by the completion's hallucinated nodes (in completion order)."""

    belief: np.ndarray  # (L,) belief over the points
    executable: np.ndarray  # (L,) candidate index each point is executed through (its anchor)
    trajectories: np.ndarray  # (m, k) point indices
    values: np.ndarray  # (m,) trajectory values
    best: int  # row of the best trajectory (the first among equal values)

    @property
    def first_action(self) -> int:
        """Candidate index of the best trajectory's first step (a hallucinated one via its anchor)."""
        return int(self.executable[self.trajectories[self.best, 0]])

    @property
    def best_value(self) -> float:
        return float(self.values[self.best])


@dataclass(frozen=True)
class DecisionTrace:
    """A decision and, per completion, the belief, trajectories and values it was made from."""

    decision: Decision
    candidates: tuple[str, ...]
    completions: tuple[CompletionTrace, ...]


def paper_leaf_belief(belief: np.ndarray, known: int, frontier_idx: np.ndarray, completion: Completion) -> np.ndarray:
    """``belief`` over [known leaves, hallucinated nodes] with the rooms that hold hallucinated
    furniture set to 0 and the rest renormalised (the paper's leaves of a completed graph).

    ``frontier_idx[s]`` is the known leaf of frontier slot ``s``; hallucinated rooms are nodes of the
    completion with ``is_room``. A completion without furniture returns ``belief`` unchanged."""
    furnished = np.unique(completion.slot[~completion.is_room])
    if furnished.size == 0:
        return belief
    out = belief.copy()
    frontier = furnished[furnished < frontier_idx.size]
    out[frontier_idx[frontier]] = 0.0
    rooms = np.flatnonzero(completion.is_room & np.isin(completion.slot, furnished))
    out[known + rooms] = 0.0
    return out / out.sum()  # > 0: the furniture that emptied those rooms keep their softmax mass


_Points = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # port, offset, group, slot, positions


def _point_set(
    known: _Points, robot: _Points, hallucinated: _Points | None, metric: GraphMetric, slot_shared: np.ndarray
) -> PointSet:
    parts = (known, robot) if hallucinated is None else (known, hallucinated, robot)
    port, offset, group, slot, positions = (np.concatenate(arrays) for arrays in zip(*parts))
    return PointSet(
        port=port,
        offset=offset,
        group=group,
        slot=slot,
        positions=positions,
        port_distance=metric.port_distance,
        slot_shared=slot_shared,
    )


@dataclass(frozen=True)
class FloorVocabulary:
    """``VocabularyLogits`` of every floor label of the link model, stacked: [level, row(, column)]
    (a hallucinated node's context ends with its floor's label and the building's)."""

    room_bare: np.ndarray  # (levels, rows)
    room_furnished: np.ndarray  # (levels, rows)
    furniture: np.ndarray  # (levels, rows, furniture columns)

    @classmethod
    def build(cls, scorer: ContextScorer, tables: HallucinationTables, suffix: tuple[str, ...],
              target: str) -> FloorVocabulary:
        labels = tables.link_model.floor_labels or ()
        per_floor = [scorer.vocabulary(tables, (label, *suffix), target) for label in labels]
        return cls(np.stack([v.room_bare for v in per_floor]), np.stack([v.room_furnished for v in per_floor]),
                   np.stack([v.furniture for v in per_floor]))


def _completion_logits(
    known_logits: np.ndarray, frontier_idx: np.ndarray, completion: Completion,
    vocabulary: VocabularyLogits | FloorVocabulary,
) -> np.ndarray:
    """Logits of the known leaves and the hallucinated nodes of one completion.

    A room that received hallucinated furniture is scored as a furnished room (what the prior says
    about the completed graph: for the domain prior, only the objects lying directly in it); a room
    without any keeps its bare logit.
    """
    if isinstance(vocabulary, FloorVocabulary):
        return _floor_completion_logits(known_logits, frontier_idx, completion, vocabulary)
    furnished = completion.furniture_per_slot() > 0
    logits = known_logits
    frontier_furnished = furnished[: frontier_idx.size]
    if frontier_furnished.any():
        logits = known_logits.copy()
        rows = completion.slot_row[: frontier_idx.size][frontier_furnished]
        logits[frontier_idx[frontier_furnished]] = vocabulary.room_furnished[rows]
    rows = completion.room_row
    room_logits = np.where(furnished[completion.slot], vocabulary.room_furnished[rows], vocabulary.room_bare[rows])
    furniture_logits = vocabulary.furniture[rows, np.maximum(completion.furniture_col, 0)]
    return np.concatenate([logits, np.where(completion.is_room, room_logits, furniture_logits)])


def _floor_completion_logits(
    known_logits: np.ndarray, frontier_idx: np.ndarray, completion: Completion, vocabulary: FloorVocabulary
) -> np.ndarray:
    """``_completion_logits`` of a building's completion: each node scored with its floor's row."""
    assert completion.slot_level is not None
    furnished = completion.furniture_per_slot() > 0
    logits = known_logits
    k = frontier_idx.size
    frontier_furnished = furnished[:k]
    if frontier_furnished.any():
        logits = known_logits.copy()
        rows = completion.slot_row[:k][frontier_furnished]
        levels = completion.slot_level[:k][frontier_furnished]
        logits[frontier_idx[frontier_furnished]] = vocabulary.room_furnished[levels, rows]
    rows = completion.room_row
    levels = completion.slot_level[completion.slot]
    room_logits = np.where(furnished[completion.slot], vocabulary.room_furnished[levels, rows],
                           vocabulary.room_bare[levels, rows])
    furniture_logits = vocabulary.furniture[levels, rows, np.maximum(completion.furniture_col, 0)]
    return np.concatenate([logits, np.where(completion.is_room, room_logits, furniture_logits)])


def mode_of_first_actions(first: Sequence[int], values: Sequence[float], candidates: Sequence[str]) -> int:
    """Most frequent first action; ties: highest summed best value, then lowest leaf id."""
    tally: dict[int, list[float]] = {}
    for action, value in zip(first, values):
        entry = tally.setdefault(action, [0.0, 0.0])
        entry[0] += 1
        entry[1] += value
    return min(tally, key=lambda a: (-tally[a][0], -tally[a][1], candidates[a]))
