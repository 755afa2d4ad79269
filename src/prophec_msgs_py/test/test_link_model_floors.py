"""The link model's optional floor tables: backwards compatible, validated, and the building kinds'
models carry them (``building_tables.office_link_model`` / ``home_link_model``), with their per-floor
completion tables."""

from __future__ import annotations

import dataclasses
import json
from importlib import resources

import pytest
from prophec_msgs_py.building_tables import home_link_model, load_building_tables, office_link_model
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel, LinkModelError

#: Keys of a link model without floor tables (such a model writes exactly these).
PRE_FLOOR_KEYS = {
    "format", "source", "room_count", "room_type", "room_adjacency", "furniture_count", "furniture_given_room",
    "object_given_furniture", "object_given_room", "direct_in_room",
}


def test_dataset_link_model_loads_and_writes_as_before() -> None:
    text = resources.files("prophec_msgs_py").joinpath("dataset_link_model.json").read_text(encoding="utf-8")
    data = json.loads(text)
    model = LinkModel.from_dict(data)
    assert not model.has_floors and model.floor_count is None and model.floor_room_count is None
    assert model.to_dict() == data
    assert set(default_link_model().to_dict()) == PRE_FLOOR_KEYS


@pytest.mark.parametrize("model", [office_link_model(), home_link_model()], ids=["office", "home"])
def test_building_models_round_trip_with_floors(model: LinkModel) -> None:
    assert model.has_floors
    data = model.to_dict()
    assert set(data) == PRE_FLOOR_KEYS | {"floor_labels", "floor_count", "floor_room_count", "floor_completion"}
    assert LinkModel.from_dict(json.loads(json.dumps(data))) == model


def test_home_model_is_the_household_model_plus_floors() -> None:
    home, household = home_link_model(), default_link_model()
    assert dataclasses.replace(home, floor_labels=None, floor_count=None, floor_room_count=None, floor_completion=None,
                               source=household.source) == household


def test_floor_tables_are_the_measured_shares() -> None:
    """P(F) and P(rooms | floor) are the tables' counted buildings, normalised (not hand-written)."""
    data = json.loads(resources.files("prophec_msgs_py").joinpath("building_tables.json").read_text(encoding="utf-8"))
    for kind, model in (("office", office_link_model()), ("home", home_link_model())):
        counted = data["floors"][kind]
        total = sum(counted["floor_counts"].values())
        assert total == counted["buildings"]
        assert model.floor_count == {k: n / total for k, n in counted["floor_counts"].items()}
        for label, row in counted["floor_room_counts"].items():
            assert model.floor_room_count is not None
            assert model.floor_room_count[label] == {k: n / sum(row.values()) for k, n in row.items()}
    assert load_building_tables().office_floors.floor_labels[0] == "ground_floor"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"floor_count": None}, "all three or none"),
        ({"floor_count": {"2": 0.5, "3": 0.4}}, "sum to"),
        ({"floor_count": {"9": 1.0}}, "floor count in 1..5"),
        ({"floor_count": {"two": 1.0}}, "floor count"),
        ({"floor_room_count": {"attic": {"3": 1.0}}}, "not one of floor_labels"),
        ({"floor_room_count": {"ground_floor": {"x": 1.0}}}, "not a whole number"),
        ({"floor_labels": ("ground_floor", "ground_floor")}, "distinct"),
    ],
)
def test_bad_floor_tables_are_refused_by_name(change: dict, message: str) -> None:
    with pytest.raises(LinkModelError, match=message):
        dataclasses.replace(office_link_model(), **change).validate()


def test_floor_tables_from_json_are_checked() -> None:
    data = office_link_model().to_dict()
    data["floor_room_count"] = {"ground_floor": {"12": -1.0, "25": 2.0}}
    with pytest.raises(LinkModelError, match="floor_room_count"):
        LinkModel.from_dict(data)
