"""``prophec_hallucination_check``: do hallucinated completions look like the houses they complete?

For each problem of the evaluation (``problems.sample_problems``: same seed, same problems as
``prophec_evaluate``), the partially observed scenario's start (``World``) hides the rest of the
house; each model draws ``--completions`` completions of what is hidden and is compared with the
hidden truth. Models, side by side: ``independent`` (``hallucination.hallucinate``), ``fitted``
(``fitted_hallucination`` without a map), ``uniform`` (the independent sampler on tables where every
row is uniform over its vocabulary: a floor any model must beat) and ``fitted_map`` (the fitted
sampler given the house's occupancy grid, as a decision with ``SearchState.maps`` gets it: unseen
rooms and furniture in the unseen free space behind the frontier rooms, ``unseen_space``). Figures:

- *duplicate rate*: share of hidden rooms (frontier rooms and unseen rooms) holding two furniture
  pieces of one type;
- *repeated room type*: share of unseen rooms whose type occurs twice or more in the whole house
  (known rooms included); and the share of unseen rooms of each room type;
- *unseen rooms* per problem, *pieces per hidden room*;
- *target distance*: straight-line metres from the start room's position to the nearest container
  of the target, true (anywhere hidden) against imagined (the nearest hallucinated furniture whose
  type holds the target with probability >= ``CONTAINER_MIN_P`` under the link model): mean true,
  mean imagined, mean absolute error over (problem, completion) pairs that imagine one; and the same
  in grid metres (geodesic on the house's occupancy grid from the start room's stand point, merged
  cells of ``unseen_space.UNSEEN_CELL_M``; a true container at its stand point), with the share of
  imagined containers off the free floor (no free cell within ``grid_distances.SNAP_RADIUS_M``, or
  none reached from the start: a wall, outside the house);
- *log-likelihood* of the true hidden structure (the unseen room-type multiset given the known rooms,
  plus every hidden room's furniture multiset given its type), exactly under each model's sampling
  rule; each factor is floored at ``PROBABILITY_FLOOR`` so a zero does not hide the rest (the count
  of floored factors is shown); ``fitted_map`` draws the fitted structure but can leave a room out
  where the map has no unseen space for it, so no exact likelihood is given for it.

Truth figures carry a 95 % percentile-bootstrap interval over problems (resampling problems).
Positions are not in the likelihood (a model of positions is compared through the target distance).
"""

from __future__ import annotations

import itertools
import logging
import math
import shlex
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from prophec_msgs_py.cli_errors import CliParser, report_bad_input
from prophec_msgs_py.completion_model import set_key, set_labels
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph
from prophec_msgs_py.search import HallucinationModel, PlannerConfig, Scenario

from prophec_sim.evaluation.problems import EvaluationError, HouseSource, sample_problems

LOG = logging.getLogger(__name__)

#: Link-model probability of the target on a furniture type above which a hallucinated piece of that
#: type counts as an imagined container (the fitted tables' smoothing puts unseen pairs near 1e-4).
CONTAINER_MIN_P = 0.01
#: Smallest probability a likelihood factor is given (log 1e-6 = -13.8 nats).
PROBABILITY_FLOOR = 1e-6
#: Completions per problem and model, problems, and bootstrap resamples, by default.
DEFAULT_COMPLETIONS = 10
DEFAULT_PROBLEMS = 250
BOOTSTRAP_RESAMPLES = 2000
MODELS = ("independent", "fitted", "uniform", "fitted_map")
#: Models whose exact likelihood the check computes (``fitted_map``'s placements can drop rooms).
LIKELIHOOD_MODELS = ("independent", "fitted", "uniform")
DEFAULT_OUT = Path("docs/evaluation/hallucination_check.md")
#: How to read the table (written under it).
READING = """## Reading the table

Each problem is one of `prophec_evaluate`'s (same seed, same houses, start rooms and targets). The
partially observed start knows the start room (explored), its furniture and its neighbours
(unexplored); the *hidden part* is everything else: the furniture of the neighbours (the frontier
rooms) and the rooms not yet known with their furniture. *truth* is that hidden part, with a 95 %
percentile-bootstrap interval over problems; each model drew the given completions per problem.

- `independent`: the link model's per-piece tables (a piece count, then each type on its own; room
  types off the parent's adjacency row). `fitted`: the joint tables fitted on houses 0..499
  (`prophec_planner/fitted_hallucination.py`), without a map. `uniform`: the independent sampler on
  tables uniform over the same vocabulary (a floor every model must beat). `fitted_map`: the fitted
  sampler given the house's occupancy grid (unseen rooms and furniture in the unseen free space
  behind the frontier rooms); no exact likelihood (the map can leave a room out).
- *log-likelihood*: exact probability of the hidden structure (unseen room-type multiset given the
  known rooms, and every hidden room's furniture multiset given its type) under each model's own
  sampling rule, each factor floored at 1e-6; positions are not part of it. A floored `fitted`
  factor is a furniture set that houses 0..499 never hold (their room sets are smoothed over every
  multiset of the types and sizes they hold, `prophec_msgs_py/statistics.py`).
- *target*: straight-line metres from the start room's position; an imagined container is a
  hallucinated furniture piece whose type holds the target with probability >= 0.01. *grid m*: the
  geodesic metres on the occupancy grid from the start room's stand point (a true container at its
  stand point; an imagined one off the free floor is counted in its own row, not in the mean).

Module doc: `prophec_sim/evaluation/hallucination_check.py`.
"""


