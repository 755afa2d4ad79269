"""Fitted completion tables of generated buildings, per building kind and floor group.

Why: the ``fitted`` hallucination (``prophec_planner.fitted_floor_hallucination``) completes a
building floor by floor, and a floor of a generated building is not a data-set house: office floors
hold a corridor band and 12-40 rooms from the office tables, a home's upper floors only bedrooms,
bathrooms and closets. So each floor is completed from ``CompletionTables`` measured over that kind
of floor, the way ``statistics.fit_link_model`` measures houses (``statistics.fit_completion_tables``,
each floor counted as one house), over the generated buildings of seeds 0..199 (the seeds the floor
tables of ``building_tables.json`` were measured on; evaluation seeds start at 1000).

Floor groups: floors the generator draws by the same rules share one table. Every office floor is
drawn from the office tables (group ``office_floor``); a home's ground floor from the household
tables (``ground_floor``), its upper floors from the upper-floor rules (``upper_floors``).

Data: ``building_completion_tables.json`` beside this module, regenerated with
``building_benchmark --fit-completion 200``. Layout::

    {"format": "prophec-building-completion/1", "seeds": "0..199", "kinds": {KIND: {
        "presets": [...], "floor_groups": {FLOOR_LABEL: GROUP},
        "groups": {GROUP: {"floors": N, "tables": <CompletionTables.to_dict()>}}}}}

``floors``: how many floors the group's tables were counted over (a probability times it is a count).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

from prophec_msgs_py.completion_model import CompletionModelError, CompletionTables

#: Resource name of the tables inside this package.
BUILDING_COMPLETION_RESOURCE = "building_completion_tables.json"
#: Format tag the JSON must carry.
BUILDING_COMPLETION_FORMAT = "prophec-building-completion/1"
#: Building kinds the tables cover (``building_tables.link_model_for_graph``'s two models).
BUILDING_KINDS = ("office", "home")


class BuildingCompletionError(ValueError):
    """The building completion tables are malformed; the message names the kind, group and entry."""


@dataclass(frozen=True)
class FloorGroup:
    """One group's fitted tables and the number of floors they were counted over."""

    floors: int
    tables: CompletionTables


@dataclass(frozen=True)
class KindCompletion:
    """One building kind: which group completes each floor label, and the groups' tables."""

    presets: tuple[str, ...]
    floor_groups: Mapping[str, str]
    groups: Mapping[str, FloorGroup]

    def per_floor(self) -> dict[str, CompletionTables]:
        """Floor label -> its group's tables (what ``LinkModel.floor_completion`` carries)."""
        return {label: self.groups[group].tables for label, group in self.floor_groups.items()}


@dataclass(frozen=True)
class BuildingCompletion:
    """The parsed tables of every building kind."""

    seeds: str
    kinds: Mapping[str, KindCompletion]


def _object(where: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise BuildingCompletionError(f"{where}: expected an object, got {type(value).__name__}")
    return value


def _field(where: str, data: Mapping[str, Any], name: str) -> Any:
    try:
        return data[name]
    except KeyError:
        raise BuildingCompletionError(f"{where}: missing {name!r}") from None


def parse_building_completion(data: Any) -> BuildingCompletion:
    """Parse and check the tables; ``BuildingCompletionError`` names the first fault."""
    top = _object("building completion tables", data)
    if top.get("format") != BUILDING_COMPLETION_FORMAT:
        raise BuildingCompletionError(
            f"building completion tables format: {top.get('format')!r} is not {BUILDING_COMPLETION_FORMAT!r}")
    kinds_raw = _object("building completion tables kinds", _field("building completion tables", top, "kinds"))
    kinds: dict[str, KindCompletion] = {}
    for kind, entry_raw in kinds_raw.items():
        where = f"kinds[{kind!r}]"
        if kind not in BUILDING_KINDS:
            raise BuildingCompletionError(f"{where}: not one of {list(BUILDING_KINDS)}")
        entry = _object(where, entry_raw)
        groups_raw = _object(f"{where}.groups", _field(where, entry, "groups"))
        groups: dict[str, FloorGroup] = {}
        for name, group_raw in groups_raw.items():
            group = _object(f"{where}.groups[{name!r}]", group_raw)
            floors = _field(f"{where}.groups[{name!r}]", group, "floors")
            if not isinstance(floors, int) or isinstance(floors, bool) or floors < 1:
                raise BuildingCompletionError(f"{where}.groups[{name!r}].floors: {floors!r} must be a whole number >= 1")
            try:
                tables = CompletionTables.from_dict(_object(f"{where}.groups[{name!r}].tables",
                                                            _field(f"{where}.groups[{name!r}]", group, "tables")))
            except CompletionModelError as err:
                raise BuildingCompletionError(f"{where}.groups[{name!r}].tables: {err}") from None
            groups[name] = FloorGroup(floors, tables)
        floor_groups = {str(k): v for k, v in _object(f"{where}.floor_groups", _field(where, entry, "floor_groups")).items()}
        for label, group_name in floor_groups.items():
            if group_name not in groups:
                raise BuildingCompletionError(f"{where}.floor_groups[{label!r}]: {group_name!r} is not a group")
        presets = _field(where, entry, "presets")
        if not isinstance(presets, list) or not all(isinstance(p, str) for p in presets):
            raise BuildingCompletionError(f"{where}.presets: expected a list of preset names")
        kinds[kind] = KindCompletion(tuple(presets), floor_groups, groups)
    seeds = _field("building completion tables", top, "seeds")
    return BuildingCompletion(str(seeds), kinds)


@functools.cache
def load_building_completion() -> BuildingCompletion:
    """The embedded tables (parsed once per process)."""
    text = resources.files("prophec_msgs_py").joinpath(BUILDING_COMPLETION_RESOURCE).read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise BuildingCompletionError(f"{BUILDING_COMPLETION_RESOURCE} is not JSON: {err}") from None
    return parse_building_completion(data)
