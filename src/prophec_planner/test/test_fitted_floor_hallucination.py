"""The ``fitted_floors`` hallucination of buildings: rooms and furniture from each floor's fitted
tables, the fast sampler against its slow twin in distribution, the planner against the reference
planner, and floor-less houses planned exactly as under ``fitted``."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
from prophec_msgs_py.building_tables import load_building_tables, with_floor_completion, with_floors
from prophec_msgs_py.completion_model import set_key, set_labels
from prophec_msgs_py.statistics import dataset_link_model
from prophec_msgs_py.scene_graph import Relation
from prophec_msgs_py.search import FloorHallucination, HallucinationModel, Method, PlannerConfig, Scenario
from prophec_planner.fitted_floor_hallucination import (
    FloorFittedTables,
    floor_fitted_tables,
    hallucinate_fitted_floors,
    hallucinate_fitted_floors_reference,
)
from prophec_planner.decision import SearchState
from prophec_planner.fitted_hallucination import FittedTables
from prophec_planner.factory import make_planner
from prophec_planner.hallucination import HallucinationTables
from prophec_planner.planner import ProphecPlanner
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.reference_planner import ReferencePlanner
from prophec_planner.sampling import KnownRooms, complete
from prophec_sim.world.building_generator import generate_preset, link_model_for
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World
from test_floor_hallucination import _state, _world
from test_reference_planner import assert_same

FITTED_FLOORS = HallucinationModel.FITTED_FLOORS
#: Completions drawn per sampler in the distributional comparison.
DRAWS = 600
#: Standard errors two samplers' means may differ by (about 1 in 15,000 for one figure by chance).
SIGMAS = 4.0


def _setup(preset: str, steps: int, setting: FloorHallucination):
    house = generate_preset(preset, steps)
    model = link_model_for(house)
    assert model is not None and model.floor_completion is not None
    world = _world(house, Scenario.PARTIALLY_OBSERVED, steps, steps, "stapler" if preset == "office36" else "book")
    graph = world.observed
    frontier = [c for c in graph.candidate_leaves() if c not in world.checked and graph.is_frontier_room(c)]
    tables = HallucinationTables(model)
    known = KnownRooms.of(graph, tables, frontier, per_floor=True)
    assert known.floors is not None
    config = PlannerConfig(max_rooms=4, max_furniture_per_room=6, floor_hallucination=setting, unseen_floor_rooms=3,
                           hallucination_model=FITTED_FLOORS)
    return graph, frontier, tables, known, config


def _summary_fast(tables, graph, frontier, known, config, seed):
    rng = np.random.default_rng(seed)
    rows = np.array([tables.row(graph.nodes[f].label) for f in frontier])
    positions = np.array([graph.nodes[f].position for f in frontier])
    completion = hallucinate_fitted_floors(tables, floor_fitted_tables(tables), known.floors.layout, rows, positions,
                                           known.floors.knowledge, config, rng)
    k = len(frontier)
    labels = [tables.room_labels[r] for r in completion.slot_row.tolist()]
    levels = completion.slot_level.tolist()
    furniture = [[] for _ in labels]
    pieces = ~completion.is_room
    for slot, col in zip(completion.slot[pieces].tolist(), completion.furniture_col[pieces].tolist()):
        furniture[slot].append(tables.furniture_labels[col])
    room_offsets = completion.offset[completion.is_room].tolist()
    return labels[k:], levels[k:], furniture, room_offsets


def _summary_slow(tables, graph, frontier, known, config, seed):
    rng = np.random.default_rng(seed)
    knowledge = known.floors.knowledge
    room_labels = [tables.room_labels[r] for r in knowledge.rows]
    out = hallucinate_fitted_floors_reference(
        tables, known.floors.layout, [graph.nodes[f].label for f in frontier],
        [graph.nodes[f].position for f in frontier], room_labels, knowledge.levels, knowledge.explored_centres,
        knowledge.seen_centre, config, rng)
    k = len(frontier)
    return out["label"][k:], out["level"][k:], [[name for name, _ in f] for f in out["furniture"]], out["offset"][k:]


def _figures(summaries) -> dict[str, np.ndarray]:
    """Per completion: imagined rooms per level, room-type counts, furniture pieces, mean offset."""
    figures: dict[str, list[float]] = {}
    keys = set()
    per = []
    for labels, levels, furniture, offsets in summaries:
        row: Counter[str] = Counter()
        row.update(f"rooms@{lv}" for lv in levels)
        row.update(f"type:{name}" for name in labels)
        row.update(f"piece:{name}" for pieces in furniture for name in pieces)
        row["pieces"] = sum(len(p) for p in furniture)
        row["offset_sum"] = float(sum(offsets))
        per.append(row)
        keys |= set(row)
    for key in sorted(keys):
        figures[key] = [float(r.get(key, 0)) for r in per]
    return {k: np.array(v) for k, v in figures.items()}


@pytest.mark.parametrize(("preset", "steps", "setting"), [
    ("office36", 2, FloorHallucination.OFF),
    ("office36", 2, FloorHallucination.ALL),
    ("home", 2, FloorHallucination.UNSEEN_FLOORS),
])
def test_fast_sampler_matches_its_slow_twin_in_distribution(preset: str, steps: int, setting: FloorHallucination) -> None:
    graph, frontier, tables, known, config = _setup(preset, steps, setting)
    fast = _figures([_summary_fast(tables, graph, frontier, known, config, s) for s in range(DRAWS)])
    slow = _figures([_summary_slow(tables, graph, frontier, known, config, 10_000 + s) for s in range(DRAWS)])
    assert fast["pieces"].mean() > 0 and any(k.startswith("rooms@") for k in fast), "nothing imagined"
    for key in sorted(set(fast) | set(slow)):
        a = fast.get(key, np.zeros(DRAWS))
        b = slow.get(key, np.zeros(DRAWS))
        error = np.sqrt(a.var() / DRAWS + b.var() / DRAWS)
        if error == 0:
            assert a.mean() == b.mean(), key
        else:
            assert abs(a.mean() - b.mean()) <= SIGMAS * error, (key, a.mean(), b.mean())


@pytest.mark.parametrize("preset", ["office36", "home"])
@pytest.mark.parametrize("setting", list(FloorHallucination))
def test_imagined_rooms_and_furniture_come_from_their_floor_tables(preset: str, setting: FloorHallucination) -> None:
    graph, frontier, tables, known, config = _setup(preset, 2, setting)
    model = tables.link_model
    layout = known.floors.layout
    for seed in range(40):
        labels, levels, furniture, _ = _summary_fast(tables, graph, frontier, known, config, seed)
        for level in set(levels):
            label = model.floor_labels[level]
            table = model.floor_completion[label]
            on = [name for name, lv in zip(labels, levels) if lv == level]
            if level in layout.known_rooms:
                known_here = [tables.room_labels[r] for r in known.floors.knowledge.rows_on(level)]
                assert len(on) <= config.max_rooms
                full = Counter(known_here) + Counter(on)
                assert any(Counter(set_labels(key)) >= full for key in table.room_sets), (label, on)
            else:
                assert setting is not FloorHallucination.OFF, "an unseen floor under off"
                assert len(on) <= config.unseen_floor_cap
        slot_levels = list(layout.frontier_level) + levels
        slot_labels = [graph.nodes[f].label for f in frontier] + labels
        for name, level, pieces in zip(slot_labels, slot_levels, furniture):
            table = model.floor_completion[model.floor_labels[level]]
            if pieces:
                assert table.furniture_sets[name].get(set_key(pieces), 0.0) > 0, (name, pieces)


@pytest.mark.parametrize("preset", ["office36", "home"])
@pytest.mark.parametrize("setting", list(FloorHallucination))
def test_fast_planner_equals_reference_under_fitted_floors(preset: str, setting: FloorHallucination) -> None:
    house = generate_preset(preset, 2)
    model = link_model_for(house)
    target = "stapler" if preset == "office36" else "book"
    world = _world(house, Scenario.PARTIALLY_OBSERVED, 2, 2, target)
    if world.found:
        pytest.skip("found before the decision under test")
    config = PlannerConfig(hallucinations=3, trajectories=12, seed=2, max_rooms=4, max_furniture_per_room=4,
                           floor_hallucination=setting, unseen_floor_rooms=2, hallucination_model=FITTED_FLOORS)
    prior = make_prior(PriorKind.DOMAIN, model, config.similarity_scale)
    fast = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, 2))
    slow = ReferencePlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, 2))
    assert_same(fast, slow)
    assert any(c.belief.size > len(fast.candidates) for c in fast.completions), "nothing hallucinated"


def test_fitted_floors_differs_from_the_independent_floor_path() -> None:
    """The per-floor tables are used: an office floor's imagined rooms never repeat a kitchenette."""
    graph, frontier, tables, known, config = _setup("office36", 2, FloorHallucination.ALL)
    rows = np.array([tables.row(graph.nodes[f].label) for f in frontier])
    positions = np.array([graph.nodes[f].position for f in frontier])
    fitted = complete(tables, rows, positions, len(known.rows), config, np.random.default_rng(0),
                      known.floors.layout, known)
    independent = complete(tables, rows, positions, len(known.rows),
                           dataclasses.replace(config, hallucination_model=HallucinationModel.INDEPENDENT),
                           np.random.default_rng(0), known.floors.layout, known)
    assert fitted.slot_level is not None and independent.slot_level is not None
    assert not (np.array_equal(fitted.slot_row, independent.slot_row)
                and np.array_equal(fitted.furniture_col, independent.furniture_col))