def uniform_link_model(model: LinkModel) -> LinkModel:
    """``model`` with every table row uniform over its vocabulary (counts over 0..the largest seen)."""
    rooms = sorted(model.room_type)
    furniture = sorted(model.furniture_types)
    most_rooms = max(int(k) for k in model.room_count)
    most_pieces = max(int(k) for row in model.furniture_count.values() for k in row)

    def uniform(keys: Sequence[str]) -> dict[str, float]:
        return {k: 1.0 / len(keys) for k in keys}

    return replace(
        model,
        room_count=uniform([str(n) for n in range(1, most_rooms + 1)]),
        room_type=uniform(rooms),
        room_adjacency={r: uniform(rooms) for r in rooms},
        furniture_count={r: uniform([str(n) for n in range(most_pieces + 1)]) for r in rooms},
        furniture_given_room={r: uniform(furniture) for r in rooms},
        source=f"uniform over the vocabulary of {model.source}",
        completion=None,
    ).validate()


@dataclass
class Hidden:
    """One problem's hidden truth and what is known."""

    known_labels: list[str]
    frontier_labels: list[str]
    frontier_positions: list[tuple[float, float]]
    frontier_furniture: list[list[str]]
    unseen_labels: list[str]
    unseen_furniture: list[list[str]]
    seen_centre: tuple[float, float] | None
    robot: tuple[float, float]
    target: str
    true_container_m: float
    frontier_ids: tuple[str, ...] = ()
    true_container_grid_m: float = math.nan  # grid metres from the start room's stand point
    explored_labels: list[str] = field(default_factory=list)


def hidden_truth(house_graph: SceneGraph, observed: SceneGraph, start_room: str, target: str,
                 from_start: GridDistance | None = None) -> Hidden:
    """What the partially observed start hides of ``house_graph`` (module doc); ``from_start``: grid
    metres from the start room (None: no grid)."""
    known = [n for n in observed.of_class(NodeClass.ROOM)]
    frontier = [n for n in known if observed.is_frontier_room(n.id)]
    known_ids = {n.id for n in known}
    unseen = [n for n in house_graph.of_class(NodeClass.ROOM) if n.id not in known_ids]

    def furniture(room_id: str) -> list[str]:
        return sorted(house_graph.node(c).label for c in house_graph.children(room_id)
                      if house_graph.node(c).node_class is NodeClass.FURNITURE)

    explored = [n.position for n in known if n.explored]
    centre = (float(np.mean([p[0] for p in explored])), float(np.mean([p[1] for p in explored]))) if explored else None
    robot = house_graph.node(start_room).position
    containers = []
    stands = []
    for node in house_graph.of_class(NodeClass.OBJECT):
        if node.label == target:
            parent = house_graph.parent(node.id)
            if parent is not None:
                containers.append(house_graph.node(parent).position)
                stands.append(house_graph.node(parent).stand_point)
    true_m = min((math.dist(robot, p) for p in containers), default=math.nan)
    grid_m = math.nan
    if from_start is not None:
        reached = [d for d in (from_start(p) for p in stands) if math.isfinite(d)]
        grid_m = min(reached, default=math.nan)
    return Hidden(
        known_labels=[n.label for n in known],
        frontier_labels=[n.label for n in frontier],
        frontier_positions=[n.position for n in frontier],
        frontier_furniture=[furniture(n.id) for n in frontier],
        unseen_labels=[n.label for n in unseen],
        unseen_furniture=[furniture(n.id) for n in unseen],
        seen_centre=centre,
        robot=robot,
        target=target,
        true_container_m=true_m,
        frontier_ids=tuple(n.id for n in frontier),
        true_container_grid_m=grid_m,
        explored_labels=[n.label for n in known if n.explored],
    )


