"""Household generator and household tables: validity, determinism, table consistency, data-set sanity."""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from prophec_msgs_py.household_tables import (
    LINK_MODEL_SOURCE,
    TABLES_RESOURCE,
    HouseholdTablesError,
    build_link_model,
    default_link_model,
    load_household_tables,
    parse_household_tables,
)
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import NodeClass, Relation, SceneGraph
from prophec_sim.world.generator import (
    BUILDING_ID,
    GenerationFailed,
    GeneratorConfig,
    GeneratorError,
    generate_house,
    measure_room_statistics,
)

#: Houses checked for validity.
VALIDITY_HOUSES = 1000
#: Houses (a prefix of the validity set) whose facts are compared with the data set's.
FREQUENCY_HOUSES = 300
#: Seeds for the fresh check of the tables' measured section (disjoint from the measured seeds 0..2999).
MEASURE_SEEDS = range(5000, 5300)
#: Common rooms: every house must hold one of them.
COMMON_ROOMS = {"living_room", "dining_room", "kitchen"}
#: Tolerances of the frequency comparisons: |p_hat - p| <= SIGMAS * standard error + SLACK.
SIGMAS = 4.0
SLACK = 0.005
#: Rows (given values) with fewer samples than this are not compared.
MIN_SAMPLES = 40


@pytest.fixture(scope="module")
def houses() -> list[House]:
    return [generate_house(seed) for seed in range(VALIDITY_HOUSES)]


@pytest.fixture(scope="module")
def tables():
    return load_household_tables()


@pytest.fixture(scope="module")
def model() -> LinkModel:
    return default_link_model()


# -- validity ------------------------------------------------------------------------------------


