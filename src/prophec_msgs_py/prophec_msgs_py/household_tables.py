"""The project's own household association tables, and the default link model derived from them.

The tables are data (``household_tables.json`` beside this module, hand-written by the project; its
``notes``/``sources``/``units``/``sampling`` sections say what every number means). Two users read them:

- ``prophec_sim.world.generator`` samples houses from the raw tables (``load_household_tables()``);
- the planner's hallucination and domain prior use ``default_link_model()``, the ``LinkModel`` that
  describes *exactly what the generator samples*: the furniture and object shares are computed from
  the generator's sampling scheme (required furniture plus successive sampling without replacement,
  independent object draws), not restated by hand, so the two can never drift apart.

Both are loaded lazily (first call) through ``importlib.resources`` and cached per process.
"""

from __future__ import annotations

import functools
import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType
from typing import Any

import numpy as np

from prophec_msgs_py.link_model import ROW_SUM_TOLERANCE, LinkModel

LOG = logging.getLogger(__name__)

#: Resource name of the tables inside this package.
TABLES_RESOURCE = "household_tables.json"

#: Format tag the JSON must carry.
TABLES_FORMAT = "prophec-household-tables/1"

#: ``LinkModel.source`` of the default link model.
LINK_MODEL_SOURCE = "prophec household tables v1"

#: Largest number of optional furniture types per room type: the exact share computation walks all
#: subsets of them (2^n states), which stays trivial up to this size.
MAX_OPTIONAL_FURNITURE_TYPES = 16


class HouseholdTablesError(ValueError):
    """The household tables are malformed; the message names the table and entry."""


# -- table value types ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Distribution:
    """A categorical distribution over named outcomes, ready for fast sampling."""

    outcomes: tuple[str, ...]
    probabilities: np.ndarray

    def __post_init__(self) -> None:
        self.probabilities.setflags(write=False)
        cdf = np.cumsum(self.probabilities)
        cdf[-1] = 1.0  # guard against round-off: a uniform draw never falls beyond the last outcome
        cdf.setflags(write=False)
        object.__setattr__(self, "_cdf", cdf)

    def sample(self, rng: np.random.Generator) -> str:
        return self.outcomes[int(np.searchsorted(self._cdf, rng.random(), side="right"))]  # type: ignore[attr-defined]

    def sample_many(self, rng: np.random.Generator, size: int) -> list[str]:
        idx = np.searchsorted(self._cdf, rng.random(size), side="right")  # type: ignore[attr-defined]
        return [self.outcomes[i] for i in idx]

    def restricted(self, allowed: Sequence[bool]) -> Distribution | None:
        """The distribution conditioned on the outcomes flagged ``allowed`` (None if none has mass)."""
        p = np.where(np.asarray(allowed, dtype=bool), self.probabilities, 0.0)
        total = float(p.sum())
        if total <= 0.0:
            return None
        return Distribution(self.outcomes, p / total)

    def as_dict(self) -> dict[str, float]:
        return {o: float(p) for o, p in zip(self.outcomes, self.probabilities)}

    def probability(self, outcome: str) -> float:
        try:
            return float(self.probabilities[self.outcomes.index(outcome)])
        except ValueError:
            return 0.0


@dataclass(frozen=True, eq=False)
class CountDistribution:
    """A distribution over whole numbers (counts)."""

    values: np.ndarray  # int
    probabilities: np.ndarray

    def __post_init__(self) -> None:
        self.values.setflags(write=False)
        self.probabilities.setflags(write=False)
        cdf = np.cumsum(self.probabilities)
        cdf[-1] = 1.0
        cdf.setflags(write=False)
        object.__setattr__(self, "_cdf", cdf)

    def sample(self, rng: np.random.Generator) -> int:
        return int(self.values[int(np.searchsorted(self._cdf, rng.random(), side="right"))])  # type: ignore[attr-defined]

    @property
    def mean(self) -> float:
        return float(np.dot(self.values, self.probabilities))

    @property
    def max(self) -> int:
        return int(self.values[self.probabilities > 0].max())

    @property
    def min(self) -> int:
        return int(self.values[self.probabilities > 0].min())

    def truncated(self, max_value: int) -> CountDistribution:
        """Conditioned on ``value <= max_value``; raises when no mass is left."""
        keep = self.values <= max_value
        total = float(self.probabilities[keep].sum())
        if total <= 0.0:
            raise HouseholdTablesError(f"count distribution has no mass at or below {max_value}")
        return CountDistribution(self.values[keep].copy(), self.probabilities[keep] / total)

    def as_dict(self) -> dict[str, float]:
        return {str(int(v)): float(p) for v, p in zip(self.values, self.probabilities)}


