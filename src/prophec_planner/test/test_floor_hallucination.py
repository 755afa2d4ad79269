"""Hallucination at building scale: rooms per floor, unseen floors behind stairs and lifts, the fast
planner against its readable twin on buildings, and floor-less houses untouched."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from prophec_msgs_py.building_tables import home_link_model, office_link_model
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import LIFT_COST_M, STAIRS_COST_M, NodeClass, Relation
from prophec_msgs_py.search import PARAMETER_MAXIMA, FloorHallucination, Method, PlannerConfig, Scenario
from prophec_planner.decision import SearchState
from prophec_planner.hallucination import (
    RELATION_CODES,
    FloorLayout,
    HallucinationTables,
    building_floor_count,
    floor_extra_rooms,
    floor_layout,
    hallucinate,
)
from prophec_planner.completion_graph import hallucinated_ids, to_scene_graph
from prophec_planner.planner import ProphecPlanner
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.prophec_plus import PROPHEC_PLUS_RULE, Metric, ProphecPlusPlanner, _metric
from prophec_planner.reference_planner import ReferencePlanner
from prophec_sim.world.building_generator import generate_preset, link_model_for
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World
from test_reference_planner import assert_same

#: The ``all`` setting spelled out (tests of its draws must not follow a change of the tuned default);
#: an unseen-floor cap of PARAMETER_MAXIMA means none (the cap never exceeds ``max_rooms``).
ALL = {"floor_hallucination": FloorHallucination.ALL, "unseen_floor_rooms": PARAMETER_MAXIMA["unseen_floor_rooms"]}

#: Checks made before a decision under test (a stair hall first where one is offered).
STEPS = (0, 2, 5)


def _world(house: House, scenario: Scenario, steps: int, seed: int, target: str = "stapler") -> World:
    world = World(house, scenario, house.rooms()[0], target)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        leaves = [c for c in world.observed.candidate_leaves() if c not in world.checked]
        if world.found or not leaves:
            break
        stairs = [c for c in leaves if world.observed.nodes[c].label == "stair_hall"]
        world.check(stairs[0] if stairs else leaves[int(rng.integers(len(leaves)))])
    return world


def _state(world: World, target: str, steps: int) -> SearchState:
    return SearchState(world.observed, world.robot_node, target, frozenset(world.checked), steps)


def test_floor_distributions_condition_on_the_known_rooms() -> None:
    tables = HallucinationTables(office_link_model())
    values, cdf = floor_extra_rooms(tables, 0, 12, 6)  # office floors hold 12, 25 or 40 rooms
    assert values == [0, 6] and math.isclose(cdf[0], 1 / 3) and cdf[-1] == 1.0
    values, _ = floor_extra_rooms(tables, 0, 30, 50)
    assert values == [10]  # only the 40-room floor holds 30 known rooms
    assert floor_extra_rooms(tables, 0, 41, 6) is None
    assert building_floor_count(tables, 5) is None  # 5 floors seen: no office has more
    values, cdf = building_floor_count(tables, 4)
    assert values == [4, 5] and math.isclose(cdf[0], 0.5)


def test_no_layout_without_floors_or_floor_tables() -> None:
    house = generate_house(3)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    frontier = [c for c in world.observed.candidate_leaves() if world.observed.is_frontier_room(c)]
    assert frontier and floor_layout(world.observed, frontier, home_link_model()) is None
    office = _world(generate_preset("office36", 0), Scenario.PARTIALLY_OBSERVED, 0, 0).observed
    frontier = [c for c in office.candidate_leaves() if office.is_frontier_room(c)]
    assert floor_layout(office, frontier, default_link_model()) is None
    assert floor_layout(office, [], office_link_model()) is None
    layout = floor_layout(office, frontier, office_link_model())
    assert layout is not None and set(layout.known_rooms) == {0} and set(layout.frontier_level) == {0}
    assert floor_layout(office, frontier, office_link_model(), FloorHallucination.UNSEEN_FLOORS) == layout
    assert floor_layout(office, frontier, office_link_model(), FloorHallucination.OFF) is None


def _known_and_unseen(c: object, known_levels: set[int]) -> tuple[list[int], dict[int, int]]:
    """Hallucinated slots on known floors, and rooms per unseen floor, of completion ``c``."""
    levels = c.slot_level  # type: ignore[attr-defined]
    k = int(np.count_nonzero(c.slot_parent < 0))  # type: ignore[attr-defined]
    on_known = [s for s in range(k, levels.size) if int(levels[s]) in known_levels]
    unseen: dict[int, int] = {}
    for s in range(k, levels.size):
        if int(levels[s]) not in known_levels:
            unseen[int(levels[s])] = unseen.get(int(levels[s]), 0) + 1
    return on_known, unseen


def test_unseen_floors_setting_draws_the_known_floors_as_one_house() -> None:
    """``unseen_floors``: the known floors get the whole-house room count (a home: at most max_rooms
    rooms in all, each extra room on its parent's floor) and unseen floors as ``all`` draws them;
    ``all`` gives known floors more rooms (per-floor counts); ``unseen_floor_rooms`` caps an unseen
    floor's rooms."""
    model = home_link_model()
    tables = HallucinationTables(model)
    rows = np.array([tables.row("hallway"), tables.row("kitchen")])
    positions = np.array([[1.0, 2.0], [5.0, 2.0]])
    layout = FloorLayout((0, 0), (-1, -1), {0: 3}, {0: "floor0"})
    known_totals = {setting: 0 for setting in (FloorHallucination.UNSEEN_FLOORS, FloorHallucination.ALL)}
    unseen_seen = False
    for setting in known_totals:
        for max_rooms, cap in ((4, None), (8, None), (8, 2)):
            config = PlannerConfig(max_rooms=max_rooms, floor_hallucination=setting, unseen_floor_rooms=cap)
            for seed in range(40):
                c = hallucinate(tables, rows, positions, 3, config, np.random.default_rng(seed), layout)
                on_known, unseen = _known_and_unseen(c, {0})
                for s in on_known:
                    assert c.slot_level[s] == c.slot_level[c.slot_parent[s]]
                if setting is FloorHallucination.UNSEEN_FLOORS:
                    assert 3 + len(on_known) <= max_rooms
                known_totals[setting] += len(on_known)
                unseen_seen |= bool(unseen)
                assert all(n <= min(cap or max_rooms, max_rooms) for n in unseen.values())
    assert unseen_seen
    assert known_totals[FloorHallucination.UNSEEN_FLOORS] < known_totals[FloorHallucination.ALL]


def test_unseen_floors_setting_keeps_the_whole_house_draw_on_known_floors() -> None:
    """``unseen_floors`` puts on the known floors exactly the rooms the whole-house path draws (same
    stream, same draws first), so only the unseen floors come on top."""
    model = home_link_model()
    tables = HallucinationTables(model)
    rows = np.array([tables.row("hallway"), tables.row("kitchen")])
    positions = np.array([[1.0, 2.0], [5.0, 2.0]])
    layout = FloorLayout((0, 0), (-1, -1), {0: 2}, {0: "floor0"})
    config = PlannerConfig(floor_hallucination=FloorHallucination.UNSEEN_FLOORS)
    for seed in range(30):
        plain = hallucinate(tables, rows, positions, 2, config, np.random.default_rng(seed))
        floored = hallucinate(tables, rows, positions, 2, config, np.random.default_rng(seed), layout)
        on_known, _ = _known_and_unseen(floored, {0})
        extra = plain.extra_rooms
        assert len(on_known) == extra
        assert floored.slot_parent[: 2 + extra].tolist() == plain.slot_parent.tolist()
        assert floored.slot_row[: 2 + extra].tolist() == plain.slot_row.tolist()


def test_unseen_floors_hang_off_the_stairs_with_their_cost() -> None:
    """Office36 after entering the ground floor's stair hall: the first floor's stair hall is known
    (a frontier room with a stairs edge); the second floor is unseen. Completions put second-floor
    rooms behind that stair hall, one flight (STAIRS_COST_M) further, and ``SceneGraph.distance`` on
    the completed graph agrees with the offsets."""
    house = generate_preset("office36", 0)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.meta["stair_halls"][0], "stapler")
    graph = world.observed
    model = office_link_model()
    tables = HallucinationTables(model)
    frontier = [c for c in graph.candidate_leaves() if graph.is_frontier_room(c)]
    layout = floor_layout(graph, frontier, model)
    assert layout is not None and set(layout.known_rooms) == {0, 1}
    upper_hall = house.meta["stair_halls"][1]
    assert layout.frontier_transition[frontier.index(upper_hall)] == RELATION_CODES.index(Relation.STAIRS)
    rows = np.array([tables.row(graph.nodes[c].label) for c in frontier])
    positions = np.array([graph.nodes[c].position for c in frontier])
    rooms = sum(1 for n in graph if n.node_class is NodeClass.ROOM)
    seen_unseen = False
    for seed in range(20):
        completion = hallucinate(tables, rows, positions, rooms, PlannerConfig(**ALL), np.random.default_rng(seed), layout)
        assert completion.slot_level is not None and completion.slot_relation is not None
        on_second = np.flatnonzero(completion.is_room & (completion.slot_level[completion.slot] == 2))
        if on_second.size == 0:
            continue
        seen_unseen = True
        completed = to_scene_graph(graph, frontier, completion, tables, layout)
        ids = hallucinated_ids(completion)
        for i in on_second.tolist():
            anchor = frontier[int(completion.anchor[i])]
            assert anchor == upper_hall or graph.floor_of(anchor) == "floor1"
            assert completion.offset[i] >= STAIRS_COST_M
            assert math.isclose(completed.distance(anchor, ids[i]), completion.offset[i], rel_tol=1e-9)
            assert completed.nodes[completed.floor_of(ids[i])].label == "second_floor"
    assert seen_unseen, "no completion of 20 imagined the unseen second floor"