@pytest.mark.parametrize("house_seed", [3, 7])
@pytest.mark.parametrize("method", [Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN])
def test_floorless_houses_plan_under_fitted_floors_as_under_fitted(house_seed: int, method: Method) -> None:
    """With a link model holding both the house tables and the per-floor ones, a floor-less house
    plans bit for bit the same under ``fitted_floors`` as under ``fitted`` (the house path)."""
    model = with_floor_completion(with_floors(dataset_link_model(), load_building_tables().home_floors), "home")
    assert model.completion is not None and model.floor_completion is not None
    house = generate_house(house_seed)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    config = PlannerConfig(seed=house_seed, hallucination_model=HallucinationModel.FITTED)
    for index in range(3):
        state = SearchState(world.observed, world.robot_node, "laptop", frozenset(world.checked), index)
        a = make_planner(method, config, model).decide(state)
        b = make_planner(method, dataclasses.replace(config, hallucination_model=FITTED_FLOORS), model).decide(state)
        assert (a.leaf, a.first_actions, a.best_values, a.belief) == (b.leaf, b.first_actions, b.best_values, b.belief)
        if world.found:
            break
        world.check(a.leaf)


@pytest.mark.parametrize("house_seed", [1, 2, 4])
def test_planner_scores_imagined_types_the_link_model_lacks(house_seed: int) -> None:
    """A home's floor tables hold structural rooms (hallway, stair hall) the household link model has
    no row for; imagined from a start away from them, they must be scored like any other room."""
    house = generate_preset("home", house_seed)
    graph = house.graph
    structural = {"hallway", "stair_hall"}
    def near_structure(room: str) -> bool:
        ends = [(e.source, e.target) for e in graph.edges if e.relation is Relation.ADJACENT]
        others = [b if a == room else a for a, b in ends if room in (a, b)]
        return any(graph.nodes[o].label in structural for o in others)

    start = next(r for r in house.rooms() if graph.nodes[r].label not in structural and not near_structure(r))
    world = World(house, Scenario.PARTIALLY_OBSERVED, start, "book")
    model = link_model_for(house)
    config = PlannerConfig(seed=house_seed, trajectories=12, hallucination_model=FITTED_FLOORS)
    planner = make_planner(Method.PROPHEC_DOMAIN, config, model)
    decision = planner.decide(SearchState(world.observed, world.robot_node, "book", frozenset(), 0))
    assert decision.leaf in world.observed.nodes


