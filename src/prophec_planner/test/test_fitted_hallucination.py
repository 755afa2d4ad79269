"""The fitted hallucination: support (only sets the tables hold), conditioning on the known rooms,
geometry, and the fast sampler against its slow twin in distribution (chi-square, fixed seeds)."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2_contingency, ks_2samp

from prophec_msgs_py.completion_model import CompletionTables, quantiles, set_key
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.search import HallucinationModel, PlannerConfig
from prophec_planner.fitted_hallucination import fitted_tables, hallucinate_fitted
from prophec_planner.fitted_hallucination_reference import hallucinate_fitted_reference
from prophec_planner.hallucination import HallucinationTables, hallucinate
from prophec_planner.sampling import KnownRooms, complete
from prophec_planner.unseen_space import FrontierSpace, KnownRoom, unseen_space
from test_unseen_space import two_rooms_and_a_closet

#: Draws per sampler in the distributional comparison, and the p-value below which it fails. With
#: 4,000 draws a shift of a few percentage points in any cell is far below this p-value.
DRAWS = 4_000
P_FAIL = 1e-3
#: Nearest an imagined room lies to its parent on a map: the 5 % quantile of the room distances below.
GAP_M = 4.0 + 0.2 * 19 * 0.05
#: Draws per sampler on a map (the slow twin walks the map's cells in Python).
DRAWS_ON_MAP = 1_500

FRONTIER = ("bedroom", "dining_room")
KNOWN = ("living_room", "bedroom", "dining_room")
EXPLORED = ("living_room",)
POSITIONS = np.array([[6.0, 0.0], [0.0, -6.0]])
SEEN_CENTRE = (0.0, 0.0)


def completion_tables() -> CompletionTables:
    return CompletionTables(
        room_sets={
            set_key(["living_room", "kitchen", "bedroom", "dining_room"]): 0.4,
            set_key(["living_room", "kitchen", "bedroom", "bedroom", "dining_room", "bathroom"]): 0.2,
            set_key(["living_room", "bedroom", "dining_room"]): 0.1,
            set_key(["living_room", "kitchen", "kitchen"]): 0.3,  # never contains the known rooms
        },
        # With 3 known rooms: 0, 1 or 3 left unseen (2 and 4: no candidate set offers them).
        unseen_room_count={"3": {"0": 0.2, "1": 0.3, "2": 0.1, "3": 0.4}, "5": {"0": 1.0}},
        furniture_sets={
            "bedroom": {set_key(["bed", "nightstand"]): 0.5, set_key(["bed", "desk", "nightstand"]): 0.3, "": 0.2},
            "kitchen": {set_key(["fridge", "sink", "counter_top"]): 0.7, set_key(["fridge", "sink"]): 0.3},
            "dining_room": {set_key(["table", "chair", "chair"]): 1.0},
            "bathroom": {set_key(["toilet", "sink"]): 1.0},
        },
        furniture_distance_m={
            room: quantiles([0.5 + 0.1 * i for i in range(30)]) for room in ("bedroom", "kitchen", "dining_room", "bathroom")
        },
        room_distance_m=quantiles([4.0 + 0.2 * i for i in range(20)]),
        # An unseen kitchen or bathroom is less likely behind an explored living room they often open onto.
        adjacent_given_types={"living_room": {"kitchen": 0.6, "bathroom": 0.3, "bedroom": 0.5}},
    )


def link_model(completion: CompletionTables | None = None) -> LinkModel:
    rooms = ("living_room", "kitchen", "bedroom", "dining_room", "bathroom")
    furniture = ("bed", "nightstand", "desk", "fridge", "sink", "counter_top", "table", "chair", "toilet")
    uniform_rooms = {r: 1.0 / len(rooms) for r in rooms}
    return LinkModel(
        room_count={"3": 0.2, "4": 0.5, "6": 0.3},
        room_type=uniform_rooms,
        room_adjacency={
            "living_room": uniform_rooms,
            "bedroom": {"living_room": 0.5, "bathroom": 0.4, "bedroom": 0.1},
            "dining_room": {"kitchen": 0.8, "living_room": 0.2},
            "kitchen": {"dining_room": 0.6, "living_room": 0.4},
            "bathroom": {"bedroom": 1.0},
        },
        furniture_count={r: {"2": 0.5, "3": 0.5} for r in rooms},
        furniture_given_room={r: {f: 1.0 / len(furniture) for f in furniture} for r in rooms},
        object_given_furniture={"bed": {"book": 1.0}},
        object_given_room={"bedroom": {"book": 1.0}},
        direct_in_room={"book": 0.0},
        completion=completion_tables() if completion is None else completion,
    ).validate()


def fast_summary(tables: HallucinationTables, config: PlannerConfig, seed: int, draws: int = DRAWS,
                 space: FrontierSpace | None = None) -> list[dict]:
    compiled = fitted_tables(tables)
    assert compiled is not None
    rows = np.array([tables.row(r) for r in FRONTIER])
    known = [tables.row(r) for r in KNOWN]
    explored = [tables.row(r) for r in EXPLORED]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        c = hallucinate_fitted(compiled, rows, POSITIONS, known, config, rng, SEEN_CENTRE, space, explored)
        labels = [tables.room_labels[r] for r in c.slot_row.tolist()]
        furniture = [[] for _ in labels]
        radius = [[] for _ in labels]
        slot_offsets = [0.0] * len(FRONTIER) + c.offset[c.is_room].tolist()
        for is_room, slot, col, offset in zip(c.is_room.tolist(), c.slot.tolist(), c.furniture_col.tolist(),
                                              c.offset.tolist()):
            if not is_room:
                furniture[slot].append(tables.furniture_labels[col])
                radius[slot].append(offset - slot_offsets[slot])  # the straight metres from the room
        slot_positions = np.vstack([POSITIONS, c.positions[c.is_room]])
        out.append(_summary(labels, c.slot_parent.tolist(), slot_positions.tolist(), c.offset[c.is_room].tolist(),
                            furniture, radius))
    return out


def reference_summary(tables: HallucinationTables, config: PlannerConfig, seed: int, draws: int = DRAWS,
                      space: FrontierSpace | None = None) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        r = hallucinate_fitted_reference(tables, tables.link_model.completion, FRONTIER, POSITIONS.tolist(), KNOWN,
                                         config, rng, SEEN_CENTRE, space, EXPLORED)
        furniture = [[name for name, _, _ in pieces] for pieces in r["furniture"]]
        radius = [[offset - r["offset"][s] for _, _, offset in pieces] for s, pieces in enumerate(r["furniture"])]
        out.append(_summary(r["label"], r["parent"], [list(p) for p in r["position"]], r["offset"][len(FRONTIER):],
                            furniture, radius))
    return out


def _summary(labels: list[str], parents: list[int], positions: list[list[float]], room_offsets: list[float],
             furniture: list[list[str]], radius: list[list[float]]) -> dict:
    k = len(FRONTIER)
    unseen = tuple(sorted(labels[k:]))
    # Which known-frontier or unseen type each unseen room hangs off, as a multiset of (parent type, type).
    edges = tuple(sorted((labels[p], labels[s]) for s, p in enumerate(parents) if p >= 0))
    sets = tuple((labels[s], set_key(furniture[s])) for s in range(len(labels)))
    steps = [math.dist(positions[s], positions[p]) for s, p in enumerate(parents) if p >= 0]
    # Direction of the first unseen room off the bedroom frontier (x axis points away from the seen centre).
    angles = [math.atan2(positions[s][1] - positions[p][1], positions[s][0] - positions[p][0])
              for s, p in enumerate(parents) if p == 0]
    return {"unseen": unseen, "edges": edges, "sets": sets, "steps": steps, "radius": [x for r in radius for x in r],
            "angles": angles, "offsets": room_offsets, "room x": [p[0] for p in positions[k:]],
            "room y": [p[1] for p in positions[k:]]}


def chi_square_p(a: list, b: list) -> float:
    """p-value of a chi-square test that two samples of categories come from one distribution."""
    ca, cb = Counter(a), Counter(b)
    keys = sorted(set(ca) | set(cb), key=repr)
    if len(keys) < 2:
        return 1.0
    return float(chi2_contingency(np.array([[ca[k] for k in keys], [cb[k] for k in keys]]))[1])


def compare(fast: list[dict], slow: list[dict]) -> dict[str, float]:
    """p-values of every compared statistic (categorical: chi-square; distances: two-sample KS)."""
    p = {
        "unseen rooms": chi_square_p([f["unseen"] for f in fast], [s["unseen"] for s in slow]),
        "parents": chi_square_p([f["edges"] for f in fast], [s["edges"] for s in slow]),
    }
    for slot in range(len(FRONTIER)):
        p[f"furniture of frontier {slot}"] = chi_square_p([f["sets"][slot] for f in fast], [s["sets"][slot] for s in slow])
    for key in ("steps", "radius", "angles", "offsets", "room x", "room y"):
        a = [x for f in fast for x in f[key]]
        b = [x for s in slow for x in s[key]]
        p[key] = float(ks_2samp(a, b).pvalue)
    return p


def test_fast_sampler_matches_its_slow_twin_in_distribution() -> None:
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    p = compare(fast_summary(tables, config, seed=11), reference_summary(tables, config, seed=12))
    assert min(p.values()) > P_FAIL, p


def map_space() -> FrontierSpace:
    """The frontier of ``FRONTIER`` on ``two_rooms_and_a_closet``: the living room (0, 0) explored,
    the bedroom (6, 0) open to the rest of the floor, the dining room (0, -6) a closed box."""
    rooms = (KnownRoom((0.0, 0.0), True), KnownRoom(tuple(POSITIONS[0]), False), KnownRoom(tuple(POSITIONS[1]), False))
    return FrontierSpace(unseen_space(two_rooms_and_a_closet(), rooms), (1, 2))


@pytest.mark.slow
def test_fast_sampler_matches_its_slow_twin_on_a_map() -> None:
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    space = map_space()
    p = compare(fast_summary(tables, config, seed=21, draws=DRAWS_ON_MAP, space=space),
                reference_summary(tables, config, seed=22, draws=DRAWS_ON_MAP, space=space))
    assert min(p.values()) > P_FAIL, p


def test_the_map_comparison_rejects_the_map_less_twin() -> None:
    """The same comparison tells the map's placement from the map-less one (positions, distances)."""
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    p = compare(fast_summary(tables, config, seed=21, draws=1000, space=map_space()),
                reference_summary(tables, config, seed=22, draws=1000))
    assert min(p["room y"], p["steps"], p["offsets"]) < P_FAIL, p


