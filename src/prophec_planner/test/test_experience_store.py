"""The experience store: crash safety (SIGKILLed writers), two writers on one file, the schema
gate, bad input, and the SQL against its plain counting twin (``experience.counting``)."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from prophec_planner.experience.counting import CountingStore
from prophec_planner.experience.sqlite_store import SCHEMA_VERSION, open_store
from prophec_planner.experience.store import (
    ROOM_ITSELF,
    ContainerCheck,
    ContextCount,
    ExperienceStore,
    ExperienceStoreError,
    RoomEntry,
    SchemaMismatch,
)

WRITER = Path(__file__).with_name("experience_writer.py")
#: Generous bound on a writer's start-up and work on a loaded machine; fires only when broken.
WRITER_DEADLINE_S = 120.0
KILL_ROUNDS = 20
CHECKS_PER_EPISODE = 3


def writer(store: Path, home: str, finished: int, then_open: bool = False) -> subprocess.Popen[str]:
    argv = [sys.executable, str(WRITER), "--store", str(store), "--home", home, "--finished", str(finished),
            "--checks", str(CHECKS_PER_EPISODE)]
    return subprocess.Popen(argv + (["--then-open"] if then_open else []), stdout=subprocess.PIPE, text=True)


def wait_for_line(process: subprocess.Popen[str], prefix: str) -> str:
    assert process.stdout is not None
    for line in process.stdout:
        if line.startswith(prefix):
            return line
    raise AssertionError(f"writer exited ({process.wait(WRITER_DEADLINE_S)}) before printing {prefix!r}")


def test_a_killed_writer_loses_only_the_episode_in_progress(tmp_path: Path) -> None:
    path = tmp_path / "experience.sqlite"
    finished_per_round = 2
    for round_index in range(KILL_ROUNDS):
        process = writer(path, f"home{round_index}", finished_per_round, then_open=True)
        try:
            wait_for_line(process, "open ")
        finally:
            process.send_signal(signal.SIGKILL)
            process.wait(WRITER_DEADLINE_S)
            if process.stdout is not None:
                process.stdout.close()
        assert process.returncode == -signal.SIGKILL
        with open_store(path) as store:
            finished = (round_index + 1) * finished_per_round
            info = store.info()
            assert info.finished_episodes == finished
            assert info.episodes == finished + round_index + 1  # every killed episode's row stays, uncounted
            expected = finished * CHECKS_PER_EPISODE
            assert store.context_counts("cup") == {("kitchen", "table"): ContextCount(expected, expected)}
            assert store.furniture_counts() == {("kitchen", "table"): expected}
            assert store.room_counts() == {"kitchen": finished}
        assert sqlite3.connect(path).execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_two_writers_on_one_file_lose_no_count(tmp_path: Path) -> None:
    path = tmp_path / "fleet.sqlite"
    open_store(path).close()  # the schema exists before both start: they race on records, not creation
    episodes = 25
    processes = [writer(path, home, episodes) for home in ("robot_a", "robot_b")]
    for process in processes:
        out, _ = process.communicate(timeout=WRITER_DEADLINE_S)
        assert process.returncode == 0, out
        assert out.count("finished ") == episodes
    with open_store(path, read_only=True) as store:
        total = 2 * episodes * CHECKS_PER_EPISODE
        assert store.context_counts("cup") == {("kitchen", "table"): ContextCount(total, total)}
        assert store.info().finished_episodes == 2 * episodes
        assert set(store.info().homes) == {"robot_a", "robot_b"}


def test_two_writers_creating_one_file_both_succeed(tmp_path: Path) -> None:
    path = tmp_path / "new.sqlite"
    processes = [writer(path, home, 3) for home in ("a", "b")]
    for process in processes:
        process.communicate(timeout=WRITER_DEADLINE_S)
        assert process.returncode == 0
    with open_store(path) as store:
        assert store.info().finished_episodes == 6


def test_another_schema_version_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    open_store(path).close()
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(SchemaMismatch, match=f"schema version {SCHEMA_VERSION + 1}.*reads version {SCHEMA_VERSION}"):
        open_store(path)


def test_bad_files_and_modes_are_clear_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is no database" * 100)
    with pytest.raises(ExperienceStoreError, match="junk.sqlite"):
        open_store(junk)
    with pytest.raises(ExperienceStoreError, match="no such file"):
        open_store(tmp_path / "missing.sqlite", read_only=True)
    with pytest.raises(ExperienceStoreError, match="does not exist"):
        open_store(tmp_path / "nowhere" / "x.sqlite")
    path = tmp_path / "s.sqlite"
    with open_store(path) as store:
        with pytest.raises(ExperienceStoreError, match="already open for writing"):
            open_store(path)
        seq = store.begin_episode("e", "h", "cup", 0.0)
        store.finish_episode(seq, "found", 1.0)
        with pytest.raises(ExperienceStoreError, match="is finished"):
            store.record_check(seq, ContainerCheck("t", "kitchen", "table", (), 1.0))
        with pytest.raises(ExperienceStoreError, match="no episode 99"):
            store.finish_episode(99, "found", 1.0)
    with open_store(path, read_only=True) as reader:
        with pytest.raises(ExperienceStoreError, match="read-only"):
            reader.begin_episode("e2", "h", "cup", 0.0)
        assert reader.info().finished_episodes == 1


@pytest.mark.parametrize(
    ("build", "words"),
    [
        (lambda: ContainerCheck("", "kitchen", "table", (), 0.0), "container_id"),
        (lambda: ContainerCheck("t", "kitchen", "table", (), float("nan")), "time_s"),
        (lambda: ContainerCheck("t", "kitchen", "table", (("cup",),), 0.0), "pair"),  # type: ignore[arg-type]
        (lambda: ContainerCheck("t", "kitchen", "table", [("cup", "c")], 0.0), "tuple"),  # type: ignore[arg-type]
        (lambda: RoomEntry("r", "kitchen", ("table", ""), 0.0), "furniture class"),
    ],
)
def test_malformed_records_are_refused_naming_the_field(build, words: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ExperienceStoreError, match=words):
        build()


def _random_stream(rng: np.random.Generator, stores: list[ExperienceStore]) -> None:
    """The same random episodes into every store (some left unfinished; instances move around)."""
    rooms = ["kitchen", "bedroom", "bathroom"]
    furniture = ["table", "shelf", "bed", ROOM_ITSELF]
    objects = ["cup", "book", "towel"]
    for episode in range(40):
        home = f"home{rng.integers(3)}"
        seqs = [s.begin_episode(f"e{episode}", home, "cup", float(episode)) for s in stores]
        for _ in range(int(rng.integers(1, 6))):
            room = rooms[int(rng.integers(len(rooms)))]
            if rng.random() < 0.4:
                entry = RoomEntry(f"{home}-{room}", room,
                                  tuple(furniture[int(i)] for i in rng.integers(0, 3, size=int(rng.integers(0, 4)))),
                                  float(episode))
                for s, seq in zip(stores, seqs):
                    s.record_room(seq, entry)
            kind = furniture[int(rng.integers(len(furniture)))]
            container = f"{home}-{room}-{kind or 'floor'}{int(rng.integers(2))}"
            seen = tuple((o, f"{home}-{o}{int(rng.integers(2))}") for o in objects if rng.random() < 0.3)
            check = ContainerCheck(container, room, kind, seen, float(episode))
            for s, seq in zip(stores, seqs):
                s.record_check(seq, check)
        if rng.random() < 0.85:
            for s, seq in zip(stores, seqs):
                s.finish_episode(seq, "found", float(episode) + 0.5)


@pytest.mark.parametrize("seed", range(5))
def test_the_sql_answers_as_the_counting_twin(seed: int, tmp_path: Path) -> None:
    twin = CountingStore()
    with open_store(tmp_path / "s.sqlite") as disk:
        memory = open_store(None)
        _random_stream(np.random.default_rng(seed), [twin, disk, memory])
        for store in (disk, memory):
            for cls in ("cup", "book", "towel", "sock"):
                assert dict(store.context_counts(cls)) == dict(twin.context_counts(cls))
            assert dict(store.furniture_counts()) == dict(twin.furniture_counts())
            assert dict(store.room_counts()) == dict(twin.room_counts())
            for home in ("home0", "home1", "home2", "home9"):
                for cls in (None, "cup", "book"):
                    assert list(store.last_sightings(home, cls)) == list(twin.last_sightings(home, cls))
                assert store.episodes_in_home_since(home, 10) == twin.episodes_in_home_since(home, 10)
            info, twin_info = store.info(), twin.info()
            assert (info.episodes, info.finished_episodes, info.checks, info.rooms, info.sightings, info.homes) == (
                twin_info.episodes, twin_info.finished_episodes, twin_info.checks, twin_info.rooms,
                twin_info.sightings, twin_info.homes)
        memory.close()


def test_memory_follows_the_instance_and_forgets_a_missing_one() -> None:
    store = open_store(None)
    first = store.begin_episode("e1", "h", "cup", 0.0)
    store.record_check(first, ContainerCheck("table1", "kitchen", "table", (("cup", "cup0"),), 10.0))
    assert store.last_sightings("h", "cup") == []  # unfinished episodes do not count
    store.finish_episode(first, "found", 11.0)
    (seen,) = store.last_sightings("h", "cup")
    assert (seen.container_id, seen.time_s, seen.episode_seq, seen.present) == ("table1", 10.0, first, True)
    second = store.begin_episode("e2", "h", "cup", 20.0)
    store.record_check(second, ContainerCheck("shelf2", "kitchen", "shelf", (("cup", "cup0"),), 25.0))
    store.finish_episode(second, "found", 26.0)
    (moved,) = store.last_sightings("h", "cup")
    assert (moved.container_id, moved.present) == ("shelf2", True)
    third = store.begin_episode("e3", "h", "book", 30.0)
    store.record_check(third, ContainerCheck("shelf2", "kitchen", "shelf", (), 31.0))
    store.finish_episode(third, "exhausted", 32.0)
    (gone,) = store.last_sightings("h", "cup")
    assert (gone.container_id, gone.present) == ("shelf2", False)
    assert store.episodes_in_home_since("h", first) == 2
    assert store.last_sightings("other", "cup") == []


def test_reset_empties_the_store_and_changes_the_revision(tmp_path: Path) -> None:
    with open_store(tmp_path / "r.sqlite") as store:
        seq = store.begin_episode("e", "h", "cup", 0.0)
        store.record_check(seq, ContainerCheck("t", "kitchen", "table", (("cup", "c"),), 0.0))
        before = store.revision()
        store.finish_episode(seq, "found", 1.0)
        finished = store.revision()
        assert finished != before
        store.reset()
        assert store.revision() not in (before, finished)
        assert store.info().episodes == 0 and store.context_counts("cup") == {}