def test_unseen_floors_without_a_known_transition() -> None:
    """Only the ground floor known and no stair hall seen: the first unseen floor hangs off a room of
    the ground floor by one flight, the next off it by another; a lift portal joins every floor
    directly (one ride)."""
    model = office_link_model()
    tables = HallucinationTables(model)
    rows = np.array([tables.row("office"), tables.row("corridor")])
    positions = np.array([[1.0, 2.0], [5.0, 2.0]])
    for transition, cost in ((-1, STAIRS_COST_M), (RELATION_CODES.index(Relation.LIFT), LIFT_COST_M)):
        layout = FloorLayout((0, 0), (-1, transition), {0: 2}, {0: "floor0"})
        levels_seen: set[int] = set()
        for seed in range(30):
            c = hallucinate(tables, rows, positions, 2, PlannerConfig(**ALL), np.random.default_rng(seed), layout)
            assert c.slot_level is not None and c.slot_relation is not None
            for s in range(2, c.slot_parent.size):
                if c.slot_relation[s] == 0:
                    assert c.slot_level[s] == c.slot_level[c.slot_parent[s]]
                    continue
                level, parent = int(c.slot_level[s]), int(c.slot_parent[s])
                levels_seen.add(level)
                room = np.flatnonzero(c.is_room & (c.slot == s))[0]
                parent_offset = 0.0 if parent < 2 else c.offset[np.flatnonzero(c.is_room & (c.slot == parent))[0]]
                assert c.offset[room] == pytest.approx(parent_offset + cost, abs=1e-5)
                if transition == -1:
                    assert int(c.slot_level[parent]) == level - 1
                else:
                    assert parent == 1  # the lift lobby itself
        assert levels_seen == {1, 2, 3, 4}