def test_on_a_map_imagined_nodes_stay_on_unseen_floor_of_their_region() -> None:
    tables = HallucinationTables(link_model())
    compiled = fitted_tables(tables)
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    space = map_space()
    unseen = space.space
    rows = np.array([tables.row(r) for r in FRONTIER])
    known = [tables.row(r) for r in KNOWN]
    rng = np.random.default_rng(4)
    rooms = 0
    for _ in range(400):
        c = hallucinate_fitted(compiled, rows, POSITIONS, known, config, rng, SEEN_CENTRE, space)
        slot_anchor = np.concatenate([np.arange(len(FRONTIER)), c.anchor[c.is_room]])
        for is_room, slot, anchor, position, offset in zip(c.is_room.tolist(), c.slot.tolist(), c.anchor.tolist(),
                                                           c.positions.tolist(), c.offset.tolist()):
            cell = unseen.cell_of(tuple(position))
            assert cell is not None and unseen.free[cell] and unseen.unseen[cell], (is_room, position)
            assert unseen.owner[cell] == space.frontier_rooms[anchor]  # in its room's region
            assert slot_anchor[slot] == anchor
            if is_room:
                rooms += 1
                assert anchor == 0, "the dining room is a closed box: nothing hangs off it"
                # behind the doorway: the cell's geodesic distance from the bedroom clears the gap
                assert float(unseen.distance_m[cell]) >= GAP_M - 1e-9
                assert offset >= math.dist(position, POSITIONS[0]) - 1e-9  # the straight tree length
    assert rooms > 100


