"""Seeded, paired object-search problems: where houses come from (data set or generator seeds) and
the draw of problem ``i`` from its own stream ``SeedSequence([seed, i])``.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from collections.abc import Sequence
from typing import Any

import numpy as np
from prophec_msgs_py.dataset import Split, describe_split
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.statistics import dataset_link_model, dataset_link_model_path
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph

LOG = logging.getLogger(__name__)


#: Generated houses are drawn from generator seeds 0 .. pool-1 (as many as the data set has houses).
DEFAULT_HOUSE_POOL = 700


#: Draws per problem before the source is declared unable to give a valid problem.
MAX_PROBLEM_DRAWS = 200


#: Houses and bounds kept per worker process (tasks of one problem run back to back).
HOUSE_CACHE_SIZE = 8


class EvaluationError(ValueError):
    """Bad evaluation input (options, houses source, a CSV that does not match the run)."""


GENERATOR_PREFIX = "generator:"


#: House reference of a generated building: ``building:<preset>:<seed>`` (``evaluation.building_set``).
BUILDING_PREFIX = "building:"


def building_ref(preset: str, seed: int) -> str:
    return f"{BUILDING_PREFIX}{preset}:{seed}"


def parse_building_ref(ref: str) -> tuple[str, int]:
    """(preset, generator seed) of a ``building:<preset>:<seed>`` reference."""
    preset, _, seed = ref[len(BUILDING_PREFIX):].partition(":")
    try:
        return preset, int(seed)
    except ValueError:
        raise EvaluationError(f"house reference {ref!r}: expected {BUILDING_PREFIX}<preset>:<seed>") from None


#: First generator seed of the buildings test set (the office tables are measured over seeds 0..199).
BUILDING_TEST_SEED_BASE = 1000


def _presets() -> dict[str, Any]:
    from prophec_sim.world.building_generator import PRESETS

    return PRESETS


def check_building_counts(counts: Sequence[tuple[str, int]]) -> tuple[tuple[str, int], ...]:
    """The (preset, problems) pairs as a tuple; a clear error for an unknown preset, a repeat or a bad count."""
    presets = _presets()
    out: list[tuple[str, int]] = []
    for item in counts:
        try:
            preset, count = item
        except (TypeError, ValueError):
            raise EvaluationError(f"buildings: {item!r} must be a (preset, problems) pair") from None
        if preset not in presets:
            raise EvaluationError(f"buildings: {preset!r} is not one of {sorted(presets)}")
        if any(preset == p for p, _ in out):
            raise EvaluationError(f"buildings: {preset!r} is given twice")
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise EvaluationError(f"buildings: {preset}={count!r} must be a whole number >= 0")
        out.append((preset, count))
    return tuple(out)


#: Generator seeds the building tables were measured on (0..199): the buildings set's tuning seeds.
BUILDING_TUNING_SEEDS = 200


def building_refs(counts: Sequence[tuple[str, int]], seed_base: int = BUILDING_TEST_SEED_BASE) -> tuple[str, ...]:
    return tuple(building_ref(p, seed_base + i) for p, n in counts for i in range(n))


def building_seeds_label(seed_base: int) -> str:
    """Which seeds a buildings run used: the test set (from 1000) or tuning seeds (what the tables were measured on)."""
    if seed_base >= BUILDING_TEST_SEED_BASE:
        return f"generator seeds from {seed_base}"
    return f"TUNING generator seeds from {seed_base} (not the test set)"


def buildings_label(counts: Sequence[tuple[str, int]], seed_base: int = BUILDING_TEST_SEED_BASE) -> str:
    sizes = ", ".join(f"{n} {p}" for p, n in counts)
    if seed_base >= BUILDING_TEST_SEED_BASE:
        return f"generated buildings ({sizes}), {building_seeds_label(seed_base)} (disjoint from the tables' seeds 0..199)"
    return f"generated buildings ({sizes}), {building_seeds_label(seed_base)}"


def describe_buildings(counts: Sequence[tuple[str, int]], seed_base: int = BUILDING_TEST_SEED_BASE) -> dict[str, Any]:
    """The source in the run manifest: the seeds, not the presets or counts (a run can be extended
    by more problems or another preset and resume)."""
    return {"kind": "buildings", "seed_base": seed_base,
            "link_model": "building_generator.link_model_for(house), else the household tables"}


@dataclass(frozen=True)
class HouseSource:
    """Where problems' houses come from: one split of a data-set folder, generator seeds 0 .. pool-1,
    or the buildings set (``buildings`` = ((preset, problems), ...): ``evaluation.building_set``).

    The split only applies to the data set (the prior and the parameters are tuned on its tuning
    split); generated houses are never tuned on, so they have none. The buildings set's seeds are
    disjoint from those its tables were measured on (``BUILDING_TEST_SEED_BASE``).
    """

    dataset_dir: Path | None = None
    pool: int = DEFAULT_HOUSE_POOL
    split: Split = Split.TEST
    #: data-set houses only: also run them with the hand-written household tables (to report both priors)
    household_tables: bool = False
    #: the buildings set: (building preset, problems per scenario) pairs; empty = houses
    buildings: tuple[tuple[str, int], ...] = ()
    #: the buildings set: first generator seed (default the test set; 0 = the tuning seeds 0..199)
    building_seed_base: int = BUILDING_TEST_SEED_BASE

    def __post_init__(self) -> None:
        base = self.building_seed_base
        if not isinstance(base, int) or isinstance(base, bool) or base < 0:
            raise EvaluationError(f"building seed base: {base!r} must be a whole number >= 0")
        if self.buildings:
            if self.dataset_dir is not None:
                raise EvaluationError("buildings: the buildings set is generated; it takes no --dataset")
            object.__setattr__(self, "buildings", check_building_counts(self.buildings))
        if self.dataset_dir is None and (not isinstance(self.pool, int) or self.pool < 1):
            raise EvaluationError(f"house pool: {self.pool!r} must be a whole number >= 1")
        try:
            object.__setattr__(self, "split", Split(self.split))
        except ValueError:
            raise EvaluationError(f"split: {self.split!r} is not one of {[s.value for s in Split]}") from None

    @property
    def split_label(self) -> str:
        """What every table and figure says about its houses."""
        if self.buildings:
            return buildings_label(self.buildings, self.building_seed_base)
        if self.dataset_dir is None:
            return f"generated houses, seeds 0..{self.pool - 1} (no split: nothing is tuned on them)"
        return f"data set, {describe_split(self.split)}"

    def refs(self) -> tuple[str, ...]:
        """House references, in a fixed order: data-set file names, ``generator:<seed>`` or
        ``building:<preset>:<seed>``."""
        if self.buildings:
            return building_refs(self.buildings, self.building_seed_base)
        if self.dataset_dir is None:
            return tuple(f"{GENERATOR_PREFIX}{seed}" for seed in range(self.pool))
        from prophec_msgs_py.dataset import DatasetError, split_houses

        try:
            files = split_houses(self.dataset_dir, self.split)
        except DatasetError as err:
            raise EvaluationError(str(err)) from None
        return tuple(p.name for p in files)

    def load(self, ref: str) -> House:
        if ref.startswith(BUILDING_PREFIX):
            from prophec_sim.world.building_generator import GeneratorError, generate_preset

            preset, seed = parse_building_ref(ref)
            try:
                return generate_preset(preset, seed)
            except GeneratorError as err:
                raise EvaluationError(f"house reference {ref!r}: {err}") from None
        if ref.startswith(GENERATOR_PREFIX):
            from prophec_sim.world.generator import generate_house

            try:
                seed = int(ref[len(GENERATOR_PREFIX):])
            except ValueError:
                raise EvaluationError(f"house reference {ref!r}: expected generator:<seed>") from None
            return generate_house(seed)
        if self.dataset_dir is None:
            raise EvaluationError(f"house reference {ref!r} names a data-set file but no --dataset is given")
        from prophec_msgs_py.dataset import SPLIT_HOUSE_NUMBERS, house_number, load_house

        if house_number(ref) not in SPLIT_HOUSE_NUMBERS[self.split]:
            raise EvaluationError(f"house reference {ref!r} is not in the {describe_split(self.split)} split")
        return load_house(Path(self.dataset_dir) / ref, dataset_dir=self.dataset_dir)

    def link_model(self) -> LinkModel:
        """Domain prior and hallucination tables for these houses: fitted on the data set's tuning
        split for data-set houses, the generator's own hand-written tables for generated houses."""
        return default_link_model() if self.dataset_dir is None or self.household_tables else dataset_link_model()

    def link_model_of(self, house: House) -> LinkModel:
        """The link model the methods use on ``house``: the planner node's rule
        (``prophec_planner.link_model_choice``: a building its own tables, a data-set house the model
        fitted on the tuning split unless ``household_tables``, else the household tables)."""
        from prophec_planner.link_model_choice import choose_link_model

        return choose_link_model(house.graph, house.id, household_tables=self.household_tables)

    def link_model_file(self) -> str:
        """The same model as a planner node's ``link_model_file`` parameter ('' = built-in tables)."""
        return "" if self.dataset_dir is None or self.household_tables else str(dataset_link_model_path())

    def describe(self) -> dict[str, Any]:
        if self.buildings:
            return describe_buildings(self.buildings, self.building_seed_base)
        if self.dataset_dir is None:
            return {"kind": "generator", "pool": self.pool, "link_model": self.link_model().source}
        return {"kind": "dataset", "dir": str(Path(self.dataset_dir).resolve()), "split": self.split.value,
                "link_model": self.link_model().source}