class GridDistance:
    """Grid metres from one point to others on an occupancy grid (``unseen_space``'s merged cells):
    a point snaps to a free cell within ``SNAP_RADIUS_M``; nan off the free floor or unreached."""

    def __init__(self, grid: OccupancyGrid, start: tuple[float, float]) -> None:
        from prophec_planner.unseen_space import KnownRoom, snap_cell, unseen_space

        self._space = unseen_space(grid, [KnownRoom(start, True)])
        self._snap = snap_cell

    def __call__(self, point: tuple[float, float]) -> float:
        space = self._space
        flat = self._snap(space.free, space.resolution_m, space.origin, point)
        if flat is None:
            return math.nan
        distance = float(space.distance_m.flat[flat])
        return distance if math.isfinite(distance) else math.nan


# -- exact likelihoods --------------------------------------------------------------------------------


def _independent_unseen_p(tables, hidden: Hidden, config: PlannerConfig) -> float:
    """P(unseen room-type multiset | known) under ``hallucination.hallucinate``'s rule: a count from
    ``room_count`` given the known rooms, then each room off a uniformly chosen slot, its type from
    the parent's adjacency row; summed over the distinct orders of the multiset."""
    k = len(hidden.frontier_labels)
    unseen = hidden.unseen_labels
    if k == 0:
        return 1.0 if not unseen else 0.0
    distribution = tables.extra_room_distribution(len(hidden.known_labels), config.max_rooms)
    if distribution is None:
        return 1.0 if not unseen else 0.0
    values, cdf = distribution
    p_count = 0.0
    previous = 0.0
    for value, c in zip(values, cdf):
        if value == len(unseen):
            p_count = c - previous
        previous = c
    if p_count == 0.0 or not unseen:
        return p_count
    adjacency = tables._adjacency_p / np.maximum(tables._adjacency_p.sum(axis=1, keepdims=True), 1e-300)
    columns = {name: j for j, name in enumerate(tables.neighbour_labels)}
    if any(name not in columns for name in unseen):
        return 0.0
    frontier_rows = [tables.row(label) for label in hidden.frontier_labels]
    total = 0.0
    for order in set(itertools.permutations(unseen)):
        rows = list(frontier_rows)
        p = 1.0
        for name in order:
            p *= float(np.mean([adjacency[r, columns[name]] for r in rows]))
            rows.append(tables.row(name))
        total += p
    return p_count * total


def _independent_furniture_p(tables, room_label: str, pieces: Sequence[str], cap: int) -> float:
    """P(furniture multiset | room type) under the independent rule: min(count, cap), then i.i.d. types."""
    link = tables.link_model
    count_row = link.furniture_count.get(room_label)
    type_row = link.furniture_given_room.get(room_label)
    n = len(pieces)
    if not count_row or not type_row:
        return 1.0 if n == 0 else 0.0
    if n > cap:
        return 0.0
    p_count = sum(p for key, p in count_row.items() if min(int(key), cap) == n)
    total = sum(type_row.values())
    p = p_count * math.factorial(n)
    for name, m in Counter(pieces).items():
        p *= (type_row.get(name, 0.0) / total) ** m / math.factorial(m)
    return p