CASES = [
    (preset, scenario, steps)
    for preset in ("office36", "home")
    for scenario in Scenario
    for steps in STEPS
]


@pytest.mark.parametrize(("preset", "scenario", "steps"), CASES)
@pytest.mark.parametrize("kind", [PriorKind.DOMAIN, PriorKind.UNIFORM])
def test_fast_planner_equals_reference_on_buildings(preset: str, scenario: Scenario, steps: int, kind: PriorKind) -> None:
    house = generate_preset(preset, steps)
    model = link_model_for(house)
    assert model is not None and model.has_floors
    target = "stapler" if preset == "office36" else "book"
    world = _world(house, scenario, steps, steps, target)
    if world.found:
        pytest.skip("found before the decision under test")
    config = PlannerConfig(hallucinations=3, trajectories=12, seed=steps, max_rooms=4, max_furniture_per_room=4, **ALL)
    prior = make_prior(kind, model, config.similarity_scale)
    fast = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, steps))
    slow = ReferencePlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, steps))
    assert_same(fast, slow)
    if scenario is Scenario.PARTIALLY_OBSERVED:
        assert any(c.belief.size > len(fast.candidates) for c in fast.completions), "nothing hallucinated"


@pytest.mark.parametrize(("preset", "scenario", "steps"), [c for c in CASES if c[1] is Scenario.PARTIALLY_OBSERVED])
@pytest.mark.parametrize("setting", [FloorHallucination.OFF, FloorHallucination.UNSEEN_FLOORS])
def test_fast_planner_equals_reference_per_setting(preset: str, scenario: Scenario, steps: int,
                                                    setting: FloorHallucination) -> None:
    """The readable twin follows every ``floor_hallucination`` setting (``all``: the test above)."""
    house = generate_preset(preset, steps)
    model = link_model_for(house)
    assert model is not None
    target = "stapler" if preset == "office36" else "book"
    world = _world(house, scenario, steps, steps, target)
    if world.found:
        pytest.skip("found before the decision under test")
    config = PlannerConfig(hallucinations=3, trajectories=12, seed=steps, max_rooms=4, max_furniture_per_room=4,
                           floor_hallucination=setting, unseen_floor_rooms=2)
    prior = make_prior(PriorKind.DOMAIN, model, config.similarity_scale)
    fast = ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, steps))
    slow = ReferencePlanner(Method.PROPHEC_DOMAIN, config, prior, model).plan(_state(world, target, steps))
    assert_same(fast, slow)