class _HouseCache:
    """A few recently used houses (problems of one house run back to back)."""

    def __init__(self, source: HouseSource, size: int = HOUSE_CACHE_SIZE) -> None:
        self.source = source
        self.size = size
        self._houses: OrderedDict[str, House] = OrderedDict()

    def get(self, ref: str) -> House:
        house = self._houses.get(ref)
        if house is None:
            house = self._houses[ref] = self.source.load(ref)
            while len(self._houses) > self.size:
                self._houses.popitem(last=False)
        else:
            self._houses.move_to_end(ref)
        return house


class TargetPlacement(str, Enum):
    """Where a problem's target type lies: the paper's draw (on furniture) or the floor rows."""

    #: the paper's code draws targets among the objects held by furniture: the paper table
    FURNITURE = "furniture"
    #: objects lying directly in a room (paintings, brooms, ...): reported as a separate row
    FLOOR = "floor"


#: Problem id prefix and the extra stream key of each placement (the furniture stream is the
#: original ``SeedSequence([seed, i])``; the floor problems draw from ``[seed, FLOOR_STREAM, i]``).
_ID_PREFIX = {TargetPlacement.FURNITURE: "p", TargetPlacement.FLOOR: "f"}
FLOOR_STREAM = 1


@dataclass(frozen=True)
class ProblemSpec:
    """One problem, shared by both scenarios and every method."""

    problem_id: str
    index: int
    house_ref: str
    house_id: str
    start_room: str
    target: str
    seed: int
    placement: str = TargetPlacement.FURNITURE.value