def _fitted_unseen_p(link: LinkModel, hidden: Hidden, config: PlannerConfig) -> float:
    if not hidden.frontier_labels:
        return 1.0 if not hidden.unseen_labels else 0.0
    known = Counter(hidden.known_labels)
    truth = Counter(hidden.known_labels) + Counter(hidden.unseen_labels)
    candidates: list[tuple[int, float, bool]] = []  # (unseen rooms, p, is the truth)
    for key, p in link.completion.room_sets.items():
        house = Counter(set_labels(key))
        if p > 0 and sum(house.values()) <= config.max_rooms and all(house[n] >= c for n, c in known.items()):
            ways = math.prod(math.comb(house[n], c) for n, c in known.items())
            ways /= math.comb(sum(house.values()), len(hidden.known_labels))
            unseen = house - known
            for room in hidden.explored_labels:
                for name, count in unseen.items():
                    ways *= (1.0 - link.completion.adjacent_given_types.get(room, {}).get(name, 0.0)) ** count
            if ways <= 0.0:
                continue
            candidates.append((sum(house.values()) - len(hidden.known_labels), p * ways, house == truth))
    if not candidates:
        return 1.0 if not hidden.unseen_labels else 0.0
    row = link.completion.unseen_room_count.get(str(len(hidden.known_labels)), {})
    by_count: dict[int, float] = {}
    for u, p, _ in candidates:
        by_count[u] = by_count.get(u, 0.0) + p
    given = {u: row.get(str(u), 0.0) for u in by_count}
    if sum(given.values()) > 0:
        weights = [(given[u] * p / by_count[u], hit) for u, p, hit in candidates]
    else:
        weights = [(p, hit) for _, p, hit in candidates]
    total = sum(w for w, _ in weights)
    return sum(w for w, hit in weights if hit) / total


def _fitted_furniture_p(link: LinkModel, room_label: str, pieces: Sequence[str], cap: int) -> float:
    row = link.completion.furniture_sets.get(room_label)
    if not row:
        return 1.0 if not pieces else 0.0
    allowed = {k: p for k, p in row.items() if len(set_labels(k)) <= cap}
    mass = sum(allowed.values())
    return allowed.get(set_key(pieces), 0.0) / mass if mass > 0 else (1.0 if not pieces else 0.0)


def log_likelihood(model: str, tables, hidden: Hidden, config: PlannerConfig) -> tuple[float, int]:
    """(log-likelihood of the hidden structure, factors floored) under ``model`` (module doc)."""
    cap = config.max_furniture_per_room
    rooms = list(zip(hidden.frontier_labels, hidden.frontier_furniture)) + list(zip(hidden.unseen_labels, hidden.unseen_furniture))
    if model == "fitted":
        factors = [_fitted_unseen_p(tables.link_model, hidden, config)]
        factors += [_fitted_furniture_p(tables.link_model, label, pieces, cap) for label, pieces in rooms]
    else:
        factors = [_independent_unseen_p(tables, hidden, config)]
        factors += [_independent_furniture_p(tables, label, pieces, cap) for label, pieces in rooms]
    floored = sum(1 for f in factors if f < PROBABILITY_FLOOR)
    return float(sum(math.log(max(f, PROBABILITY_FLOOR)) for f in factors)), floored


# -- sampled statistics -------------------------------------------------------------------------------


@dataclass
class Tally:
    """Per-problem sums of one model (or of the truth), for ratios and bootstrap intervals."""

    rooms: list[int] = field(default_factory=list)
    duplicates: list[int] = field(default_factory=list)
    pieces: list[int] = field(default_factory=list)
    unseen: list[int] = field(default_factory=list)
    repeated: list[int] = field(default_factory=list)
    unseen_types: list[Counter] = field(default_factory=list)
    draws: list[int] = field(default_factory=list)

    def add(self, draws: int, rooms: list[tuple[str, list[str]]], unseen: list[str], known: list[str]) -> None:
        """Add one problem's ``draws`` completions summed (hidden rooms with their furniture, unseen
        room labels); repeated room types are counted here for one draw, else by ``add_repeated``."""
        self.draws.append(draws)
        self.rooms.append(len(rooms))
        self.duplicates.append(sum(1 for _, pieces in rooms if len(set(pieces)) < len(pieces)))
        self.pieces.append(sum(len(pieces) for _, pieces in rooms))
        self.unseen.append(len(unseen))
        self.unseen_types.append(Counter(unseen))
        self.repeated.append(_repeated(unseen, known) if draws == 1 else 0)

    def add_repeated(self, value: int) -> None:
        self.repeated[-1] += value


def _repeated(unseen: Sequence[str], known: Sequence[str]) -> int:
    house = Counter(known) + Counter(unseen)
    return sum(1 for name in unseen if house[name] >= 2)