@pytest.mark.dataset
def test_on_dataset_houses_nothing_imagined_lands_on_a_wall_or_a_seen_room(dataset_dir) -> None:
    from prophec_msgs_py.dataset import load_dataset_house
    from prophec_msgs_py.scene_graph import NodeClass
    from prophec_msgs_py.search import Scenario
    from prophec_msgs_py.statistics import dataset_link_model
    from prophec_sim.world.household import World

    tables = HallucinationTables(dataset_link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    placed = 0
    for number in range(0, 500, 25):  # tuning-split houses
        house = load_dataset_house(dataset_dir, number)
        world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
        graph = world.observed
        frontier = [r.id for r in graph.of_class(NodeClass.ROOM) if graph.is_frontier_room(r.id)]
        if not frontier:
            continue
        known = KnownRooms.of(graph, tables, frontier, house.grid)
        assert known.space is not None
        rows = np.array([tables.row(graph.node(f).label) for f in frontier])
        positions = np.array([graph.node(f).position for f in frontier])
        seen = [i for i, room in enumerate(known.space.space.rooms) if room.seen]
        for seed in range(10):
            c = complete(tables, rows, positions, len(known.rows), config, np.random.default_rng(seed), None, known)
            for position in c.positions.tolist():
                assert house.grid.is_free(house.grid.cell_of(tuple(position))), (house.id, position)
                assert known.space.space.owner_of(tuple(position)) not in seen, (house.id, position)
                placed += 1
    assert placed > 1000


def test_the_comparison_rejects_a_sampler_that_differs() -> None:
    """The same comparison catches a twin drawn from other tables (one furniture set shifted by 0.1)."""
    tables = HallucinationTables(link_model())
    shifted = completion_tables()
    bedroom = dict(shifted.furniture_sets["bedroom"])
    bedroom[set_key(["bed", "nightstand"])] -= 0.1
    bedroom[""] += 0.1
    other = HallucinationTables(link_model(replace(shifted, furniture_sets={**shifted.furniture_sets, "bedroom": bedroom})))
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    p = compare(fast_summary(tables, config, seed=11), reference_summary(other, config, seed=12))
    assert p["furniture of frontier 0"] < P_FAIL, p


def test_unseen_rooms_complete_a_set_that_contains_the_known_rooms() -> None:
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    unseen = Counter(s["unseen"] for s in fast_summary(tables, config, seed=3, draws=700))
    # Sets holding the known rooms leave 1, 3 and 0 rooms unseen; the unseen count weighs them
    # 0.3 : 0.4 : 0.2 (the 0.1 of two unseen rooms has no set). Never two kitchens.
    assert set(unseen) == {("kitchen",), ("bathroom", "bedroom", "kitchen"), ()}
    assert unseen[("bathroom", "bedroom", "kitchen")] > unseen[("kitchen",)] > unseen[()]
    assert abs(unseen[()] / 700 - 0.2 / 0.9) < 0.06


def test_without_an_unseen_count_row_the_sets_weigh_alone() -> None:
    tables = HallucinationTables(link_model(replace(completion_tables(), unseen_room_count={})))
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    unseen = Counter(s["unseen"] for s in fast_summary(tables, config, seed=3, draws=700))
    # p(C) H(K | C) A(E | C): (kitchen) 0.4 / binom(4, 3) * (1 - 0.6) = 0.04; (bathroom, bedroom,
    # kitchen) 0.2 * 2 / binom(6, 3) = 0.02 (either bedroom can be the known one), times
    # (1 - 0.3) (1 - 0.5) (1 - 0.6) = 0.0028; () 0.1 * 1.
    total = 0.04 + 0.0028 + 0.1
    expected = {("kitchen",): 0.04 / total, ("bathroom", "bedroom", "kitchen"): 0.0028 / total, (): 0.1 / total}
    assert set(unseen) == set(expected)
    for key, p in expected.items():
        assert abs(unseen[key] / 700 - p) < 0.06, (key, unseen[key] / 700, p)


def test_a_type_that_always_opens_onto_the_explored_room_is_never_unseen() -> None:
    """Entering a room shows its doorways: with kitchens always next to living rooms, a set whose
    kitchen would be unseen behind the explored living room is no candidate."""
    completion = replace(completion_tables(), adjacent_given_types={"living_room": {"kitchen": 1.0}})
    tables = HallucinationTables(link_model(completion))
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    unseen = Counter(s["unseen"] for s in fast_summary(tables, config, seed=4, draws=300))
    assert set(unseen) == {()}
    slow = Counter(s["unseen"] for s in reference_summary(tables, config, seed=4, draws=100))
    assert set(slow) == {()}


def test_furniture_sets_keep_their_multiplicities_and_the_cap() -> None:
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    summaries = fast_summary(tables, config, seed=5, draws=300)
    sets = {s for summary in summaries for s in summary["sets"]}
    allowed = {(room, key) for room, row in completion_tables().furniture_sets.items() for key in row}
    assert sets <= allowed and ("dining_room", set_key(["table", "chair", "chair"])) in sets
    capped = fast_summary(tables, replace(config, max_furniture_per_room=2), seed=5, draws=300)
    assert all(len(key.split("+")) <= 2 for summary in capped for _, key in summary["sets"] if key)
    # The dining room's only set has 3 pieces: under a cap of 2 it stays empty.
    assert all(dict(summary["sets"])["dining_room"] == "" for summary in capped)


def test_unseen_rooms_lie_behind_their_parent_away_from_the_seen_part() -> None:
    tables = HallucinationTables(link_model())
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    summaries = fast_summary(tables, config, seed=9, draws=500)
    steps = [x for s in summaries for x in s["steps"]]
    assert steps and min(steps) >= 4.0 - 1e-9 and max(steps) <= 7.8 + 1e-9  # the room-distance quantiles
    angles = [a for s in summaries for a in s["angles"]]
    assert angles and max(abs(a) for a in angles) <= math.pi / 2 + 1e-9  # away from the seen centre (+x)
    radius = [x for s in summaries for x in s["radius"]]
    assert radius and min(radius) >= 0.5 - 1e-9 and max(radius) <= 3.4 + 1e-9


def test_a_house_unlike_the_tables_gets_no_unseen_room() -> None:
    tables = HallucinationTables(link_model())
    compiled = fitted_tables(tables)
    assert compiled is not None
    rows = np.array([tables.row("bedroom")])
    known = [tables.row(r) for r in ("living_room", "living_room", "bedroom")]  # no set has two living rooms
    c = hallucinate_fitted(compiled, rows, np.zeros((1, 2)), known, PlannerConfig(), np.random.default_rng(0))
    assert c.extra_rooms == 0 and not c.is_room.any()


def test_the_setting_picks_the_model() -> None:
    tables = HallucinationTables(link_model())
    rows = np.array([tables.row(r) for r in FRONTIER])
    known = KnownRooms(tuple(tables.row(r) for r in KNOWN), SEEN_CENTRE)

    def draw(model: HallucinationModel, seed: int = 1):
        config = PlannerConfig(hallucination_model=model)
        return complete(tables, rows, POSITIONS, len(KNOWN), config, np.random.default_rng(seed), None, known)

    assert draw(HallucinationModel.OFF).size == 0
    independent = draw(HallucinationModel.INDEPENDENT)
    expected = hallucinate(tables, rows, POSITIONS, len(KNOWN), PlannerConfig(), np.random.default_rng(1))
    np.testing.assert_array_equal(independent.furniture_col, expected.furniture_col)
    fitted = draw(HallucinationModel.FITTED)
    compiled = fitted_tables(tables)
    again = hallucinate_fitted(compiled, rows, POSITIONS, known.rows, PlannerConfig(), np.random.default_rng(1), SEEN_CENTRE)
    np.testing.assert_array_equal(fitted.furniture_col, again.furniture_col)
    # Without completion tables the fitted setting takes the independent path.
    bare = HallucinationTables(replace(link_model(), completion=None))
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    fallback = complete(bare, rows, POSITIONS, len(KNOWN), config, np.random.default_rng(1), None, known)
    np.testing.assert_array_equal(fallback.furniture_col, expected.furniture_col)


def test_completion_tables_round_trip_through_the_link_model_json() -> None:
    model = link_model()
    again = LinkModel.from_dict(model.to_dict())
    assert again.completion == model.completion
    assert "completion" not in replace(model, completion=None).to_dict()


@pytest.mark.parametrize("broken", ["sum", "quantiles"])
def test_malformed_completion_tables_are_named(broken: str) -> None:
    from prophec_msgs_py.link_model import LinkModelError

    data = link_model().to_dict()
    if broken == "sum":
        data["completion"]["room_sets"]["kitchen"] = 0.5
        match = "room_sets: probabilities sum"
    else:
        data["completion"]["room_distance_m"] = [1.0, 0.5]
        match = "room_distance_m: 2 quantiles"
    with pytest.raises(LinkModelError, match=match):
        LinkModel.from_dict(data)


@pytest.mark.dataset
def test_the_decision_grid_is_the_house_plan_only_for_the_fitted_model(dataset_dir) -> None:
    from prophec_msgs_py.dataset import load_dataset_house
    from prophec_planner.planner_maps import PlannerMaps
    from prophec_planner.sampling import decision_grid

    house = load_dataset_house(dataset_dir, 0)
    maps = PlannerMaps.from_house(house)
    robot = house.rooms()[0]
    fitted = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    assert decision_grid(maps, house.graph, robot, fitted, None) is house.grid
    assert decision_grid(None, house.graph, robot, fitted, None) is None
    independent = PlannerConfig(hallucination_model=HallucinationModel.INDEPENDENT)
    assert decision_grid(maps, house.graph, robot, independent, None) is None