def problem_id(index: int, placement: TargetPlacement = TargetPlacement.FURNITURE) -> str:
    return f"{_ID_PREFIX[TargetPlacement(placement)]}{index:04d}"


def target_containers(graph: SceneGraph, target: str) -> tuple[str, ...]:
    """Ground truth: the containers holding an object of type ``target`` (graph order)."""
    found: dict[str, None] = {}
    for node in graph.of_class(NodeClass.OBJECT):
        if node.label == target:
            parent = graph.parent(node.id)
            if parent is not None:
                found[parent] = None
    return tuple(found)


def placed_types(house: House, placement: TargetPlacement) -> tuple[str, ...]:
    """Object types of which at least one object is held by furniture (FURNITURE) or lies directly in
    a room (FLOOR), sorted."""
    graph = house.graph
    wanted = NodeClass.FURNITURE if TargetPlacement(placement) is TargetPlacement.FURNITURE else NodeClass.ROOM
    found = set()
    for node in graph.of_class(NodeClass.OBJECT):
        parent = graph.parent(node.id)
        if parent is not None and graph.node(parent).node_class is wanted:
            found.add(node.label)
    return tuple(sorted(found))


def candidate_targets(
    house: House, start_room: str, placement: TargetPlacement = TargetPlacement.FURNITURE
) -> tuple[str, ...]:
    """Object types of ``placement`` in the house except those lying directly in the start room
    (visible at start)."""
    graph = house.graph
    visible = {graph.node(c).label for c in graph.children(start_room) if graph.node(c).node_class is NodeClass.OBJECT}
    return tuple(t for t in placed_types(house, placement) if t not in visible)