@dataclass(frozen=True, eq=False)
class RoomFurniture:
    """What furniture a room type holds: always the required types, then distinct optional types."""

    required: tuple[str, ...]
    optional: tuple[str, ...]
    optional_weights: np.ndarray
    count: CountDistribution

    def sample(self, rng: np.random.Generator) -> list[str]:
        """Furniture types of one room: ``count`` pieces, no type twice."""
        k = self.count.sample(rng) - len(self.required)
        chosen = list(self.required)
        if k > 0:
            # Successive sampling without replacement == Gumbel-top-k on log weights (one vectorised draw).
            keys = np.log(self.optional_weights) + rng.gumbel(size=len(self.optional))
            order = np.argsort(-keys, kind="stable")[:k]
            chosen.extend(self.optional[i] for i in order)
        return chosen

    def expected_counts(self) -> dict[str, float]:
        """Expected number of pieces of each type in one room (exact, over the sampling scheme)."""
        expected = {f: 1.0 for f in self.required}
        n = len(self.optional)
        if n == 0:
            return expected
        w = self.optional_weights / self.optional_weights.sum()
        size = 1 << n
        popcount = np.array([bin(m).count("1") for m in range(size)])
        member = (np.arange(size)[:, None] >> np.arange(n)[None, :]) & 1  # [mask, type]
        subset_weight = member @ w
        prob = np.zeros(size)
        prob[0] = 1.0
        # prob[mask] = P(the first |mask| optional draws are exactly the types in mask).
        for depth in range(n):
            for mask in np.flatnonzero((popcount == depth) & (prob > 0)):
                remaining = 1.0 - subset_weight[mask]
                if remaining <= 0:
                    continue
                for j in range(n):
                    if not mask >> j & 1:
                        prob[mask | (1 << j)] += prob[mask] * w[j] / remaining
        for value, p_count in zip(self.count.values, self.count.probabilities):
            k = int(value) - len(self.required)
            if p_count <= 0 or k <= 0:
                continue
            inclusion = prob[popcount == k] @ member[popcount == k]
            for j, name in enumerate(self.optional):
                expected[name] = expected.get(name, 0.0) + float(p_count * inclusion[j])
        return expected


@dataclass(frozen=True, eq=False)
class ItemTable:
    """Objects of one holder (furniture type, or a room type for objects lying in it)."""

    count: CountDistribution
    objects: Distribution

    def sample(self, rng: np.random.Generator) -> list[str]:
        m = self.count.sample(rng)
        return self.objects.sample_many(rng, m) if m > 0 else []


@dataclass(frozen=True, eq=False)
class HouseholdTables:
    """The parsed, validated generator tables (see the JSON's ``sampling`` section)."""

    name: str
    room_types: tuple[str, ...]
    room_count: CountDistribution
    first_room_type: Distribution
    room_type_cap: Mapping[str, int]
    house_requires_any_of: frozenset[str]
    hub_weight: Mapping[str, float]
    room_adjacency: Mapping[str, Distribution]
    furniture: Mapping[str, RoomFurniture]
    objects_on_furniture: Mapping[str, ItemTable]
    objects_in_room: Mapping[str, ItemTable]
    measured_room_type: Mapping[str, float]
    measured_doorways: Mapping[str, Mapping[str, float]]
    measured_houses: int

    @property
    def furniture_types(self) -> tuple[str, ...]:
        return tuple(sorted({f for rf in self.furniture.values() for f in (*rf.required, *rf.optional)}))

    @property
    def object_types(self) -> tuple[str, ...]:
        names = {o for t in self.objects_on_furniture.values() for o in t.objects.outcomes}
        names |= {o for t in self.objects_in_room.values() for o in t.objects.outcomes}
        return tuple(sorted(names))

    @property
    def direct_object_types(self) -> frozenset[str]:
        return frozenset(o for t in self.objects_in_room.values() for o, p in t.objects.as_dict().items() if p > 0)


# -- parsing -------------------------------------------------------------------------------------


def _probability_row(where: str, row: Any) -> tuple[tuple[str, ...], np.ndarray]:
    if not isinstance(row, Mapping) or not row:
        raise HouseholdTablesError(f"{where}: expected a non-empty object of probabilities")
    names, values = [], []
    for key, p in row.items():
        if not isinstance(p, (int, float)) or isinstance(p, bool) or not math.isfinite(p) or p < 0:
            raise HouseholdTablesError(f"{where}[{key!r}]: {p!r} is not a non-negative finite number")
        names.append(str(key))
        values.append(float(p))
    total = sum(values)
    if abs(total - 1.0) > ROW_SUM_TOLERANCE:
        raise HouseholdTablesError(f"{where}: probabilities sum to {total:.9f}, not 1")
    return tuple(names), np.asarray(values) / total


