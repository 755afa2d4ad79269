"""What an experience store records and answers: the interface every store implements.

A robot's experience, one episode at a time (``begin_episode`` ... ``finish_episode``):

- each **checked container** (``ContainerCheck``): the home, the container's id, its room class and
  furniture class (``ROOM_ITSELF`` for the objects lying directly in a room), the object classes and
  instance ids seen there, and the time;
- each **entered room** (``RoomEntry``): its class and the furniture classes present.

It answers, counting **finished episodes only** (so a killed writer loses at most the episode in
progress, and an episode's prior stays fixed while it runs):

- ``context_counts(object_class)``: per (room class, furniture class), how many checks saw at least
  one instance of the class (``hits``) out of how many checks (``checks``);
- ``furniture_counts()`` / ``room_counts()``: furniture pieces of a class in entered rooms of a class,
  and entered rooms per class;
- ``last_sightings(home_id, object_class)``: for one home, where each object instance was last seen
  (leaf id, time, episode), or that its last container was checked again without it;
- ``episodes_in_home_since(home_id, episode_seq)``: finished episodes in the home after one.

Why a Protocol: a fleet shares one store by pointing every planner at one SQLite file (WAL mode
lets readers run beside one writer at a time; each process's writes are short transactions that wait
on ``busy_timeout``), and a networked store can implement the same calls.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = [
    "ROOM_ITSELF",
    "ContainerCheck",
    "ContextCount",
    "ExperienceStore",
    "ExperienceStoreError",
    "RoomEntry",
    "SchemaMismatch",
    "Sighting",
    "StoreInfo",
]

#: The furniture class of a room's own contents (objects lying directly in the room).
ROOM_ITSELF = ""


class ExperienceStoreError(ValueError):
    """A store cannot be opened, read or written; the message names the path and what was wrong."""


class SchemaMismatch(ExperienceStoreError):
    """The file was written with another schema version than this code reads."""


def _check_label(value: object, what: str, allow_empty: bool = False) -> str:
    if not isinstance(value, str) or (not value and not allow_empty):
        raise ExperienceStoreError(f"{what}: {value!r} must be a {'string' if allow_empty else 'non-empty string'}")
    return value


def _check_time(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or value in (
        float("inf"), float("-inf")
    ):
        raise ExperienceStoreError(f"{what}: {value!r} must be a finite number of seconds")
    return float(value)


@dataclass(frozen=True)
class ContainerCheck:
    """One checked container and what was seen there. ``objects``: (object class, instance id) pairs."""

    container_id: str
    room_class: str
    furniture_class: str
    objects: tuple[tuple[str, str], ...]
    time_s: float

    def __post_init__(self) -> None:
        _check_label(self.container_id, "container_id")
        _check_label(self.room_class, "room_class")
        _check_label(self.furniture_class, "furniture_class", allow_empty=True)
        _check_time(self.time_s, "time_s")
        if not isinstance(self.objects, tuple):
            raise ExperienceStoreError(f"objects: {self.objects!r} must be a tuple of (class, instance id) pairs")
        for pair in self.objects:
            if not (isinstance(pair, tuple) and len(pair) == 2):
                raise ExperienceStoreError(f"objects: {pair!r} is not a (class, instance id) pair")
            _check_label(pair[0], "object class")
            _check_label(pair[1], "object instance id")


@dataclass(frozen=True)
class RoomEntry:
    """One entered room: its class and the furniture classes in it (one entry per piece)."""

    room_id: str
    room_class: str
    furniture_classes: tuple[str, ...]
    time_s: float

    def __post_init__(self) -> None:
        _check_label(self.room_id, "room_id")
        _check_label(self.room_class, "room_class")
        _check_time(self.time_s, "time_s")
        if not isinstance(self.furniture_classes, tuple):
            raise ExperienceStoreError(f"furniture_classes: {self.furniture_classes!r} must be a tuple")
        for label in self.furniture_classes:
            _check_label(label, "furniture class")


@dataclass(frozen=True)
class ContextCount:
    """Checks of one (room class, furniture class) context, and how many saw the object class."""

    hits: int
    checks: int


@dataclass(frozen=True)
class Sighting:
    """Where an instance was last seen in a home. ``present`` False: its last container was checked
    again (in a later finished episode) and the instance was not there."""

    instance_id: str
    object_class: str
    container_id: str
    time_s: float
    episode_seq: int
    present: bool


@dataclass(frozen=True)
class StoreInfo:
    """What a store holds (``prophec_experience info``)."""

    path: str
    schema_version: int
    episodes: int
    finished_episodes: int
    checks: int
    rooms: int
    sightings: int
    homes: tuple[str, ...]


@runtime_checkable
class ExperienceStore(Protocol):
    """The calls a planner, the nodes and the evaluation use (see the module docstring)."""

    read_only: bool

    def begin_episode(self, episode_id: str, home_id: str, target: str, time_s: float) -> int:
        """Open an episode; returns its sequence number (monotone in the store)."""
        ...

    def record_check(self, episode_seq: int, check: ContainerCheck) -> None:
        """Record one checked container of an open episode (committed at once)."""
        ...

    def record_room(self, episode_seq: int, entry: RoomEntry) -> None:
        """Record one entered room of an open episode (committed at once)."""
        ...

    def finish_episode(self, episode_seq: int, outcome: str, time_s: float) -> None:
        """Close an episode: its records count in every answer after this call."""
        ...

    def context_counts(self, object_class: str) -> Mapping[tuple[str, str], ContextCount]:
        """Per (room class, furniture class) checked in finished episodes: hits of the class, checks."""
        ...

    def furniture_counts(self) -> Mapping[tuple[str, str], int]:
        """Per (room class, furniture class): pieces seen in entered rooms of finished episodes."""
        ...

    def room_counts(self) -> Mapping[str, int]:
        """Per room class: rooms entered in finished episodes."""
        ...

    def last_sightings(self, home_id: str, object_class: str | None = None) -> Sequence[Sighting]:
        """The latest record of each instance in the home (finished episodes), by instance id."""
        ...

    def episodes_in_home_since(self, home_id: str, episode_seq: int) -> int:
        """Finished episodes in the home with a sequence number above ``episode_seq``."""
        ...

    def revision(self) -> int:
        """A number that changes whenever the counted contents change (finished episodes, reset)."""
        ...

    def info(self) -> StoreInfo:
        ...

    def close(self) -> None:
        ...