class PlainFittedTables(FittedTables):
    """Step 1's weights and lists as a per-set loop: the plain form the array operations must equal."""

    def _ways(self, chosen: np.ndarray, need: np.ndarray, known: int) -> np.ndarray:
        present = np.flatnonzero(need)
        return np.array([math.prod(math.comb(int(row[t]), int(need[t])) for t in present) / math.comb(int(size), known)
                         for row, size in zip(self.room_set_counts[chosen], self.room_set_sizes[chosen])])

    def _unseen_lists(self, rest: np.ndarray) -> list[list[int]]:
        return [np.repeat(np.arange(rest.shape[1]), row).tolist() for row in rest]


@pytest.mark.parametrize("preset", ["office36", "home"])
def test_floor_tables_draw_step_one_as_the_house_tables_do(preset: str) -> None:
    """``FloorFittedTables``' array weights and lazy lists against a per-set loop."""
    model = link_model_for(generate_preset(preset, 0))
    tables = HallucinationTables(model)
    rng = np.random.default_rng(5)
    for label, completion in model.floor_completion.items():
        fast = FloorFittedTables(tables, completion)
        plain = PlainFittedTables(tables, completion)
        keys = list(completion.room_sets)
        for key in [keys[i] for i in rng.integers(len(keys), size=4)]:
            names = list(set_labels(key))
            known = [tables.row(n) for n in rng.choice(names, size=min(3, len(names)), replace=False)]
            a, b = fast.unseen_rooms(known, 10_000), plain.unseen_rooms(known, 10_000)
            assert (a is None) == (b is None)
            if a is None:
                continue
            assert len(a[0]) == len(b[0]) and [a[0][i] for i in range(len(a[0]))] == b[0], label
            np.testing.assert_allclose(a[1], b[1], rtol=1e-12, atol=1e-12)