def test_off_completes_a_building_as_without_floor_tables() -> None:
    """``off``: a building plans exactly as with a link model without floor tables (the whole-building
    ``room_count`` path of commit 31acee4)."""
    from prophec_planner.factory import make_planner

    house = generate_preset("home", 2)
    world = _world(house, Scenario.PARTIALLY_OBSERVED, 2, 2, "book")
    floored = home_link_model()
    plain = dataclasses.replace(floored, floor_labels=None, floor_count=None, floor_room_count=None)
    off = PlannerConfig(seed=3, floor_hallucination=FloorHallucination.OFF)
    differs = False
    for method in (Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN):
        state = _state(world, "book", 2)
        a = make_planner(method, off, floored).decide(state)
        b = make_planner(method, off, plain).decide(state)
        assert (a.leaf, a.first_actions, a.best_values, a.belief) == (b.leaf, b.first_actions, b.best_values, b.belief)
        c = make_planner(method, PlannerConfig(seed=3, **ALL), floored).decide(state)
        differs |= (c.best_values, c.belief) != (a.best_values, a.belief)
    assert differs, "all planned as off: the test shows nothing"


@pytest.mark.parametrize("setting", list(FloorHallucination))
@pytest.mark.parametrize("house_seed", [0, 5])
def test_floorless_houses_ignore_the_floor_setting(house_seed: int, setting: FloorHallucination) -> None:
    """A floor-less house plans bit for bit the same under every ``floor_hallucination`` setting."""
    from prophec_planner.factory import make_planner

    house = generate_house(house_seed)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    model = dataclasses.replace(home_link_model(), source=default_link_model().source)
    base = PlannerConfig(seed=house_seed, **ALL)
    other = dataclasses.replace(base, floor_hallucination=setting, unseen_floor_rooms=2)
    for method in (Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN):
        state = SearchState(world.observed, world.robot_node, "laptop", frozenset(world.checked), 0)
        a = make_planner(method, base, model).decide(state)
        b = make_planner(method, other, model).decide(state)
        assert (a.leaf, a.first_actions, a.best_values, a.belief) == (b.leaf, b.first_actions, b.best_values, b.belief)