def _distribution(where: str, row: Any) -> Distribution:
    names, p = _probability_row(where, row)
    return Distribution(names, p)


def _count(where: str, row: Any) -> CountDistribution:
    names, p = _probability_row(where, row)
    if not all(n.isdigit() for n in names):
        raise HouseholdTablesError(f"{where}: every key must be a whole number, got {list(names)}")
    values = np.array([int(n) for n in names])
    order = np.argsort(values, kind="stable")
    return CountDistribution(values[order], p[order])


def _section(data: Mapping[str, Any], name: str) -> Any:
    try:
        return data[name]
    except KeyError:
        raise HouseholdTablesError(f"missing table {name!r}") from None


def _per_room(where: str, table: Any, room_types: Sequence[str]) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise HouseholdTablesError(f"{where}: expected an object keyed by room type")
    missing = [r for r in room_types if r not in table]
    unknown = [r for r in table if r not in room_types]
    if missing or unknown:
        raise HouseholdTablesError(f"{where}: room types missing {missing}, unknown {unknown}")
    return table


def _item_table(where: str, entry: Any) -> ItemTable:
    if not isinstance(entry, Mapping):
        raise HouseholdTablesError(f"{where}: expected an object with 'count' and 'objects'")
    count = _count(f"{where}.count", _section(entry, "count"))
    return ItemTable(count, _distribution(f"{where}.objects", _section(entry, "objects")))