def ratio_interval(num: Sequence[float], den: Sequence[float], rng: np.random.Generator,
                   resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float, float]:
    """sum(num) / sum(den) with a percentile-bootstrap 95 % interval over problems."""
    num_a, den_a = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    if den_a.sum() == 0:
        return math.nan, math.nan, math.nan
    picks = rng.integers(0, num_a.size, size=(resamples, num_a.size))
    sums = den_a[picks].sum(axis=1)
    ratios = np.divide(num_a[picks].sum(axis=1), sums, out=np.full(resamples, np.nan), where=sums > 0)
    low, high = np.nanpercentile(ratios, [2.5, 97.5])
    return float(num_a.sum() / den_a.sum()), float(low), float(high)


@dataclass
class CheckResult:
    problems: int
    completions: int
    room_types: list[str]
    tallies: dict[str, Tally]
    likelihood: dict[str, list[float]]
    floored: dict[str, int]
    target: dict[str, list[float]]  # model -> [sum |imagined - true|, sum imagined, pairs, draws]
    true_target_m: list[float]
    #: model -> [sum |imagined - true| grid m, sum imagined grid m, pairs, imagined containers, off the floor]
    grid_target: dict[str, list[float]] = field(default_factory=dict)
    true_target_grid_m: list[float] = field(default_factory=list)


def run_check(source: HouseSource, problems: int, completions: int, seed: int, config: PlannerConfig) -> CheckResult:
    """Draw and tally (module doc)."""
    from prophec_planner.fitted_hallucination import fitted_tables, hallucinate_fitted
    from prophec_planner.hallucination import HallucinationTables, hallucinate
    from prophec_planner.unseen_space import frontier_space

    from prophec_sim.world.household import World

    link = source.link_model()
    if link.completion is None:
        raise EvaluationError(f"link model {link.source!r} has no completion tables: refit it (prophec_fit_link_model)")
    fitted_on_map = HallucinationTables(link)
    tables = {"independent": HallucinationTables(link), "fitted": HallucinationTables(link),
              "uniform": HallucinationTables(uniform_link_model(link)), "fitted_map": fitted_on_map}
    compiled = fitted_tables(tables["fitted"])
    compiled_on_map = fitted_tables(fitted_on_map)
    specs = sample_problems(source, problems, seed)
    room_types = sorted(link.room_type)
    tallies = {name: Tally() for name in ("truth", *MODELS)}
    likelihood: dict[str, list[float]] = {name: [] for name in LIKELIHOOD_MODELS}
    floored = dict.fromkeys(LIKELIHOOD_MODELS, 0)
    target = {name: [0.0, 0.0, 0.0, 0.0] for name in MODELS}
    grid_target = {name: [0.0, 0.0, 0.0, 0.0, 0.0] for name in MODELS}
    true_target: list[float] = []
    true_grid: list[float] = []
    for index, spec in enumerate(specs):
        house = source.load(spec.house_ref)
        world = World(house, Scenario.PARTIALLY_OBSERVED, spec.start_room, spec.target)
        grid = house.grid
        from_start = GridDistance(grid, house.graph.node(spec.start_room).stand_point) if grid is not None else None
        hidden = hidden_truth(house.graph, world.observed, spec.start_room, spec.target, from_start)
        true_target.append(hidden.true_container_m)
        true_grid.append(hidden.true_container_grid_m)
        space = (frontier_space(grid, world.observed, hidden.frontier_ids)
                 if grid is not None and hidden.frontier_ids else None)
        truth_rooms = list(zip(hidden.frontier_labels, hidden.frontier_furniture)) + list(zip(hidden.unseen_labels, hidden.unseen_furniture))
        tallies["truth"].add(1, truth_rooms, hidden.unseen_labels, hidden.known_labels)
        holders = {f for f, row in link.object_given_furniture.items() if row.get(spec.target, 0.0) >= CONTAINER_MIN_P}
        for name in MODELS:
            t = tables[name]
            if name in LIKELIHOOD_MODELS:
                ll, low = log_likelihood(name, t, hidden, config)
                likelihood[name].append(ll)
                floored[name] += low
            rng = np.random.default_rng([seed, index, MODELS.index(name)])
            rows = np.array([t.row(label) for label in hidden.frontier_labels], dtype=int)
            positions = np.array(hidden.frontier_positions, dtype=float).reshape(-1, 2)
            known_rows = [t.row(label) for label in hidden.known_labels]
            explored_rows = [t.row(label) for label in hidden.explored_labels]
            all_rooms: list[tuple[str, list[str]]] = []
            all_unseen: list[str] = []
            repeated = 0
            for _ in range(completions):
                if name == "fitted":
                    c = hallucinate_fitted(compiled, rows, positions, known_rows, config, rng, hidden.seen_centre,
                                           explored_room_rows=explored_rows)
                elif name == "fitted_map":
                    c = hallucinate_fitted(compiled_on_map, rows, positions, known_rows, config, rng,
                                           hidden.seen_centre, space, explored_rows)
                else:
                    c = hallucinate(t, rows, positions, len(known_rows), config, rng)
                slot_labels = [t.room_labels[r] for r in c.slot_row.tolist()]
                pieces: list[list[str]] = [[] for _ in slot_labels]
                best = math.inf
                best_grid = math.inf
                for is_room, slot, col, pos in zip(c.is_room.tolist(), c.slot.tolist(), c.furniture_col.tolist(),
                                                   c.positions.tolist()):
                    if not is_room:
                        label = t.furniture_labels[col]
                        pieces[slot].append(label)
                        if label in holders:
                            best = min(best, math.dist(hidden.robot, pos))
                            if from_start is not None:
                                metres = from_start(tuple(pos))
                                grid_target[name][3] += 1
                                if math.isfinite(metres):
                                    best_grid = min(best_grid, metres)
                                else:
                                    grid_target[name][4] += 1
                unseen = slot_labels[len(hidden.frontier_labels):]
                all_rooms += list(zip(slot_labels, pieces))
                all_unseen += unseen
                repeated += _repeated(unseen, hidden.known_labels)
                target[name][3] += 1
                if math.isfinite(best) and math.isfinite(hidden.true_container_m):
                    target[name][0] += abs(best - hidden.true_container_m)
                    target[name][1] += best
                    target[name][2] += 1
                if math.isfinite(best_grid) and math.isfinite(hidden.true_container_grid_m):
                    grid_target[name][0] += abs(best_grid - hidden.true_container_grid_m)
                    grid_target[name][1] += best_grid
                    grid_target[name][2] += 1
            tallies[name].add(completions, all_rooms, all_unseen, hidden.known_labels)
            tallies[name].add_repeated(repeated)
        if (index + 1) % 50 == 0:
            LOG.info("%d / %d problems", index + 1, len(specs))
    return CheckResult(len(specs), completions, room_types, tallies, likelihood, floored, target, true_target,
                       grid_target, true_grid)