@pytest.mark.parametrize("house_seed", [0, 5, 11])
@pytest.mark.parametrize("method", [Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN])
def test_floor_tables_leave_floorless_houses_alone(house_seed: int, method: Method) -> None:
    """A floor-less house plans the same with a link model that has floor tables as without them:
    same first actions, values and beliefs, bit for bit (the whole-house path)."""
    from prophec_planner.factory import make_planner

    house = generate_house(house_seed)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    plain = default_link_model()
    floored = dataclasses.replace(home_link_model(), source=plain.source)
    config = PlannerConfig(seed=house_seed)
    for index in range(3):
        state = SearchState(world.observed, world.robot_node, "laptop", frozenset(world.checked), index)
        a = make_planner(method, config, plain).decide(state)
        b = make_planner(method, config, floored).decide(state)
        assert (a.leaf, a.first_actions, a.best_values, a.belief) == (b.leaf, b.first_actions, b.best_values, b.belief)
        if world.found:
            break
        world.check(a.leaf)


def test_plus_straight_metric_takes_the_stairs_between_floors() -> None:
    """PROPHE-C+'s straight lines stay within a floor; between floors the scene-graph distance (with
    the stairs cost) applies, and ``floors_by_graph=False`` restores plan-view lines."""
    house = generate_preset("office36", 0)
    model = office_link_model()
    world = World(house, Scenario.FULLY_KNOWN, house.rooms()[0], "stapler")
    state = _state(world, "stapler", 0)
    planner = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(), make_prior(PriorKind.DOMAIN, model, 1.0),
                                 model)
    _, _, views = planner.completions.build_lazily(state, planner.config)
    view = next(iter(views))
    assert view.level is not None
    u = np.full(view.robot, view.robot)
    v = np.arange(view.robot)
    straight = _metric(view, Metric.STRAIGHT)(u, v)
    graph = view.points.pair_distance(u, v)
    plan_view = np.hypot(*(view.points.positions[v] - view.points.positions[u]).T)
    other_floor = view.level[v] != view.level[view.robot]
    assert other_floor.any() and (~other_floor).any()
    np.testing.assert_array_equal(straight[other_floor], graph[other_floor])
    assert (graph[other_floor] >= STAIRS_COST_M).all()
    np.testing.assert_allclose(straight[~other_floor], plan_view[~other_floor])
    flat = dataclasses.replace(view, level=None)
    np.testing.assert_allclose(_metric(flat, Metric.STRAIGHT)(u, v), plan_view)
    assert dataclasses.replace(PROPHEC_PLUS_RULE, floors_by_graph=False).floors_by_graph is False


def _shared_offsets_by_chains(slot_parent: list[int], offsets: list[float], k: int) -> np.ndarray:
    """Readable twin of ``hallucination.shared_offsets``: walk both chains up to the first common slot."""
    chains = {}
    for s in range(k, len(slot_parent)):
        chain = [s]
        while slot_parent[chain[-1]] >= 0:
            chain.append(slot_parent[chain[-1]])
        chains[s] = chain
    out = np.zeros((len(slot_parent) - k,) * 2)
    for a in range(k, len(slot_parent)):
        for b in range(k, len(slot_parent)):
            common = next((s for s in chains[a] if s in set(chains[b])), None)
            if common is not None:
                out[a - k, b - k] = offsets[common]
    return out


@pytest.mark.parametrize("seed", range(40))
def test_shared_offsets_equal_the_chain_walk(seed: int) -> None:
    from prophec_planner.hallucination import shared_offsets

    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 4))
    parents = [-1] * k
    offsets = [0.0] * k
    for s in range(k, k + int(rng.integers(1, 30))):
        parent = int(rng.integers(s))
        parents.append(parent)
        offsets.append(offsets[parent] + float(rng.choice([0.0, 4.5, STAIRS_COST_M])))
    fast = shared_offsets(parents, np.array(offsets), k)
    np.testing.assert_array_equal(fast, _shared_offsets_by_chains(parents, offsets, k))