def draw_in_house(
    house: House, rng: np.random.Generator, placement: TargetPlacement = TargetPlacement.FURNITURE,
    exclude: frozenset[str] = frozenset(),
) -> tuple[str, str] | None:
    """One draw of (start room, target type) in ``house`` from ``rng``, the paper's draw; None when the
    draw is invalid (no room, no candidate target, the nearest container unreachable): draw again.

    Why apart: ``sample_problems`` draws a house first, the learning evaluation draws in a given house
    (one search per house, or several in a row); both consume ``rng`` the same way. ``exclude``: target
    types that may not be drawn (targets already searched in the home); empty for ``sample_problems``.
    """
    from prophec_sim.episode.runner import oracle_distances

    rooms = house.rooms()
    if not rooms:
        return None
    start = rooms[int(rng.integers(len(rooms)))]
    targets = tuple(t for t in candidate_targets(house, start, placement) if t not in exclude)
    if not targets:
        return None
    target = targets[int(rng.integers(len(targets)))]
    _, astar_m = oracle_distances(house, start, target_containers(house.graph, target))
    if not math.isfinite(astar_m):
        LOG.debug("%s in %s unreachable from %s; drawing again", target, house.id, start)
        return None
    return start, target


def sample_problems(
    source: HouseSource, count: int, seed: int, placement: TargetPlacement = TargetPlacement.FURNITURE
) -> list[ProblemSpec]:
    """The first ``count`` problems of master ``seed`` and ``placement`` (problem i depends on
    (seed, placement, i) only)."""
    if not isinstance(count, int) or count < 0:
        raise EvaluationError(f"problems: {count!r} must be a whole number >= 0")
    refs = source.refs()
    houses = _HouseCache(source)
    problems = []
    placement = TargetPlacement(placement)
    for index in range(count):
        key = [seed, index] if placement is TargetPlacement.FURNITURE else [seed, FLOOR_STREAM, index]
        draw_stream, seed_stream = np.random.SeedSequence(key).spawn(2)
        rng = np.random.default_rng(draw_stream)
        planner_seed = int(seed_stream.generate_state(1, np.uint64)[0] >> np.uint64(1))  # < 2^63
        for _ in range(MAX_PROBLEM_DRAWS):
            ref = refs[int(rng.integers(len(refs)))]
            house = houses.get(ref)
            drawn = draw_in_house(house, rng, placement)
            if drawn is None:
                continue
            start, target = drawn
            problems.append(
                ProblemSpec(problem_id(index, placement), index, ref, house.id, start, target, planner_seed, placement.value)
            )
            break
        else:
            raise EvaluationError(f"problem {index}: no valid problem in {MAX_PROBLEM_DRAWS} draws from {source.describe()}")
    return problems
