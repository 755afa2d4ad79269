"""The fitted completion model: what the unseen part of a house looks like, as the data set has it.

The ``LinkModel`` tables are per-piece marginals (a room count, then types drawn one by one), which
can imagine houses the data never holds: a second kitchen, two fridges in one kitchen. These tables
keep the joint structure instead, so the ``fitted`` hallucination (``prophec_planner.fitted_hallucination``)
draws whole sets:

- ``room_sets``: P(the multiset of room types of a house), smoothed toward the type shares
  (``statistics``); the unseen rooms are a draw from the sets that contain the known rooms, minus
  the known rooms.
- ``unseen_room_count``: per number of known rooms (keys decimal strings), P(number of rooms not
  yet known), counted over every (house, start room) pair, each house weighing 1: the start room and
  its neighbours are known, the rest is not. Why beside ``room_sets``: a large house contains a given set of known rooms
  more often, so conditioning the sets alone on "contains the known rooms" imagines too many rooms;
  the frontier says how many are left.
- ``furniture_sets``: per room type, P(the multiset of furniture types of one room), the empty set
  included: how many pieces and which types together, with their real multiplicities.
- ``furniture_distance_m``: per room type, quantiles of the distance (metres) from a room's position
  to its furniture: the room's extent as the furniture occupies it.
- ``room_distance_m``: quantiles of the distance (metres) between the positions of two adjacent rooms:
  how far behind a doorway the next room's position lies.
- ``adjacent_given_types`` (optional; empty: not fitted): per room type s and room type u, the share
  of (room of type s, another room of type u of the same house) pairs that share a doorway. Why: a
  room not yet known is not a neighbour of any explored room (entering a room shows its doorways),
  so a type that usually sits next to the explored room's type (a bathroom next to a bedroom) is
  less likely among the unseen rooms than the room sets alone say.

A multiset is written as its labels sorted and joined by ``SET_SEPARATOR`` (``""``: the empty set),
so the JSON stays a table of probabilities like the link model's. Quantile lists have
``QUANTILE_COUNT`` entries at evenly spaced levels 0..1 (sampled by linear interpolation).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: Joins the sorted labels of a multiset into one JSON key.
SET_SEPARATOR = "+"
#: Quantiles stored per distance distribution (levels 0, 1/(n-1), ..., 1).
QUANTILE_COUNT = 21
#: Tolerance on a probability row's sum (the link model's).
_ROW_SUM_TOLERANCE = 1e-6


class CompletionModelError(ValueError):
    """A completion table is malformed; the message names the table and entry."""


def set_key(labels: Iterable[str]) -> str:
    """The key of a multiset of labels (sorted, joined)."""
    return SET_SEPARATOR.join(sorted(labels))


def set_labels(key: str) -> tuple[str, ...]:
    """The labels of a multiset key (sorted; () for the empty set)."""
    return tuple(key.split(SET_SEPARATOR)) if key else ()


@dataclass(frozen=True)
class CompletionTables:
    """The fitted joint tables of the module doc (validated on construction)."""

    room_sets: Mapping[str, float]
    unseen_room_count: Mapping[str, Mapping[str, float]]
    furniture_sets: Mapping[str, Mapping[str, float]]
    furniture_distance_m: Mapping[str, Sequence[float]]
    room_distance_m: Sequence[float]
    adjacent_given_types: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_row("room_sets", self.room_sets)
        for known, row in self.unseen_room_count.items():
            if not known.isdigit() or not all(k.isdigit() for k in row):
                raise CompletionModelError(f"unseen_room_count[{known!r}]: keys must be whole numbers")
            _check_row(f"unseen_room_count[{known!r}]", row)
        for room, row in self.furniture_sets.items():
            _check_row(f"furniture_sets[{room!r}]", row)
        for room, quantiles in self.furniture_distance_m.items():
            _check_quantiles(f"furniture_distance_m[{room!r}]", quantiles)
        _check_quantiles("room_distance_m", self.room_distance_m)
        for room, row in self.adjacent_given_types.items():
            for other, p in row.items():
                if not isinstance(p, (int, float)) or isinstance(p, bool) or not 0.0 <= p <= 1.0:
                    raise CompletionModelError(f"adjacent_given_types[{room!r}][{other!r}]: {p!r} is not a share in [0, 1]")

    def to_dict(self) -> dict[str, Any]:
        return {
            "room_sets": dict(self.room_sets),
            "unseen_room_count": {k: dict(v) for k, v in self.unseen_room_count.items()},
            "furniture_sets": {k: dict(v) for k, v in self.furniture_sets.items()},
            "furniture_distance_m": {k: list(v) for k, v in self.furniture_distance_m.items()},
            "room_distance_m": list(self.room_distance_m),
            **({"adjacent_given_types": {k: dict(v) for k, v in self.adjacent_given_types.items()}}
               if self.adjacent_given_types else {}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CompletionTables:
        try:
            return cls(
                room_sets=dict(data["room_sets"]),
                unseen_room_count={k: dict(v) for k, v in data["unseen_room_count"].items()},
                furniture_sets={k: dict(v) for k, v in data["furniture_sets"].items()},
                furniture_distance_m={k: [float(q) for q in v] for k, v in data["furniture_distance_m"].items()},
                room_distance_m=[float(q) for q in data["room_distance_m"]],
                adjacent_given_types={k: dict(v) for k, v in data.get("adjacent_given_types", {}).items()},
            )
        except KeyError as err:
            raise CompletionModelError(f"completion: missing table {err.args[0]!r}") from None
        except (AttributeError, TypeError, ValueError) as err:
            if isinstance(err, CompletionModelError):
                raise
            raise CompletionModelError(f"completion: malformed table: {err}") from None


def quantiles(values: Sequence[float], count: int = QUANTILE_COUNT) -> list[float]:
    """``count`` evenly spaced quantiles of ``values`` (linear interpolation between order statistics)."""
    ordered = sorted(float(v) for v in values)
    if not ordered:
        raise CompletionModelError("quantiles of no values")
    out = []
    for i in range(count):
        position = (len(ordered) - 1) * i / (count - 1)
        low = math.floor(position)
        high = min(low + 1, len(ordered) - 1)
        out.append(ordered[low] + (ordered[high] - ordered[low]) * (position - low))
    return out


def _check_row(name: str, row: Mapping[str, float]) -> None:
    if not row:
        raise CompletionModelError(f"{name}: empty distribution")
    total = 0.0
    for key, p in row.items():
        if not isinstance(key, str):
            raise CompletionModelError(f"{name}: key {key!r} is not a string")
        if not isinstance(p, (int, float)) or isinstance(p, bool) or not math.isfinite(p) or p < 0:
            raise CompletionModelError(f"{name}[{key!r}]: {p!r} is not a non-negative finite number")
        total += p
    if abs(total - 1.0) > _ROW_SUM_TOLERANCE:
        raise CompletionModelError(f"{name}: probabilities sum to {total:.9f}, not 1")


def _check_quantiles(name: str, values: Sequence[float]) -> None:
    if len(values) != QUANTILE_COUNT:
        raise CompletionModelError(f"{name}: {len(values)} quantiles, expected {QUANTILE_COUNT}")
    previous = 0.0
    for i, q in enumerate(values):
        if not isinstance(q, (int, float)) or not math.isfinite(q) or q < previous:
            raise CompletionModelError(f"{name}[{i}]: {q!r} must be a finite distance >= the one before (>= 0)")
        previous = q
