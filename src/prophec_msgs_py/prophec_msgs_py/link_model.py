"""The household link model: how rooms, furniture and objects go together.

One type serves three users: the household generator samples houses from it, the planner's
hallucination completes partially observed graphs with it, and the domain-prior baseline scores
leaves with it. It is either fitted from a set of houses (``prophec_msgs_py.statistics``) or read from
the project's own generator tables (``household_tables.default_link_model()``, the embedded default).

All distributions are conditional probability tables stored as nested mappings
``{given: {outcome: probability}}``; every row sums to 1 (checked by ``validate``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from prophec_msgs_py.completion_model import CompletionModelError, CompletionTables

#: Tolerance when checking that a probability row sums to one.
ROW_SUM_TOLERANCE = 1e-6

#: Name of the embedded generator tables inside this package.
DEFAULT_TABLES_RESOURCE = "household_tables.json"

Table = Mapping[str, Mapping[str, float]]


class LinkModelError(ValueError):
    """A link model is malformed; the message names the table and row."""


@dataclass(frozen=True)
class LinkModel:
    """Conditional tables describing households.

    - ``room_count``: P(number of rooms in a house), keys are decimal strings ("5").
    - ``room_type``: P(room type) of a room, the share over all rooms of all houses.
    - ``room_adjacency``: P(neighbour room type | room type) for a doorway leaving a room.
    - ``furniture_count``: per room type, P(number of furniture pieces), keys decimal strings.
    - ``furniture_given_room``: P(furniture type | room type) for one furniture piece.
    - ``object_given_furniture``: P(object type | furniture type) for one object on that furniture.
    - ``object_given_room``: P(object type | room type) for one object anywhere in that room.
    - ``direct_in_room``: P(object lies directly in a room, not on furniture | object type).

    Optional, for multi-floor buildings of one kind (None in the paper's houses and in every model
    without floor tables; ``to_dict`` then writes no floor keys):

    - ``floor_labels``: the floor labels from the ground up (a floor node's label gives its level).
    - ``floor_count``: P(number of floors of a building), keys decimal strings.
    - ``floor_room_count``: per floor label, P(number of rooms on that floor), keys decimal strings.

    Optional, for the ``fitted`` hallucination (None in hand-written models; ``to_dict`` then omits it):

    - ``completion``: the joint tables of ``completion_model.CompletionTables`` (room-type sets,
      furniture sets per room type, distances), fitted with the rest by ``statistics.fit_link_model``.
    - ``floor_completion``: per floor label, the ``CompletionTables`` of one floor of a building (the
      generated buildings' tables, ``building_completion``); labels among ``floor_labels``.
    """

    room_count: Mapping[str, float]
    room_type: Mapping[str, float]
    room_adjacency: Table
    furniture_count: Table
    furniture_given_room: Table
    object_given_furniture: Table
    object_given_room: Table
    direct_in_room: Mapping[str, float]
    source: str = "unspecified"
    floor_labels: tuple[str, ...] | None = None
    floor_count: Mapping[str, float] | None = None
    floor_room_count: Table | None = None
    completion: CompletionTables | None = None
    floor_completion: Mapping[str, CompletionTables] | None = None

    # -- checks ----------------------------------------------------------------------------------

    def validate(self) -> LinkModel:
        """Raise ``LinkModelError`` unless every distribution is a proper probability row."""
        _check_row("room_count", self.room_count)
        _check_row("room_type", self.room_type)
        for key in self.room_count:
            if not key.isdigit():
                raise LinkModelError(f"room_count: key {key!r} is not a whole number")
        for name in (
            "room_adjacency",
            "furniture_count",
            "furniture_given_room",
            "object_given_furniture",
            "object_given_room",
        ):
            table: Table = getattr(self, name)
            for given, row in table.items():
                _check_row(f"{name}[{given!r}]", row)
        for obj, p in self.direct_in_room.items():
            if not (isinstance(p, (int, float)) and math.isfinite(p) and 0.0 <= p <= 1.0):
                raise LinkModelError(f"direct_in_room[{obj!r}]: {p!r} is not a probability")
        self._validate_floors()
        if self.floor_completion is not None:
            for label in self.floor_completion:
                if self.floor_labels is None or label not in self.floor_labels:
                    raise LinkModelError(f"floor_completion: {label!r} is not one of floor_labels")
        return self

    def _validate_floors(self) -> None:
        present = [self.floor_labels is not None, self.floor_count is not None, self.floor_room_count is not None]
        if not any(present):
            return
        if not all(present):
            raise LinkModelError("floor_labels, floor_count, floor_room_count: give all three or none")
        assert self.floor_labels is not None and self.floor_count is not None and self.floor_room_count is not None
        if not self.floor_labels or len(set(self.floor_labels)) != len(self.floor_labels):
            raise LinkModelError(f"floor_labels: {list(self.floor_labels)!r} must be distinct labels, at least one")
        _check_row("floor_count", self.floor_count)
        for key, p in self.floor_count.items():
            if not key.isdigit() or (p > 0 and not 1 <= int(key) <= len(self.floor_labels)):
                raise LinkModelError(f"floor_count: key {key!r} is not a floor count in 1..{len(self.floor_labels)}")
        for label, row in self.floor_room_count.items():
            if label not in self.floor_labels:
                raise LinkModelError(f"floor_room_count: {label!r} is not one of floor_labels")
            _check_row(f"floor_room_count[{label!r}]", row)
            for key in row:
                if not key.isdigit():
                    raise LinkModelError(f"floor_room_count[{label!r}]: key {key!r} is not a whole number")

    @property
    def has_floors(self) -> bool:
        """Whether the model knows floors (``floor_labels``, ``floor_count``, ``floor_room_count``)."""
        return self.floor_labels is not None

    # -- look-ups used by the planner ------------------------------------------------------------

    @property
    def room_types(self) -> tuple[str, ...]:
        return tuple(self.room_type)

    @property
    def furniture_types(self) -> tuple[str, ...]:
        return tuple(sorted({f for row in self.furniture_given_room.values() for f in row}))

    @property
    def object_types(self) -> tuple[str, ...]:
        return tuple(sorted({o for row in self.object_given_room.values() for o in row}))

    def max_rooms(self) -> int:
        return max(int(k) for k, p in self.room_count.items() if p > 0)

    # -- serialisation ---------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "prophec-link-model/1",
            "source": self.source,
            "room_count": dict(self.room_count),
            "room_type": dict(self.room_type),
            "room_adjacency": {k: dict(v) for k, v in self.room_adjacency.items()},
            "furniture_count": {k: dict(v) for k, v in self.furniture_count.items()},
            "furniture_given_room": {k: dict(v) for k, v in self.furniture_given_room.items()},
            "object_given_furniture": {k: dict(v) for k, v in self.object_given_furniture.items()},
            "object_given_room": {k: dict(v) for k, v in self.object_given_room.items()},
            "direct_in_room": dict(self.direct_in_room),
            **self._floors_dict(),
            **({"completion": self.completion.to_dict()} if self.completion is not None else {}),
            **({"floor_completion": {k: v.to_dict() for k, v in self.floor_completion.items()}}
               if self.floor_completion is not None else {}),
        }

    def _floors_dict(self) -> dict[str, Any]:
        if self.floor_labels is None or self.floor_count is None or self.floor_room_count is None:
            return {}
        return {
            "floor_labels": list(self.floor_labels),
            "floor_count": dict(self.floor_count),
            "floor_room_count": {k: dict(v) for k, v in self.floor_room_count.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LinkModel:
        if data.get("format") != "prophec-link-model/1":
            raise LinkModelError(f"format: {data.get('format')!r} is not 'prophec-link-model/1'")
        try:
            model = cls(
                room_count=dict(data["room_count"]),
                room_type=dict(data["room_type"]),
                room_adjacency={k: dict(v) for k, v in data["room_adjacency"].items()},
                furniture_count={k: dict(v) for k, v in data["furniture_count"].items()},
                furniture_given_room={k: dict(v) for k, v in data["furniture_given_room"].items()},
                object_given_furniture={k: dict(v) for k, v in data["object_given_furniture"].items()},
                object_given_room={k: dict(v) for k, v in data["object_given_room"].items()},
                direct_in_room=dict(data["direct_in_room"]),
                source=str(data.get("source", "unspecified")),
                floor_labels=tuple(data["floor_labels"]) if "floor_labels" in data else None,
                floor_count=dict(data["floor_count"]) if "floor_count" in data else None,
                floor_room_count=(
                    {k: dict(v) for k, v in data["floor_room_count"].items()} if "floor_room_count" in data else None
                ),
                completion=CompletionTables.from_dict(data["completion"]) if "completion" in data else None,
                floor_completion=_floor_completion(data["floor_completion"]) if "floor_completion" in data else None,
            )
        except KeyError as err:
            raise LinkModelError(f"missing table {err.args[0]!r}") from None
        except CompletionModelError as err:
            raise LinkModelError(str(err)) from None
        except (AttributeError, TypeError) as err:
            raise LinkModelError(f"malformed table: {err}") from None
        return model.validate()

    @classmethod
    def load(cls, path: str | Path) -> LinkModel:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as err:
            raise LinkModelError(f"cannot read link model {path}: {err.strerror}") from None
        except json.JSONDecodeError as err:
            raise LinkModelError(f"link model {path} is not JSON: {err}") from None
        return cls.from_dict(data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, sort_keys=True), encoding="utf-8")


def _check_row(name: str, row: Mapping[str, float]) -> None:
    if not row:
        raise LinkModelError(f"{name}: empty distribution")
    total = 0.0
    for key, p in row.items():
        if not isinstance(p, (int, float)) or isinstance(p, bool) or not math.isfinite(p) or p < 0:
            raise LinkModelError(f"{name}[{key!r}]: {p!r} is not a non-negative finite number")
        total += p
    if abs(total - 1.0) > ROW_SUM_TOLERANCE:
        raise LinkModelError(f"{name}: probabilities sum to {total:.9f}, not 1")


def load_resource_json(name: str) -> Any:
    """Read a JSON data file shipped inside this package."""
    return json.loads(resources.files("prophec_msgs_py").joinpath(name).read_text(encoding="utf-8"))


def _floor_completion(data: Mapping[str, Any]) -> dict[str, CompletionTables]:
    """``floor_completion`` from JSON; a fault names the floor label."""
    out = {}
    for label, tables in data.items():
        try:
            out[str(label)] = CompletionTables.from_dict(tables)
        except CompletionModelError as err:
            raise LinkModelError(f"floor_completion[{label!r}]: {err}") from None
    return out
