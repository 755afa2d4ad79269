"""The slow, readable twin of the SQLite store: the same answers by counting Python lists.

``CountingStore`` implements ``store.ExperienceStore`` with plain loops over the records it was
given; tests feed the same record stream to it and to ``sqlite_store`` and compare every answer.
It keeps nothing on disk (no crash safety, no sharing): it is a reference, not a product store.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from prophec_planner.experience.store import (
    ContainerCheck,
    ContextCount,
    ExperienceStoreError,
    RoomEntry,
    Sighting,
    StoreInfo,
)

__all__ = ["CountingStore"]


@dataclass
class _Episode:
    seq: int
    home_id: str
    finished: bool = False
    checks: list[ContainerCheck] = field(default_factory=list)
    rooms: list[RoomEntry] = field(default_factory=list)


class CountingStore:
    """``ExperienceStore`` by counting (module docstring)."""

    read_only = False

    def __init__(self) -> None:
        self._episodes: list[_Episode] = []
        self._generation = 0

    def _open(self, episode_seq: int) -> _Episode:
        for episode in self._episodes:
            if episode.seq == episode_seq:
                if episode.finished:
                    raise ExperienceStoreError(f"episode {episode_seq} is finished")
                return episode
        raise ExperienceStoreError(f"no episode {episode_seq}")

    def begin_episode(self, episode_id: str, home_id: str, target: str, time_s: float) -> int:
        seq = len(self._episodes) + 1
        self._episodes.append(_Episode(seq, home_id))
        return seq

    def record_check(self, episode_seq: int, check: ContainerCheck) -> None:
        self._open(episode_seq).checks.append(check)

    def record_room(self, episode_seq: int, entry: RoomEntry) -> None:
        self._open(episode_seq).rooms.append(entry)

    def finish_episode(self, episode_seq: int, outcome: str, time_s: float) -> None:
        self._open(episode_seq).finished = True

    def _finished(self) -> list[_Episode]:
        return [e for e in self._episodes if e.finished]

    def context_counts(self, object_class: str) -> Mapping[tuple[str, str], ContextCount]:
        hits: dict[tuple[str, str], int] = {}
        checks: dict[tuple[str, str], int] = {}
        for episode in self._finished():
            for check in episode.checks:
                context = (check.room_class, check.furniture_class)
                checks[context] = checks.get(context, 0) + 1
                seen = any(cls == object_class for cls, _ in check.objects)
                hits[context] = hits.get(context, 0) + (1 if seen else 0)
        return {c: ContextCount(hits[c], checks[c]) for c in checks}

    def furniture_counts(self) -> Mapping[tuple[str, str], int]:
        out: dict[tuple[str, str], int] = {}
        for episode in self._finished():
            for entry in episode.rooms:
                for furniture in entry.furniture_classes:
                    key = (entry.room_class, furniture)
                    out[key] = out.get(key, 0) + 1
        return out

    def room_counts(self) -> Mapping[str, int]:
        out: dict[str, int] = {}
        for episode in self._finished():
            for entry in episode.rooms:
                out[entry.room_class] = out.get(entry.room_class, 0) + 1
        return out

    def last_sightings(self, home_id: str, object_class: str | None = None) -> Sequence[Sighting]:
        # Walk the home's checks in order; an instance's record is replaced whenever it is seen, and
        # marked absent when its container is checked later without it.
        latest: dict[str, Sighting] = {}
        for episode in self._finished():
            if episode.home_id != home_id:
                continue
            for check in episode.checks:
                seen = {instance for _, instance in check.objects}
                for instance, sighting in list(latest.items()):
                    if sighting.container_id == check.container_id and instance not in seen:
                        latest[instance] = Sighting(instance, sighting.object_class, sighting.container_id,
                                                    sighting.time_s, sighting.episode_seq, False)
                for cls, instance in check.objects:
                    if object_class is None or cls == object_class:
                        latest[instance] = Sighting(instance, cls, check.container_id, check.time_s, episode.seq, True)
        return [latest[i] for i in sorted(latest)]

    def episodes_in_home_since(self, home_id: str, episode_seq: int) -> int:
        return sum(1 for e in self._finished() if e.home_id == home_id and e.seq > episode_seq)

    def revision(self) -> int:
        return self._generation * 1_000_000 + len(self._finished())

    def info(self) -> StoreInfo:
        episodes = self._episodes
        return StoreInfo(
            ":counting:", 0, len(episodes), len(self._finished()), sum(len(e.checks) for e in episodes),
            sum(len(e.rooms) for e in episodes), sum(len(c.objects) for e in episodes for c in e.checks),
            tuple(sorted({e.home_id for e in episodes})),
        )

    def close(self) -> None:
        pass