def _cells(house: House, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    grid = house.grid
    cols = np.floor((points[:, 0] - grid.origin[0]) / grid.resolution_m).astype(int)
    rows = np.floor((points[:, 1] - grid.origin[1]) / grid.resolution_m).astype(int)
    return rows, cols


def _check_house(house: House) -> None:
    graph, grid = house.graph, house.grid
    rooms = graph.of_class(NodeClass.ROOM)
    assert 2 <= len(rooms) <= 6
    assert len({n.id for n in graph}) == len(graph)
    # The graph re-validates from its parts (unique ids, layer order, one parent, lateral classes).
    SceneGraph(graph.nodes.values(), graph.edges)
    assert graph.root == BUILDING_ID
    assert set(graph.children(BUILDING_ID)) == {r.id for r in rooms}

    # Ids are <label><instance>, instances counted per type from 0 over the house.
    per_label: dict[str, list[int]] = defaultdict(list)
    for node in graph:
        if node.node_class is not NodeClass.BUILDING:
            assert node.id.startswith(node.label) and node.id[len(node.label):].isdigit(), node.id
            per_label[node.label].append(int(node.id[len(node.label):]))
    for label, numbers in per_label.items():
        assert sorted(numbers) == list(range(len(numbers))), label

    # Every object hangs from exactly one container: its furniture or its room.
    contains_into = Counter(e.target for e in graph.edges if e.relation is Relation.CONTAINS)
    for obj in graph.of_class(NodeClass.OBJECT):
        assert contains_into[obj.id] == 1
        assert graph.node(graph.parent(obj.id)).node_class in (NodeClass.FURNITURE, NodeClass.ROOM)
    for furniture in graph.of_class(NodeClass.FURNITURE):
        assert graph.node(graph.parent(furniture.id)).node_class is NodeClass.ROOM
    for room in rooms:  # no furniture type twice in one room
        pieces = [graph.node(k).label for k in graph.children(room.id) if graph.node(k).node_class is NodeClass.FURNITURE]
        assert len(pieces) == len(set(pieces)), room.id

    # Near edges form a clique per room and join only furniture of one room.
    near = {frozenset((e.source, e.target)) for e in graph.edges if e.relation is Relation.NEAR}
    expected_near = set()
    for room in rooms:
        kids = [k for k in graph.children(room.id) if graph.node(k).node_class is NodeClass.FURNITURE]
        expected_near |= {frozenset((a, b)) for i, a in enumerate(kids) for b in kids[i + 1:]}
    assert near == expected_near

    # All rooms reachable through doorways (graph level) ...
    adjacent = [(e.source, e.target) for e in graph.edges if e.relation is Relation.ADJACENT]
    reached, frontier = {rooms[0].id}, [rooms[0].id]
    while frontier:
        here = frontier.pop()
        for a, b in adjacent:
            for x, y in ((a, b), (b, a)):
                if x == here and y not in reached:
                    reached.add(y)
                    frontier.append(y)
    assert reached == {r.id for r in rooms}
    # ... every adjacent pair shares exactly one doorway point, lying on a free cell.
    for a, b in adjacent:
        shared = set(graph.node(a).doorways) & set(graph.node(b).doorways)
        assert len(shared) == 1
    door_pts = np.array([d for r in rooms for d in r.doorways])
    rows, cols = _cells(house, door_pts)
    assert not grid.occupied[rows, cols].any()

    # Grid level: the outer border is closed, and every approach point is free and in the main
    # 4-connected free component (the one holding most free cells).
    occ = grid.occupied
    assert occ[0, :].all() and occ[-1, :].all() and occ[:, 0].all() and occ[:, -1].all()
    labels, n_labels = ndimage.label(~occ)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    main = int(np.argmax(sizes))
    placed = [n for n in graph if n.node_class is not NodeClass.BUILDING]
    assert all(n.approach is not None for n in placed)
    rows, cols = _cells(house, np.array([n.approach for n in placed]))
    assert ((rows >= 0) & (rows < grid.height) & (cols >= 0) & (cols < grid.width)).all()
    assert (labels[rows, cols] == main).all()
    # Each room's floor is one free rectangle: its contour's cells are all free and in the main component.
    for room in rooms:
        xs = [p[0] for p in room.contour]
        ys = [p[1] for p in room.contour]
        r0, c0 = grid.cell_of((min(xs) + 1e-6, min(ys) + 1e-6))
        r1, c1 = grid.cell_of((max(xs) - 1e-6, max(ys) - 1e-6))
        assert not occ[r0 : r1 + 1, c0 : c1 + 1].any()
        assert (labels[r0 : r1 + 1, c0 : c1 + 1] == main).all()

    # Each node lies inside its own room's rectangle (position and approach).
    bounds = {r.id: (min(p[0] for p in r.contour), max(p[0] for p in r.contour),
                     min(p[1] for p in r.contour), max(p[1] for p in r.contour)) for r in rooms}
    ids = [n.id for n in placed]
    box = np.array([bounds[graph.room_of(i)] for i in ids])
    for attr in ("position", "approach"):
        pts = np.array([getattr(n, attr) for n in placed])
        assert ((pts[:, 0] > box[:, 0]) & (pts[:, 0] < box[:, 1]) & (pts[:, 1] > box[:, 2]) & (pts[:, 1] < box[:, 3])).all()


def test_generated_houses_are_valid(houses: list[House]) -> None:
    for house in houses:
        try:
            _check_house(house)
        except AssertionError as err:
            raise AssertionError(f"{house.id}: {err}") from err


def test_house_identity_and_meta() -> None:
    house = generate_house(12)
    assert house.id == "gen-12"
    assert house.source == "generator:seed=12"
    assert house.meta["seed"] == 12
    assert house.meta["generator_config"] == GeneratorConfig().to_dict()
    assert house.grid.resolution_m == GeneratorConfig().resolution_m
    # About 14 m x 14 m inside: the room rectangles tile the footprint up to the inner walls.
    rooms = house.graph.of_class(NodeClass.ROOM)
    xs = [p[0] for r in rooms for p in r.contour]
    ys = [p[1] for r in rooms for p in r.contour]
    assert max(xs) - min(xs) == pytest.approx(14.0) and max(ys) - min(ys) == pytest.approx(14.0)
    building = house.graph.node(BUILDING_ID)
    assert building.position == pytest.approx(((min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2))
    # The room tree of the meta data joins all rooms through doorways.
    adjacent = {frozenset((e.source, e.target)) for e in house.graph.edges if e.relation is Relation.ADJACENT}
    tree = house.meta["room_tree"]
    assert len(tree) == len(rooms) - 1 and all(frozenset(pair) in adjacent for pair in tree)


def test_every_house_holds_a_common_room(houses: list[House]) -> None:
    with_living = 0
    for house in houses:
        labels = {house.graph.node(r).label for r in house.rooms()}
        assert labels & COMMON_ROOMS, house.id
        with_living += "living_room" in labels
    assert with_living / len(houses) > 0.85


def test_door_pairs_respect_the_adjacency_table(houses: list[House], tables) -> None:
    for house in houses:
        graph = house.graph
        for pair in house.meta["room_tree"]:
            parent, child = (graph.node(i).label for i in pair)
            assert tables.room_adjacency[parent].probability(child) > 0, (house.id, parent, child)
        for edge in graph.edges:
            if edge.relation is Relation.ADJACENT:
                a, b = graph.node(edge.source).label, graph.node(edge.target).label
                assert tables.room_adjacency[a].probability(b) > 0 or tables.room_adjacency[b].probability(a) > 0


# -- determinism and config ----------------------------------------------------------------------


def test_same_seed_same_house() -> None:
    first = generate_house(42)
    for seed in (1, 2, 3):  # no hidden state between calls
        generate_house(seed)
    again = generate_house(42)
    assert first.graph == again.graph
    assert [n for n in first.graph] == [n for n in again.graph]
    assert {e.key for e in first.graph.edges} == {e.key for e in again.graph.edges}
    assert np.array_equal(first.grid.occupied, again.grid.occupied)
    assert first.meta == again.meta


def test_different_seeds_different_houses(houses: list[House]) -> None:
    subset = houses[:50]
    fingerprints = {(tuple(sorted((n.id, n.position) for n in h.graph)), h.grid.occupied.tobytes()) for h in subset}
    assert len(fingerprints) == len(subset)


def test_config_limits_rooms_and_rejects_bad_input() -> None:
    small = GeneratorConfig(max_rooms=3)
    for seed in range(30):
        house = generate_house(seed, small)
        assert len(house.rooms()) <= 3
        _check_house(house)
    with pytest.raises(GeneratorError, match="seed"):
        generate_house(-1)
    with pytest.raises(GeneratorError, match="seed"):
        generate_house(1.5)  # type: ignore[arg-type]
    with pytest.raises(GeneratorError, match="door_width_m"):
        GeneratorConfig(door_width_m=0.0).validate()
    with pytest.raises(GeneratorError, match="min_room_side_m"):
        generate_house(0, GeneratorConfig(min_room_side_m=0.8))
    with pytest.raises(GeneratorError, match="max_rooms"):
        generate_house(0, GeneratorConfig(max_rooms=1))
    with pytest.raises(GeneratorError, match="extra_door_probability"):
        GeneratorConfig(extra_door_probability=1.5).validate()
    assert issubclass(GenerationFailed, GeneratorError)


def test_other_resolution_still_valid() -> None:
    config = GeneratorConfig(resolution_m=0.1, footprint_width_m=10.0, footprint_height_m=12.0)
    for seed in range(20):
        house = generate_house(seed, config)
        assert house.grid.resolution_m == 0.1
        _check_house(house)


# -- tables --------------------------------------------------------------------------------------


def test_default_link_model_validates(model: LinkModel, tables) -> None:
    assert model.validate() is model
    assert model.source == LINK_MODEL_SOURCE
    assert default_link_model() is model  # cached
    assert set(model.room_types) == set(tables.room_types) and len(model.room_types) == 9
    assert len(model.furniture_types) > 20
    assert len(model.object_types) == 40
    assert {"wrench", "drill", "toolbox"} <= set(model.object_types)
    assert model.max_rooms() == 6
    assert max(int(k) for row in model.furniture_count.values() for k in row) <= 6
    assert {o for o, p in model.direct_in_room.items() if p == 1.0} == {
        "painting", "broom", "mop", "dustpan", "vacuum_cleaner", "trash_can", "bicycle"
    }
    assert set(model.direct_in_room.values()) == {0.0, 1.0}
    assert LinkModel.from_dict(model.to_dict()).to_dict() == model.to_dict()
    # Every room type's objects and every furniture type's objects are known to the model.
    for furniture in model.furniture_types:
        assert furniture in model.object_given_furniture
    # Milk only on fridges, in the tables too.
    assert [f for f, row in model.object_given_furniture.items() if row.get("milk", 0) > 0] == ["fridge"]


def test_tables_reject_bad_input() -> None:
    raw = json.loads(resources.files("prophec_msgs_py").joinpath(TABLES_RESOURCE).read_text(encoding="utf-8"))
    parse_household_tables(raw)
    bad = json.loads(json.dumps(raw))
    bad["room_count"]["6"] = 0.5
    with pytest.raises(HouseholdTablesError, match="room_count"):
        parse_household_tables(bad)
    bad = json.loads(json.dumps(raw))
    del bad["objects_on_furniture"]["fridge"]
    with pytest.raises(HouseholdTablesError, match="fridge"):
        parse_household_tables(bad)
    bad = json.loads(json.dumps(raw))
    bad["objects_in_room"]["kitchen"]["objects"] = {"trash_can": 0.5, "milk": 0.5}
    with pytest.raises(HouseholdTablesError, match="milk"):
        parse_household_tables(bad)
    bad = json.loads(json.dumps(raw))
    bad["furniture"]["pantry"]["count"] = {"1": 0.5, "9": 0.5}
    with pytest.raises(HouseholdTablesError, match="pantry"):
        parse_household_tables(bad)
    bad = json.loads(json.dumps(raw))
    bad["format"] = "something-else"
    with pytest.raises(HouseholdTablesError, match="format"):
        parse_household_tables(bad)
    unmeasured = json.loads(json.dumps(raw))
    del unmeasured["measured"]
    with pytest.raises(HouseholdTablesError, match="measured"):
        build_link_model(parse_household_tables(unmeasured))


def _compare(where: str, counts: Mapping[str, int], expected: Mapping[str, float]) -> None:
    """Empirical shares against a probability row, binomial standard errors."""
    n = sum(counts.values())
    for key in set(counts) | set(expected):
        p = expected.get(key, 0.0)
        p_hat = counts.get(key, 0) / n
        assert p > 0 or counts.get(key, 0) == 0, f"{where}: {key!r} sampled but has probability 0"
        tolerance = SIGMAS * math.sqrt(p * (1 - p) / n) + SLACK
        assert abs(p_hat - p) <= tolerance, f"{where}[{key!r}]: {p_hat:.3f} vs {p:.3f} (n={n})"


def test_empirical_frequencies_match_the_link_model(houses: list[House], model: LinkModel) -> None:
    room_count: Counter[str] = Counter()
    furniture_count: dict[str, Counter[str]] = defaultdict(Counter)
    furniture_given_room: dict[str, Counter[str]] = defaultdict(Counter)
    object_given_furniture: dict[str, Counter[str]] = defaultdict(Counter)
    object_given_room: dict[str, Counter[str]] = defaultdict(Counter)
    for house in houses:  # all of them: the tolerance must be tight enough to tell sampling schemes apart
        graph = house.graph
        rooms = graph.of_class(NodeClass.ROOM)
        room_count[str(len(rooms))] += 1
        for room in rooms:
            kids = [graph.node(k) for k in graph.children(room.id)]
            pieces = [k for k in kids if k.node_class is NodeClass.FURNITURE]
            furniture_count[room.label][str(len(pieces))] += 1
            furniture_given_room[room.label].update(k.label for k in pieces)
            for piece in pieces:
                on = [graph.node(o).label for o in graph.children(piece.id)]
                object_given_furniture[piece.label].update(on)
                object_given_room[room.label].update(on)
            object_given_room[room.label].update(k.label for k in kids if k.node_class is NodeClass.OBJECT)
    _compare("room_count", room_count, model.room_count)
    compared = 0
    for name, empirical in (
        ("furniture_count", furniture_count),
        ("furniture_given_room", furniture_given_room),
        ("object_given_furniture", object_given_furniture),
        ("object_given_room", object_given_room),
    ):
        table = getattr(model, name)
        for given, counts in empirical.items():
            if sum(counts.values()) >= MIN_SAMPLES:
                _compare(f"{name}[{given!r}]", counts, table[given])
                compared += 1
    assert compared >= 40  # most rows had enough samples to be compared


def _total_variation(counts: Mapping[str, int], expected: Mapping[str, float]) -> float:
    n = sum(counts.values())
    return 0.5 * sum(abs(counts.get(k, 0) / n - expected.get(k, 0.0)) for k in set(counts) | set(expected))


def test_measured_room_statistics_are_current(model: LinkModel) -> None:
    """The tables' measured section (room types, doorway neighbours) still describes the generator."""
    fresh = measure_room_statistics(MEASURE_SEEDS)
    assert _total_variation(fresh["room_type_counts"], model.room_type) < 0.05
    for room, counts in fresh["doorway_counts"].items():
        if sum(counts.values()) >= 100:
            assert _total_variation(counts, model.room_adjacency[room]) < 0.12, room
        assert all(model.room_adjacency[room].get(u, 0) > 0 for u in counts), room


# -- sanity against the data set -----------------------------------------------------------------


def _dataset_facts(dataset_dir: Path) -> dict[str, object]:
    bathrooms = bathrooms_with_toilet = 0
    kitchens = kitchens_with_fridge = 0
    houses = houses_with_living = 0
    room_counts: list[int] = []
    milk_parents: set[str] = set()
    direct_types: set[str] = set()
    furniture_types: set[str] = set()
    object_types: set[str] = set()
    for path in sorted(dataset_dir.glob("house_*.json")):
        data = json.loads(path.read_text(encoding="utf-8"))
        label = {n["id"]: n["label"] for n in data["nodes"]}
        kind = {n["id"]: n["class"] for n in data["nodes"]}
        children: dict[str, list[str]] = defaultdict(list)
        for e in data["edges"]:
            if e["relation"] == "contains":
                children[e["source"]].append(e["target"])
        rooms = [n for n in data["nodes"] if n["class"] == "room"]
        houses += 1
        room_counts.append(len(rooms))
        houses_with_living += any(r["label"] == "living_room" for r in rooms)
        for r in rooms:
            kid_labels = {label[k] for k in children[r["id"]]}
            if r["label"] == "bathroom":
                bathrooms += 1
                bathrooms_with_toilet += "toilet" in kid_labels
            if r["label"] == "kitchen":
                kitchens += 1
                kitchens_with_fridge += "fridge" in kid_labels
        for n in data["nodes"]:
            if n["class"] == "furniture":
                furniture_types.add(n["label"])
            elif n["class"] == "object":
                object_types.add(n["label"])
                if n["label"] == "milk":
                    milk_parents.add(label[n["parent"]])
                if kind[n["parent"]] == "room":
                    direct_types.add(n["label"])
    return {
        "toilet_share": bathrooms_with_toilet / bathrooms,
        "fridge_share": kitchens_with_fridge / kitchens,
        "living_share": houses_with_living / houses,
        "room_counts": room_counts,
        "milk_parents": milk_parents,
        "direct_types": direct_types,
        "furniture_types": furniture_types,
        "object_types": object_types,
    }


def _generated_facts(houses: list[House]) -> dict[str, object]:
    bathrooms = bathrooms_with_toilet = kitchens = kitchens_with_fridge = houses_with_living = 0
    milk_parents: set[str] = set()
    direct_types: set[str] = set()
    room_counts = []
    for house in houses:
        graph = house.graph
        rooms = graph.of_class(NodeClass.ROOM)
        room_counts.append(len(rooms))
        houses_with_living += any(r.label == "living_room" for r in rooms)
        for r in rooms:
            kid_labels = {graph.node(k).label for k in graph.children(r.id)}
            if r.label == "bathroom":
                bathrooms += 1
                bathrooms_with_toilet += "toilet" in kid_labels
            if r.label == "kitchen":
                kitchens += 1
                kitchens_with_fridge += "fridge" in kid_labels
        for obj in graph.of_class(NodeClass.OBJECT):
            parent = graph.node(graph.parent(obj.id))
            if obj.label == "milk":
                milk_parents.add(parent.label)
            if parent.node_class is NodeClass.ROOM:
                direct_types.add(obj.label)
    return {
        "toilet_share": bathrooms_with_toilet / bathrooms,
        "fridge_share": kitchens_with_fridge / kitchens,
        "living_share": houses_with_living / len(houses),
        "room_counts": room_counts,
        "milk_parents": milk_parents,
        "direct_types": direct_types,
    }


def test_sane_against_the_data_set(dataset_dir: Path, houses: list[House], model: LinkModel) -> None:
    data = _dataset_facts(dataset_dir)
    gen = _generated_facts(houses[:FREQUENCY_HOUSES])
    for facts in (data, gen):
        assert facts["toilet_share"] >= 0.9  # bathrooms usually hold a toilet
        assert facts["fridge_share"] >= 0.9  # kitchens hold a fridge
        assert facts["milk_parents"] == {"fridge"}  # milk only on fridges
        assert facts["living_share"] >= 0.85  # (almost) every house has a living room
        assert 2 <= min(facts["room_counts"]) and max(facts["room_counts"]) <= 6
    assert abs(float(np.median(gen["room_counts"])) - float(np.median(data["room_counts"]))) <= 1
    # The same seven object types lie directly in rooms in both.
    assert gen["direct_types"] == data["direct_types"]
    # The generator's vocabulary covers the data set's.
    assert data["furniture_types"] <= set(model.furniture_types)
    assert data["object_types"] <= set(model.object_types)


def test_retries_stay_deterministic_and_valid() -> None:
    """A small footprint cannot hold 5-6 rooms: those draws are retried with derived seeds."""
    cramped = GeneratorConfig(footprint_width_m=6.0, footprint_height_m=6.0)
    retried = 0
    for seed in range(40):
        house = generate_house(seed, cramped)
        _check_house(house)
        retried += house.meta["attempt"] > 0
        assert generate_house(seed, cramped).graph == house.graph
    assert retried > 0
    with pytest.raises(GenerationFailed, match="seed 3"):
        generate_house(3, GeneratorConfig(footprint_width_m=3.0, footprint_height_m=3.0, max_attempts=3))


def test_fitting_generated_houses_gives_back_the_default_model(houses: list[House], model: LinkModel) -> None:
    """The statistics module's fit of generated houses agrees with the default link model."""
    statistics = pytest.importorskip("prophec_msgs_py.statistics")
    fitted = statistics.fit_link_model(houses, smoothing=0)
    assert _total_variation(
        {k: round(v * 10**6) for k, v in fitted.room_type.items()}, model.room_type
    ) < 0.03
    # Total-variation tolerance per table: object rows spread over ~30 types, so their sampling noise
    # over 1000 houses is larger (the exact per-entry check is test_empirical_frequencies_...).
    tolerance = {"room_adjacency": 0.08, "furniture_given_room": 0.08, "furniture_count": 0.08, "object_given_room": 0.12}
    for name, limit in tolerance.items():
        for given, row in getattr(fitted, name).items():
            counts = {k: round(v * 10**6) for k, v in row.items()}
            assert _total_variation(counts, getattr(model, name)[given]) < limit, (name, given)
    assert fitted.direct_in_room == {o: p for o, p in model.direct_in_room.items() if o in fitted.direct_in_room}