def parse_household_tables(data: Mapping[str, Any]) -> HouseholdTables:
    """Parse and check the tables; raises ``HouseholdTablesError`` naming the first fault."""
    if not isinstance(data, Mapping) or data.get("format") != TABLES_FORMAT:
        got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
        raise HouseholdTablesError(f"format: {got!r} is not {TABLES_FORMAT!r}")
    room_types = tuple(_section(data, "room_types"))
    if len(set(room_types)) != len(room_types) or not room_types:
        raise HouseholdTablesError(f"room_types: {list(room_types)} must be non-empty and unique")

    room_count = _count("room_count", _section(data, "room_count"))
    if room_count.min < 1:
        raise HouseholdTablesError("room_count: a house needs at least one room")
    first_room_type = _distribution("first_room_type", _section(data, "first_room_type"))
    if not set(first_room_type.outcomes) <= set(room_types):
        unknown = sorted(set(first_room_type.outcomes) - set(room_types))
        raise HouseholdTablesError(f"first_room_type: unknown room types {unknown}")

    caps_raw = _per_room("room_type_cap", _section(data, "room_type_cap"), room_types)
    caps: dict[str, int] = {}
    for room, cap in caps_raw.items():
        if not isinstance(cap, int) or isinstance(cap, bool) or cap < 0:
            raise HouseholdTablesError(f"room_type_cap[{room!r}]: {cap!r} is not a whole number >= 0")
        caps[room] = cap
    if sum(caps.values()) < room_count.max:
        raise HouseholdTablesError(
            f"room_type_cap: caps allow {sum(caps.values())} rooms, room_count needs {room_count.max}"
        )

    requires = frozenset(_section(data, "house_requires_any_of"))
    if not requires or not requires <= set(room_types):
        raise HouseholdTablesError(f"house_requires_any_of: {sorted(requires)} must be a non-empty set of room types")

    hub_raw = _per_room("hub_weight", _section(data, "hub_weight"), room_types)
    hub: dict[str, float] = {}
    for room, w in hub_raw.items():
        if not isinstance(w, (int, float)) or isinstance(w, bool) or not math.isfinite(w) or w <= 0:
            raise HouseholdTablesError(f"hub_weight[{room!r}]: {w!r} is not a positive finite number")
        hub[room] = float(w)

    adjacency_raw = _per_room("room_adjacency", _section(data, "room_adjacency"), room_types)
    adjacency: dict[str, Distribution] = {}
    for room, row in adjacency_raw.items():
        dist = _distribution(f"room_adjacency[{room!r}]", row)
        unknown = set(dist.outcomes) - set(room_types)
        if unknown:
            raise HouseholdTablesError(f"room_adjacency[{room!r}]: unknown room types {sorted(unknown)}")
        # Reorder onto room_types so restricted() masks can be built once per house.
        adjacency[room] = Distribution(room_types, np.array([dist.probability(r) for r in room_types]))

    furniture_raw = _per_room("furniture", _section(data, "furniture"), room_types)
    furniture: dict[str, RoomFurniture] = {}
    for room, entry in furniture_raw.items():
        where = f"furniture[{room!r}]"
        if not isinstance(entry, Mapping):
            raise HouseholdTablesError(f"{where}: expected an object")
        required = tuple(_section(entry, "required"))
        weights_raw = _section(entry, "optional_weights")
        if not isinstance(weights_raw, Mapping):
            raise HouseholdTablesError(f"{where}.optional_weights: expected an object")
        optional = tuple(weights_raw)
        weights = []
        for name, w in weights_raw.items():
            if not isinstance(w, (int, float)) or isinstance(w, bool) or not math.isfinite(w) or w <= 0:
                raise HouseholdTablesError(f"{where}.optional_weights[{name!r}]: {w!r} is not a positive finite number")
            weights.append(float(w))
        if len(set(required)) != len(required) or set(required) & set(optional):
            raise HouseholdTablesError(f"{where}: required {list(required)} repeat or overlap the optional types")
        if len(optional) > MAX_OPTIONAL_FURNITURE_TYPES:
            raise HouseholdTablesError(
                f"{where}: {len(optional)} optional types, at most {MAX_OPTIONAL_FURNITURE_TYPES}"
            )
        count = _count(f"{where}.count", _section(entry, "count"))
        if count.min < len(required) or count.max > len(required) + len(optional):
            raise HouseholdTablesError(
                f"{where}.count: counts {count.min}..{count.max} must lie in "
                f"{len(required)}..{len(required) + len(optional)} (required .. required + optional)"
            )
        furniture[room] = RoomFurniture(required, optional, np.asarray(weights), count)

    used_furniture = {f for rf in furniture.values() for f in (*rf.required, *rf.optional)}
    on_raw = _section(data, "objects_on_furniture")
    if not isinstance(on_raw, Mapping):
        raise HouseholdTablesError("objects_on_furniture: expected an object keyed by furniture type")
    missing = sorted(used_furniture - set(on_raw))
    unused = sorted(set(on_raw) - used_furniture)
    if missing or unused:
        raise HouseholdTablesError(f"objects_on_furniture: furniture types missing {missing}, in no room {unused}")
    on_furniture = {f: _item_table(f"objects_on_furniture[{f!r}]", e) for f, e in on_raw.items()}

    in_room_raw = _per_room("objects_in_room", _section(data, "objects_in_room"), room_types)
    in_room = {r: _item_table(f"objects_in_room[{r!r}]", e) for r, e in in_room_raw.items()}

    on_types = {o for t in on_furniture.values() for o, p in t.objects.as_dict().items() if p > 0}
    direct_types = {o for t in in_room.values() for o, p in t.objects.as_dict().items() if p > 0}
    both = sorted(on_types & direct_types)
    if both:
        # direct_in_room is then a single per-type share only given house-level room frequencies.
        raise HouseholdTablesError(f"objects found both on furniture and directly in rooms: {both}")
    if set(room_types) & used_furniture or (set(room_types) | used_furniture) & (on_types | direct_types):
        raise HouseholdTablesError("room, furniture and object type names must be distinct")

    # Optional for the generator (which measures it); required by build_link_model.
    measured_houses, measured_room_type, measured_doorways = (
        _measured(data["measured"], room_types) if "measured" in data else (0, {}, {})
    )

    return HouseholdTables(
        name=str(data.get("name", "")),
        room_types=room_types,
        room_count=room_count,
        first_room_type=first_room_type,
        room_type_cap=MappingProxyType(caps),
        house_requires_any_of=requires,
        hub_weight=MappingProxyType(hub),
        room_adjacency=MappingProxyType(adjacency),
        furniture=MappingProxyType(furniture),
        objects_on_furniture=MappingProxyType(on_furniture),
        objects_in_room=MappingProxyType(in_room),
        measured_room_type=MappingProxyType(measured_room_type),
        measured_doorways=MappingProxyType(measured_doorways),
        measured_houses=measured_houses,
    )


def _counts_row(where: str, row: Any, room_types: Sequence[str]) -> dict[str, float]:
    """Whole-number counts keyed by room type -> probabilities (every room type gets a key)."""
    if not isinstance(row, Mapping) or not row:
        raise HouseholdTablesError(f"{where}: expected a non-empty object of counts")
    unknown = sorted(set(row) - set(room_types))
    if unknown:
        raise HouseholdTablesError(f"{where}: unknown room types {unknown}")
    for key, n in row.items():
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise HouseholdTablesError(f"{where}[{key!r}]: {n!r} is not a whole number >= 0")
    total = sum(row.values())
    if total <= 0:
        raise HouseholdTablesError(f"{where}: all counts are zero")
    return {r: row.get(r, 0) / total for r in room_types if row.get(r, 0) > 0}


