"""The shipped per-floor completion tables (``building_completion_tables.json``) against the fitter
(``building_generator.fit_building_completion``) and the floor statistics, and their validation."""

from __future__ import annotations

import copy
import json
from collections import Counter
from importlib import resources

import pytest
from prophec_msgs_py.building_completion import (
    BUILDING_COMPLETION_RESOURCE,
    BuildingCompletionError,
    load_building_completion,
    parse_building_completion,
)
from prophec_msgs_py.building_tables import home_link_model, office_link_model
from prophec_msgs_py.completion_model import set_key
from prophec_msgs_py.link_model import LinkModel, LinkModelError
from prophec_msgs_py.scene_graph import NodeClass

from prophec_sim.world.building_generator import FLOOR_COMPLETION_GROUPS, fit_building_completion, generate_preset

#: Seeds re-fitted here (the shipped tables cover 0..199).
SEEDS = range(2)
#: Floors counted are whole numbers; a probability times the floor count is one up to rounding.
COUNT_TOLERANCE = 1e-6


def _shipped() -> dict:
    return json.loads(resources.files("prophec_msgs_py").joinpath(BUILDING_COMPLETION_RESOURCE).read_text(encoding="utf-8"))


def test_shipped_tables_count_what_the_fitter_counts_on_a_few_seeds() -> None:
    """Every room set and furniture set of seeds 0..1 is in the shipped tables at least as often
    (as a count: probability x floors) as the fitter finds it there: the seeds are a subset."""
    shipped = load_building_completion()
    assert shipped.seeds == "0..199"
    fresh = parse_building_completion(fit_building_completion(SEEDS))
    for kind, small in fresh.kinds.items():
        big = shipped.kinds[kind]
        assert big.presets == small.presets and big.floor_groups == small.floor_groups
        for name, group in small.groups.items():
            stored = big.groups[name]
            for key, p in group.tables.room_sets.items():
                assert stored.tables.room_sets.get(key, 0.0) * stored.floors >= p * group.floors - COUNT_TOLERANCE, (kind, name, key)
            for room, row in group.tables.furniture_sets.items():
                for key in row:
                    assert stored.tables.furniture_sets[room].get(key, 0.0) > 0, (kind, name, room, key)


def test_shipped_floor_counts_agree_with_the_floor_statistics() -> None:
    """The groups count exactly the floors of ``building_tables.json``'s measured floor counts."""
    data = json.loads(resources.files("prophec_msgs_py").joinpath("building_tables.json").read_text(encoding="utf-8"))
    shipped = load_building_completion()
    for kind in ("office", "home"):
        labels = data["floors"][kind]["floor_labels"]
        counted: Counter[str] = Counter()
        for floors, buildings in data["floors"][kind]["floor_counts"].items():
            for level in range(int(floors)):
                counted[FLOOR_COMPLETION_GROUPS[kind][labels[level]]] += buildings
        assert {name: group.floors for name, group in shipped.kinds[kind].groups.items()} == dict(counted)


def test_fitted_room_sets_are_the_floors_rooms() -> None:
    document = fit_building_completion(range(1))
    house = generate_preset("home", 0)
    graph = house.graph
    ground = next(f for f in graph.of_class(NodeClass.FLOOR) if f.label == "ground_floor")
    labels = [r.label for r in graph.of_class(NodeClass.ROOM) if graph.floor_of(r.id) == ground.id]
    assert document["kinds"]["home"]["groups"]["ground_floor"]["tables"]["room_sets"] == {set_key(labels): 1.0}


def test_building_link_models_carry_the_floor_tables() -> None:
    for model in (office_link_model(), home_link_model()):
        assert model.floor_completion is not None and set(model.floor_completion) <= set(model.floor_labels)
        again = LinkModel.from_dict(model.to_dict())
        assert again.floor_completion is not None
        assert {k: v.to_dict() for k, v in again.floor_completion.items()} == {
            k: v.to_dict() for k, v in model.floor_completion.items()}


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(format="x"), "format"),
    (lambda d: d["kinds"].update(castle={}), "kinds['castle']"),
    (lambda d: d["kinds"]["home"]["groups"]["ground_floor"].update(floors=0), "kinds['home'].groups['ground_floor'].floors"),
    (lambda d: d["kinds"]["home"]["floor_groups"].update(ground_floor="attic"), "kinds['home'].floor_groups['ground_floor']"),
    (lambda d: d["kinds"]["office"]["groups"]["office_floor"]["tables"]["room_sets"].update(x=0.5),
     "kinds['office'].groups['office_floor'].tables: room_sets: probabilities sum"),
    (lambda d: d["kinds"]["home"]["groups"]["upper_floors"]["tables"].pop("furniture_sets"),
     "kinds['home'].groups['upper_floors'].tables: completion: missing table 'furniture_sets'"),
])
def test_malformed_tables_are_rejected_naming_the_entry(change, message: str) -> None:
    data = copy.deepcopy(_shipped())
    change(data)
    with pytest.raises(BuildingCompletionError) as err:
        parse_building_completion(data)
    assert message in str(err.value)


def test_link_model_rejects_floor_tables_of_unknown_floors() -> None:
    data = home_link_model().to_dict()
    data["floor_completion"]["attic"] = data["floor_completion"]["ground_floor"]
    with pytest.raises(LinkModelError, match="floor_completion: 'attic'"):
        LinkModel.from_dict(data)
    data = home_link_model().to_dict()
    data["floor_completion"]["ground_floor"]["room_distance_m"] = [1.0]
    with pytest.raises(LinkModelError, match=r"floor_completion\['ground_floor'\]: room_distance_m"):
        LinkModel.from_dict(data)
