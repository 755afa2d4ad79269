"""Link-model fitting: exact counts on a hand-built house, and sanity of the tables fitted from the data set."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.dataset import iter_houses
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import ROW_SUM_TOLERANCE, LinkModel
from prophec_msgs_py.completion_model import set_key
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.statistics import (
    DEFAULT_PSEUDO_COUNT,
    ROOM_SET_PSEUDO_HOUSES,
    StatisticsError,
    smoothed_room_sets,
    fit_link_model,
    dataset_link_model,
    dataset_link_model_path,
    fit_link_model_from_dir,
    fit_split_link_model,
    main,
)

#: Largest probability an unseen (smoothing-only) pair may get in the data-set fit.
UNSEEN_MAX = 1e-3
#: Largest change smoothing may make to an observed probability (k * vocabulary / smallest row total).
SEEN_SHIFT_MAX = 0.02


def _tiny_house(house_id: str = "tiny") -> House:
    """kitchen (fridge with 2 milk, a counter_top with a cup) -- bathroom (toilet, a painting on the wall)."""
    def node(nid: str, cls: NodeClass, label: str) -> Node:
        return Node(nid, cls, label, (0.0, 0.0))

    nodes = [
        node("house", NodeClass.BUILDING, "house"),
        node("kitchen0", NodeClass.ROOM, "kitchen"),
        node("bathroom0", NodeClass.ROOM, "bathroom"),
        node("fridge0", NodeClass.FURNITURE, "fridge"),
        node("counter_top0", NodeClass.FURNITURE, "counter_top"),
        node("toilet0", NodeClass.FURNITURE, "toilet"),
        node("milk0", NodeClass.OBJECT, "milk"),
        node("milk1", NodeClass.OBJECT, "milk"),
        node("cup0", NodeClass.OBJECT, "cup"),
        node("painting0", NodeClass.OBJECT, "painting"),
    ]
    c = Relation.CONTAINS
    edges = [
        Edge("house", "kitchen0", c),
        Edge("house", "bathroom0", c),
        Edge("kitchen0", "bathroom0", Relation.ADJACENT),
        Edge("kitchen0", "fridge0", c),
        Edge("kitchen0", "counter_top0", c),
        Edge("bathroom0", "toilet0", c),
        Edge("fridge0", "counter_top0", Relation.NEAR),
        Edge("fridge0", "milk0", c),
        Edge("fridge0", "milk1", c),
        Edge("counter_top0", "cup0", c),
        Edge("bathroom0", "painting0", c),
    ]
    grid = OccupancyGrid(np.zeros((2, 2), dtype=bool), 0.02)
    return House(house_id, SceneGraph(nodes, edges), grid, source="test")


def test_exact_counts_without_smoothing() -> None:
    model = fit_link_model([_tiny_house()], smoothing=0.0, source="tiny")
    assert model.source == "tiny"
    assert model.room_count == {"2": 1.0}
    assert model.room_type == {"bathroom": 0.5, "kitchen": 0.5}
    assert model.room_adjacency == {"bathroom": {"kitchen": 1.0}, "kitchen": {"bathroom": 1.0}}
    assert model.furniture_count == {"bathroom": {"1": 1.0}, "kitchen": {"2": 1.0}}
    assert model.furniture_given_room == {"bathroom": {"toilet": 1.0}, "kitchen": {"counter_top": 0.5, "fridge": 0.5}}
    # the toilet holds nothing: no row rather than an invented one
    assert model.object_given_furniture == {"counter_top": {"cup": 1.0}, "fridge": {"milk": 1.0}}
    assert model.object_given_room["kitchen"] == pytest.approx({"cup": 1 / 3, "milk": 2 / 3})
    assert model.object_given_room["bathroom"] == {"painting": 1.0}
    assert model.direct_in_room == {"cup": 0.0, "milk": 0.0, "painting": 1.0}


def test_add_k_smoothing_over_the_observed_vocabulary() -> None:
    k = 0.5
    model = fit_link_model([_tiny_house()], smoothing=k)
    fridge = model.object_given_furniture["fridge"]
    assert set(fridge) == {"cup", "milk", "painting"}  # layer vocabulary, nothing never seen
    assert fridge["milk"] == pytest.approx((2 + k) / (2 + 3 * k))
    assert fridge["cup"] == pytest.approx(k / (2 + 3 * k))
    assert model.furniture_given_room["bathroom"]["fridge"] == pytest.approx(k / (1 + 3 * k))
    # counts and direct-in-room shares are never smoothed
    assert model.room_count == {"2": 1.0}
    assert model.direct_in_room["painting"] == 1.0
    model.validate()


def test_bad_fits_are_refused() -> None:
    with pytest.raises(StatisticsError):
        fit_link_model([])
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(StatisticsError):
            fit_link_model([_tiny_house()], smoothing=bad)


# -- the data set -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def houses(dataset_dir: Path) -> list[House]:
    return list(iter_houses(dataset_dir))


@pytest.fixture(scope="module")
def fitted(houses: list[House]) -> LinkModel:
    return fit_link_model(houses, source="test")


@pytest.fixture(scope="module")
def fitted_ml(houses: list[House]) -> LinkModel:
    return fit_link_model(houses, smoothing=0.0, source="test")


def _rows(model: LinkModel) -> list[dict[str, float]]:
    rows = [dict(model.room_count), dict(model.room_type)]
    for table in (
        model.room_adjacency,
        model.furniture_count,
        model.furniture_given_room,
        model.object_given_furniture,
        model.object_given_room,
    ):
        rows.extend(dict(r) for r in table.values())
    return rows


@pytest.mark.dataset
def test_every_distribution_sums_to_one(fitted: LinkModel, fitted_ml: LinkModel) -> None:
    for model in (fitted, fitted_ml):
        model.validate()
        for row in _rows(model):
            assert abs(sum(row.values()) - 1.0) < ROW_SUM_TOLERANCE
            assert all(p >= 0 for p in row.values())
        assert LinkModel.from_dict(model.to_dict()).to_dict() == model.to_dict()


@pytest.mark.dataset
def test_rooms(fitted: LinkModel) -> None:
    counts = {int(k): p for k, p in fitted.room_count.items() if p > 0}
    assert min(counts) >= 2 and max(counts) <= 6
    assert fitted.max_rooms() == 6
    # every house has a living room: 700 of 3166 rooms
    assert fitted.room_type["living_room"] == pytest.approx(700 / 3166, abs=1e-4)
    assert fitted.room_type.get("garage", 0.0) < UNSEEN_MAX
    assert "garage" not in fitted.room_adjacency
    assert len(fitted.room_types) == 8
    # a pantry opens mostly onto the kitchen
    pantry = fitted.room_adjacency["pantry"]
    assert max(pantry, key=pantry.get) == "kitchen"


@pytest.mark.dataset
def test_furniture_and_objects(fitted: LinkModel, fitted_ml: LinkModel) -> None:
    bathroom = fitted.furniture_given_room["bathroom"]
    assert "toilet" in sorted(bathroom, key=bathroom.get, reverse=True)[:2]
    assert fitted.object_given_furniture["fridge"]["milk"] > 0.3
    assert fitted.object_given_furniture["bed"]["milk"] < UNSEEN_MAX
    assert "milk" not in fitted_ml.object_given_furniture["bed"]
    kitchen = fitted.object_given_room["kitchen"]["milk"]
    assert all(kitchen > row.get("milk", 0.0) for room, row in fitted.object_given_room.items() if room != "kitchen")
    assert fitted.direct_in_room["painting"] == 1.0 and fitted.direct_in_room["milk"] == 0.0
    assert "chair" not in fitted.object_given_furniture  # chairs never hold objects here
    assert len(fitted.object_types) == 37 and len(fitted.furniture_types) == 20
    # smoothing only lifts unseen pairs a little
    for table in ("furniture_given_room", "object_given_furniture", "object_given_room"):
        smoothed, plain = getattr(fitted, table), getattr(fitted_ml, table)
        for given, row in smoothed.items():
            for outcome, p in row.items():
                if outcome not in plain[given]:
                    assert 0 < p < UNSEEN_MAX
                else:
                    assert p == pytest.approx(plain[given][outcome], abs=SEEN_SHIFT_MAX)


@pytest.mark.dataset
def test_fit_from_dir_and_save_cli(dataset_dir: Path, tmp_path: Path) -> None:
    folder = tmp_path / "two"
    folder.mkdir()
    for number in (0, 7):
        for suffix in ("json", "png"):
            name = f"house_{number:04d}.{suffix}"
            shutil.copyfile(dataset_dir / name, folder / name)
    from_dir = fit_link_model_from_dir(folder)
    assert "2 houses" in from_dir.source and f"{DEFAULT_PSEUDO_COUNT:g}" in from_dir.source
    direct = fit_link_model(list(iter_houses(folder)), source=from_dir.source)
    assert from_dir.to_dict() == direct.to_dict()
    out = tmp_path / "model.json"
    assert main(["--dataset", str(folder), "--out", str(out)]) == 0  # both houses are in the tuning split
    written = LinkModel.load(out).to_dict()
    assert written.pop("source") == ("fitted: data set tuning (houses 0..499), 2 houses, pseudo-count 0.01, room sets "
                                     f"{ROOM_SET_PSEUDO_HOUSES:g} pseudo-houses")
    assert written == {k: v for k, v in from_dir.to_dict().items() if k != "source"}
    # the test split of this folder is empty: refused with the split named
    assert main(["--dataset", str(folder), "--split", "test", "--out", str(out)]) == 2
    assert main(["--dataset", str(tmp_path / "missing"), "--out", str(out)]) == 2


def test_shipped_dataset_model_is_the_tuning_split_fit(dataset_dir: Path, houses: list[House]) -> None:
    # the JSON shipped in the package is what the regeneration script gives today (no stale copy) ...
    shipped = dataset_link_model()
    assert dataset_link_model_path().is_file()
    assert shipped.to_dict() == fit_split_link_model(dataset_dir, "tuning").to_dict()
    assert "tuning (houses 0..499), 500 houses" in shipped.source
    # ... and it saw no test house: its room-count table is the tuning houses' alone
    tuning = [h for h in houses if int(h.id[len("house"):]) < 500]
    assert len(tuning) == 500
    counts: dict[str, int] = {}
    for house in tuning:
        key = str(len(house.rooms()))
        counts[key] = counts.get(key, 0) + 1
    assert shipped.room_count == pytest.approx({k: v / 500 for k, v in counts.items()})


def test_room_sets_are_smoothed_toward_the_type_shares() -> None:
    """Dirichlet smoothing of ``room_sets``: none at 0; else every observed set keeps at least its
    count over N + a, and a set no house holds gets a b(C) / (N + a) > 0 (module doc)."""
    counts = {set_key(["kitchen", "bedroom"]): 3, set_key(["kitchen", "bathroom", "bedroom"]): 1}
    sizes = {"2": 3, "3": 1}
    types = {"kitchen": 4, "bedroom": 4, "bathroom": 1}
    plain = smoothed_room_sets(counts, sizes, types, 0.0)
    assert plain == {key: n / 4 for key, n in sorted(counts.items())}
    smoothed = smoothed_room_sets(counts, sizes, types, 2.0)
    assert abs(sum(smoothed.values()) - 1.0) < 1e-12
    for key, n in counts.items():
        assert smoothed[key] >= n / 6
    # Two kitchens: size 2 (3 of 4 houses), multinomial 1 * (4/9)^2, times a / (N + a) = 2 / 6.
    assert abs(smoothed[set_key(["kitchen", "kitchen"])] - 2 / 6 * 0.75 * (4 / 9) ** 2) < 1e-12
    assert set_key(["bathroom"]) not in smoothed  # no house holds one room: size 1 has no mass


def test_adjacent_given_types_counts_doorways_between_type_pairs() -> None:
    """Kitchen-dining doorway in one of two houses, the bedroom next to nothing: shares under the
    Jeffreys prior, (adjacent + 1/2) / (pairs + 1)."""
    def house(name: str, adjacent: bool) -> House:
        nodes = [Node("b", NodeClass.BUILDING, "building", (0.0, 0.0)),
                 Node("k", NodeClass.ROOM, "kitchen", (0.0, 0.0)), Node("d", NodeClass.ROOM, "dining_room", (5.0, 0.0)),
                 Node("r", NodeClass.ROOM, "bedroom", (0.0, 5.0)), Node("s", NodeClass.ROOM, "bathroom", (5.0, 5.0))]
        edges = [Edge("b", room, Relation.CONTAINS) for room in ("k", "d", "r", "s")]
        edges.append(Edge("r", "s", Relation.ADJACENT))  # every house needs one doorway for the distance tables
        if adjacent:
            edges.append(Edge("k", "d", Relation.ADJACENT))
        return House(name, SceneGraph(nodes, edges), None, source="test")

    shares = fit_link_model([house("a", True), house("c", False)]).completion.adjacent_given_types
    assert shares["kitchen"]["dining_room"] == pytest.approx(1.5 / 3) == shares["dining_room"]["kitchen"]
    assert shares["kitchen"]["bedroom"] == pytest.approx(0.5 / 3)
    assert "kitchen" not in shares["kitchen"]  # no house holds two kitchens