def _measured(section: Any, room_types: Sequence[str]) -> tuple[int, dict[str, float], dict[str, dict[str, float]]]:
    """The generator's own room statistics (counts over generated houses), as probabilities."""
    if not isinstance(section, Mapping):
        raise HouseholdTablesError("measured: expected an object")
    houses = section.get("houses")
    if not isinstance(houses, int) or isinstance(houses, bool) or houses < 1:
        raise HouseholdTablesError(f"measured.houses: {houses!r} is not a whole number >= 1")
    room_type = _counts_row("measured.room_type_counts", _section(section, "room_type_counts"), room_types)
    doorways_raw = _per_room("measured.doorway_counts", _section(section, "doorway_counts"), room_types)
    doorways = {r: _counts_row(f"measured.doorway_counts[{r!r}]", doorways_raw[r], room_types) for r in room_types}
    return houses, room_type, doorways


# -- link model ----------------------------------------------------------------------------------


def build_link_model(tables: HouseholdTables, source: str = LINK_MODEL_SOURCE) -> LinkModel:
    """The ``LinkModel`` describing exactly what the generator samples from ``tables``.

    ``furniture_given_room`` is each type's expected share of a room's pieces; ``object_given_room``
    each object type's expected share of all objects in a room (on its furniture or lying in it);
    both are exact. ``room_type`` (share of all rooms) and ``room_adjacency`` (type behind a doorway
    of a room of type T) are the generator's measured statistics: the type caps make them
    intractable in closed form.
    """
    if tables.measured_houses < 1:
        raise HouseholdTablesError(
            "measured: the tables carry no measured room statistics (run prophec_sim.world.generator_benchmark --measure)"
        )
    furniture_given_room: dict[str, dict[str, float]] = {}
    object_given_room: dict[str, dict[str, float]] = {}
    for room in tables.room_types:
        expected_furniture = tables.furniture[room].expected_counts()
        total_furniture = sum(expected_furniture.values())
        furniture_given_room[room] = {f: n / total_furniture for f, n in sorted(expected_furniture.items())}

        expected_objects: dict[str, float] = {}
        for f, n_f in expected_furniture.items():
            table = tables.objects_on_furniture[f]
            for o, p in table.objects.as_dict().items():
                expected_objects[o] = expected_objects.get(o, 0.0) + n_f * table.count.mean * p
        direct = tables.objects_in_room[room]
        for o, p in direct.objects.as_dict().items():
            expected_objects[o] = expected_objects.get(o, 0.0) + direct.count.mean * p
        total_objects = sum(expected_objects.values())
        if total_objects <= 0:
            raise HouseholdTablesError(f"room type {room!r} holds no objects in expectation")
        object_given_room[room] = {o: n / total_objects for o, n in sorted(expected_objects.items()) if n > 0}

    direct_types = tables.direct_object_types
    model = LinkModel(
        room_count=tables.room_count.as_dict(),
        room_type={r: tables.measured_room_type.get(r, 0.0) for r in tables.room_types},
        room_adjacency={r: dict(tables.measured_doorways[r]) for r in tables.room_types},
        furniture_count={r: tables.furniture[r].count.as_dict() for r in tables.room_types},
        furniture_given_room=furniture_given_room,
        object_given_furniture={f: t.objects.as_dict() for f, t in sorted(tables.objects_on_furniture.items())},
        object_given_room=object_given_room,
        direct_in_room={o: (1.0 if o in direct_types else 0.0) for o in tables.object_types},
        source=source,
    )
    return model.validate()


@functools.cache
def load_household_tables() -> HouseholdTables:
    """The embedded tables (parsed once per process)."""
    text = resources.files("prophec_msgs_py").joinpath(TABLES_RESOURCE).read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise HouseholdTablesError(f"{TABLES_RESOURCE} is not JSON: {err}") from None
    tables = parse_household_tables(data)
    LOG.debug(
        "loaded %s: %d room, %d furniture, %d object types",
        tables.name, len(tables.room_types), len(tables.furniture_types), len(tables.object_types),
    )
    return tables


@functools.cache
def default_link_model() -> LinkModel:
    """The planner's default link model: the generator's tables as conditional distributions."""
    return build_link_model(load_household_tables())