def markdown(result: CheckResult, seed: int, command: str) -> str:
    rng = np.random.default_rng(seed)
    names = ("truth", *MODELS)
    t = result.tallies

    def share(num: list[float], den: list[float], with_interval: bool) -> str:
        value, low, high = ratio_interval(num, den, rng)
        if not math.isfinite(value):
            return "n/a"
        return f"{value:.3f} [{low:.3f}, {high:.3f}]" if with_interval else f"{value:.3f}"

    header = "| figure | truth (hidden part) [95% CI] | " + " | ".join(f"`{m}`" for m in MODELS) + " |"
    lines = [f"Command: `{command}`", "",
             f"{result.problems} problems, {result.completions} completions per problem and model.", "",
             header, "|---|---|" + "---|" * len(MODELS)]

    def row(title: str, num_of, den_of) -> None:
        cells = [share(num_of(t[n]), den_of(t[n]), n == "truth") for n in names]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")

    row("hidden rooms holding two pieces of one type", lambda x: x.duplicates, lambda x: x.rooms)
    row("unseen rooms whose type occurs twice in the house", lambda x: x.repeated, lambda x: x.unseen)
    row("unseen rooms per problem", lambda x: x.unseen, lambda x: x.draws)
    row("furniture pieces per hidden room", lambda x: x.pieces, lambda x: x.rooms)
    for room in result.room_types:
        row(f"share of unseen rooms: {room}", lambda x, r=room: [c[r] for c in x.unseen_types], lambda x: x.unseen)
    true_m = np.array(result.true_target_m)
    lines.append(f"| target: straight-line m to the nearest true container (mean) | {np.nanmean(true_m):.2f} | "
                 + " | ".join("" for _ in MODELS) + " |")
    lines.append("| target: m to the nearest imagined container (mean) | | "
                 + " | ".join(f"{v[1] / v[2]:.2f}" if v[2] else "n/a" for v in (result.target[m] for m in MODELS)) + " |")
    lines.append("| target: mean abs. error imagined - true (m) | | "
                 + " | ".join(f"{v[0] / v[2]:.2f}" if v[2] else "n/a" for v in (result.target[m] for m in MODELS)) + " |")
    lines.append("| target: completions imagining a container | | "
                 + " | ".join(f"{v[2] / v[3]:.3f}" if v[3] else "n/a" for v in (result.target[m] for m in MODELS)) + " |")
    true_grid = np.array(result.true_target_grid_m, dtype=float)
    if result.grid_target and np.isfinite(true_grid).any():
        grid = [result.grid_target[m] for m in MODELS]
        lines.append(f"| target: grid m to the nearest true container (mean) | {np.nanmean(true_grid):.2f} | "
                     + " | ".join("" for _ in MODELS) + " |")
        lines.append("| target: grid m to the nearest imagined container on the floor (mean) | | "
                     + " | ".join(f"{v[1] / v[2]:.2f}" if v[2] else "n/a" for v in grid) + " |")
        lines.append("| target: mean abs. error imagined - true (grid m) | | "
                     + " | ".join(f"{v[0] / v[2]:.2f}" if v[2] else "n/a" for v in grid) + " |")
        lines.append("| target: imagined containers off the free floor (share) | | "
                     + " | ".join(f"{v[4] / v[3]:.3f}" if v[3] else "n/a" for v in grid) + " |")
    lines.append("| log-likelihood of the hidden structure, nats per problem (mean [95% CI]) | | "
                 + " | ".join(_mean_ci(result.likelihood[m], rng) if m in result.likelihood else "n/a"
                              for m in MODELS) + " |")
    lines.append(f"| likelihood factors floored at {PROBABILITY_FLOOR:g} | | "
                 + " | ".join(str(result.floored[m]) if m in result.floored else "n/a" for m in MODELS) + " |")
    return "\n".join(lines) + "\n"


