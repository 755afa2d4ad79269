"""The building generator's tables: office wings (a complete household-format table set) and the
floor rules of multi-floor homes, and the office link model derived from them.

Why here and not beside the generator: the planner's domain prior and hallucination need the office
link model exactly as the household one (``household_tables.default_link_model``), and the planner
may not import ``prophec_sim``. The office section is parsed by ``parse_household_tables`` and turned
into a link model by ``build_link_model``: same format, same sampling, same exact shares, no second
parser. Data: ``building_tables.json`` beside this module (its ``notes`` say what each part means).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

from prophec_msgs_py.household_tables import (
    HouseholdTables,
    HouseholdTablesError,
    ItemTable,
    _item_table,
    build_link_model,
    parse_household_tables,
)
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph

#: Resource name of the tables inside this package.
BUILDING_TABLES_RESOURCE = "building_tables.json"

#: Format tag the JSON must carry.
BUILDING_TABLES_FORMAT = "prophec-building-tables/1"

#: ``LinkModel.source`` of the office link model.
OFFICE_LINK_MODEL_SOURCE = "prophec office tables v1"
#: ``LinkModel.source`` of the multi-floor home link model (the household tables plus home floors).
HOME_LINK_MODEL_SOURCE = "prophec household tables v1 + home floors"


@dataclass(frozen=True)
class FloorStatistics:
    """Measured floors of one building kind (the tables' ``floors`` section): floor labels from the
    ground up, P(floor count) and per floor label P(rooms on that floor), as link-model rows."""

    floor_labels: tuple[str, ...]
    floor_count: Mapping[str, float]
    floor_room_count: Mapping[str, Mapping[str, float]]


def _shares(name: str, counts: Any) -> dict[str, float]:
    if not isinstance(counts, Mapping) or not counts:
        raise HouseholdTablesError(f"building tables floors.{name}: expected an object of counts")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in counts.values()):
        raise HouseholdTablesError(f"building tables floors.{name}: counts must be whole numbers >= 0")
    total = sum(counts.values())
    if total <= 0:
        raise HouseholdTablesError(f"building tables floors.{name}: no building counted")
    return {str(k): n / total for k, n in counts.items()}


def parse_floor_statistics(data: Mapping[str, Any], kind: str) -> FloorStatistics:
    """One kind's floor statistics from the tables' ``floors`` section (``HouseholdTablesError`` names
    the fault)."""
    section = _section(_section(data, "floors"), kind)
    labels = tuple(_section(section, "floor_labels"))
    rooms = _section(section, "floor_room_counts")
    unknown = sorted(set(rooms) - set(labels))
    if unknown:
        raise HouseholdTablesError(f"building tables floors.{kind}.floor_room_counts: {unknown} not in floor_labels")
    return FloorStatistics(
        floor_labels=labels,
        floor_count=_shares(f"{kind}.floor_counts", _section(section, "floor_counts")),
        floor_room_count={label: _shares(f"{kind}.floor_room_counts[{label!r}]", row) for label, row in rooms.items()},
    )

#: Label of an office building's root node (what ``link_model_for_graph`` keys on).
OFFICE_BUILDING_LABEL = "office_building"


@dataclass(frozen=True)
class HomeFloorRules:
    """How a multi-floor home draws its floors from the household tables.

    ``upper_floor_room_types``: the only drawn room types above the ground floor;
    ``upper_floor_requires_any_of``: an upper floor holds at least one of these;
    ``structural_objects``: objects lying in the structural rooms (stair hall, hallway) per label.
    """

    upper_floor_room_types: frozenset[str]
    upper_floor_requires_any_of: frozenset[str]
    structural_objects: Mapping[str, ItemTable]


@dataclass(frozen=True)
class BuildingTables:
    """The parsed, validated building tables."""

    name: str
    office: HouseholdTables
    home: HomeFloorRules
    office_floors: FloorStatistics
    home_floors: FloorStatistics


def _section(data: Mapping[str, Any], name: str) -> Any:
    try:
        return data[name]
    except KeyError:
        raise HouseholdTablesError(f"building tables: missing section {name!r}") from None


def parse_building_tables(data: Mapping[str, Any], household: HouseholdTables) -> BuildingTables:
    """Parse and check the tables; raises ``HouseholdTablesError`` naming the first fault.

    ``household`` is needed to check that the home rules name household room types.
    """
    if not isinstance(data, Mapping) or data.get("format") != BUILDING_TABLES_FORMAT:
        got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
        raise HouseholdTablesError(f"building tables format: {got!r} is not {BUILDING_TABLES_FORMAT!r}")
    try:
        office = parse_household_tables(_section(data, "office"))
    except HouseholdTablesError as err:
        raise HouseholdTablesError(f"building tables office.{err}") from None
    home = _section(data, "home")
    if not isinstance(home, Mapping):
        raise HouseholdTablesError("building tables home: expected an object")
    upper = frozenset(_section(home, "upper_floor_room_types"))
    requires = frozenset(_section(home, "upper_floor_requires_any_of"))
    unknown = sorted((upper | requires) - set(household.room_types))
    if unknown or not requires or not requires <= upper:
        raise HouseholdTablesError(
            f"building tables home: upper-floor types {sorted(upper)} / requirement {sorted(requires)} must be "
            f"household room types with the requirement among them (unknown: {unknown})"
        )
    structural_raw = _section(home, "structural_objects")
    if not isinstance(structural_raw, Mapping):
        raise HouseholdTablesError("building tables home.structural_objects: expected an object keyed by room label")
    structural = {
        label: _item_table(f"building tables home.structural_objects[{label!r}]", entry)
        for label, entry in structural_raw.items()
    }
    return BuildingTables(str(data.get("name", "")), office, HomeFloorRules(upper, requires, structural),
                          parse_floor_statistics(data, "office"), parse_floor_statistics(data, "home"))


@functools.cache
def load_building_tables() -> BuildingTables:
    """The embedded building tables (parsed once per process)."""
    from prophec_msgs_py.household_tables import load_household_tables

    text = resources.files("prophec_msgs_py").joinpath(BUILDING_TABLES_RESOURCE).read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise HouseholdTablesError(f"{BUILDING_TABLES_RESOURCE} is not JSON: {err}") from None
    return parse_building_tables(data, load_household_tables())


@functools.cache
def office_link_model() -> LinkModel:
    """The link model of generated offices (what the planner should know when searching one)."""
    tables = load_building_tables()
    model = with_floors(build_link_model(tables.office, OFFICE_LINK_MODEL_SOURCE), tables.office_floors)
    return with_floor_completion(model, "office")


@functools.cache
def home_link_model() -> LinkModel:
    """The link model of generated multi-floor homes: the household one (each floor is drawn from
    the household tables) with the homes' measured floor statistics."""
    from prophec_msgs_py.household_tables import default_link_model

    model = replace(default_link_model(), source=HOME_LINK_MODEL_SOURCE)
    return with_floor_completion(with_floors(model, load_building_tables().home_floors), "home")


def with_floors(model: LinkModel, floors: FloorStatistics) -> LinkModel:
    """``model`` with the optional floor tables of one building kind (validated)."""
    return replace(model, floor_labels=floors.floor_labels, floor_count=dict(floors.floor_count),
                   floor_room_count={k: dict(v) for k, v in floors.floor_room_count.items()}).validate()


def with_floor_completion(model: LinkModel, kind: str) -> LinkModel:
    """``model`` with the fitted per-floor completion tables of building ``kind``
    (``building_completion``) for its floor labels (what ``fitted_floors`` completes floors with)."""
    from prophec_msgs_py.building_completion import load_building_completion

    completion = load_building_completion().kinds.get(kind)
    if completion is None or model.floor_labels is None:
        return model
    per_floor = {label: tables for label, tables in completion.per_floor().items() if label in model.floor_labels}
    return replace(model, floor_completion=per_floor or None).validate()


def link_model_for_graph(graph: SceneGraph) -> LinkModel | None:
    """The one rule for which link model a planner searches ``graph`` with: the office model when the
    graph's building node is labelled ``office_building``; the home model (household tables plus the
    homes' floor tables) for any other graph with floors; else None (the caller's default: the
    household tables, or the data-set model where the caller knows the house is from the data set).

    Keyed on the graph, not on generator metadata, because the planner node and bag verification only
    see the graph on the wire; a partially observed graph has its building node and its start floor
    from the start."""
    buildings = graph.of_class(NodeClass.BUILDING)
    if any(node.label == OFFICE_BUILDING_LABEL for node in buildings):
        return office_link_model()
    if graph.of_class(NodeClass.FLOOR):
        return home_link_model()
    return None