def _mean_ci(values: Sequence[float], rng: np.random.Generator) -> str:
    a = np.asarray(values, dtype=float)
    means = a[rng.integers(0, a.size, size=(BOOTSTRAP_RESAMPLES, a.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return f"{a.mean():.2f} [{low:.2f}, {high:.2f}]"


def main(argv: Sequence[str] | None = None) -> int:
    """``prophec_hallucination_check --dataset DIR --split test``: print the table, write it to --out."""
    from prophec_msgs_py.dataset import Split

    parser = CliParser(prog="prophec_hallucination_check", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", type=Path, required=True, help="data-set folder (house_NNNN.json + PNG)")
    parser.add_argument("--split", choices=[s.value for s in Split], default=Split.TEST.value,
                        help="houses the problems are drawn from (default test)")
    parser.add_argument("--problems", type=int, default=DEFAULT_PROBLEMS, help=f"problems (default {DEFAULT_PROBLEMS})")
    parser.add_argument("--completions", type=int, default=DEFAULT_COMPLETIONS,
                        help=f"completions per problem and model (default {DEFAULT_COMPLETIONS})")
    parser.add_argument("--seed", type=int, default=0, help="problem seed (prophec_evaluate's) and sampling seed")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"markdown file to write (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.problems < 1 or args.completions < 1:
            raise EvaluationError("--problems and --completions must be whole numbers >= 1")
        if args.seed < 0:
            raise EvaluationError(f"--seed: {args.seed} must be >= 0")
        if not args.dataset.is_dir():
            raise EvaluationError(f"--dataset: {args.dataset} is not a folder")
        source = HouseSource(args.dataset, split=args.split)
        config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
        result = run_check(source, args.problems, args.completions, args.seed, config)
        command = "prophec_hallucination_check " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
        text = markdown(result, args.seed, command)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(f"# Hallucination check ({args.split} split)\n\n{text}\n{READING}", encoding="utf-8")
    except (EvaluationError, ValueError, OSError) as err:
        return report_bad_input("prophec_hallucination_check", err)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
