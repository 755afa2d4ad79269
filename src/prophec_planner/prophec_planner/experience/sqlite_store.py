"""The experience store in one SQLite file (standard library ``sqlite3``), or in memory.

API: ``open_store(path, read_only=False)`` returns a ``SqliteExperienceStore`` (``path`` ``":memory:"``
or ``None``: an empty store in memory, the same SQL); it implements ``store.ExperienceStore``.

Safety against a killed process: WAL journal mode, and every record call is one short transaction
(``BEGIN IMMEDIATE`` ... ``COMMIT``), so a SIGKILL leaves the file as of the last committed record; the
counting queries read finished episodes only, so a killed episode's records never count (its rows
stay, visible to ``export``). ``synchronous=NORMAL`` in WAL mode survives a killed process (not a power
cut, which may lose the last transactions but never corrupts the file).

Sharing: one writer connection per process per file (``open_store`` refuses a second one while the
first is open: share that object); several processes (a fleet of planners) may write one file, each
transaction waiting up to ``BUSY_TIMEOUT_MS`` for the others. Schema versioned in ``PRAGMA
user_version``: a file of another version is refused (``SchemaMismatch``), never migrated silently.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

from prophec_planner.experience.store import (
    ContainerCheck,
    ContextCount,
    ExperienceStoreError,
    RoomEntry,
    SchemaMismatch,
    Sighting,
    StoreInfo,
    _check_label,
    _check_time,
)

__all__ = ["BUSY_TIMEOUT_MS", "MEMORY", "SCHEMA_VERSION", "SqliteExperienceStore", "open_store"]

LOGGER = logging.getLogger(__name__)

#: Schema version of the file (``PRAGMA user_version``).
SCHEMA_VERSION = 1
#: How long a write waits for another process's transaction, milliseconds.
BUSY_TIMEOUT_MS = 30_000
#: The path of a store in memory.
MEMORY = ":memory:"
#: Bits of ``revision()`` given to the finished-episode count (the reset generation sits above them).
_REVISION_SHIFT = 40

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE episodes (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, episode_id TEXT NOT NULL, home_id TEXT NOT NULL,
    target TEXT NOT NULL, began_s REAL NOT NULL, finished_s REAL, outcome TEXT);
CREATE TABLE checks (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, episode_seq INTEGER NOT NULL REFERENCES episodes(seq),
    container_id TEXT NOT NULL, room_class TEXT NOT NULL, furniture_class TEXT NOT NULL, time_s REAL NOT NULL);
CREATE TABLE check_objects (
    check_seq INTEGER NOT NULL REFERENCES checks(seq), object_class TEXT NOT NULL, instance_id TEXT NOT NULL);
CREATE TABLE rooms (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, episode_seq INTEGER NOT NULL REFERENCES episodes(seq),
    room_id TEXT NOT NULL, room_class TEXT NOT NULL, time_s REAL NOT NULL);
CREATE TABLE room_furniture (
    room_seq INTEGER NOT NULL REFERENCES rooms(seq), furniture_class TEXT NOT NULL, pieces INTEGER NOT NULL);
CREATE INDEX episodes_home ON episodes(home_id, seq);
CREATE INDEX checks_episode ON checks(episode_seq);
CREATE INDEX checks_container ON checks(container_id, seq);
CREATE INDEX check_objects_check ON check_objects(check_seq, object_class);
CREATE INDEX check_objects_instance ON check_objects(instance_id, check_seq);
CREATE INDEX rooms_episode ON rooms(episode_seq);
INSERT INTO meta VALUES ('generation', '0');
"""

_FINISHED = "SELECT seq FROM episodes WHERE finished_s IS NOT NULL"

#: Writer stores open in this process, by real path (one writer connection per process per file).
_WRITERS: dict[str, SqliteExperienceStore] = {}
_WRITERS_LOCK = threading.Lock()


def open_store(path: str | os.PathLike[str] | None, read_only: bool = False) -> SqliteExperienceStore:
    """Open (creating it unless ``read_only``) the store at ``path``; ``None`` / ``":memory:"``: in memory."""
    return SqliteExperienceStore(MEMORY if path is None else path, read_only=read_only)


class SqliteExperienceStore:
    """``ExperienceStore`` on SQLite (module docstring). Thread-safe: one lock around the connection."""

    def __init__(self, path: str | os.PathLike[str], read_only: bool = False) -> None:
        self.path = os.fspath(path)
        self.read_only = bool(read_only)
        self._lock = threading.RLock()
        self._key: str | None = None
        in_memory = self.path == MEMORY
        if in_memory and self.read_only:
            raise ExperienceStoreError("an in-memory experience store cannot be read-only (it would stay empty)")
        if not in_memory:
            if self.read_only and not os.path.exists(self.path):
                raise ExperienceStoreError(f"experience store {self.path}: no such file (read-only mode creates none)")
            directory = os.path.dirname(os.path.abspath(self.path))
            if not os.path.isdir(directory):
                raise ExperienceStoreError(f"experience store {self.path}: directory {directory} does not exist")
            if not self.read_only:
                self._claim()
        try:
            self._conn = self._connect(in_memory)
            self._prepare()
        except sqlite3.Error as err:
            self._release()
            raise ExperienceStoreError(f"experience store {self.path}: cannot open: {err}") from None
        except ExperienceStoreError:
            self._release()
            raise

    # -- opening ------------------------------------------------------------------------------

    def _claim(self) -> None:
        key = os.path.realpath(self.path)
        with _WRITERS_LOCK:
            if key in _WRITERS:
                raise ExperienceStoreError(
                    f"experience store {self.path}: already open for writing in this process (share that store)"
                )
            _WRITERS[key] = self
        self._key = key

    def _release(self) -> None:
        if self._key is not None:
            with _WRITERS_LOCK:
                if _WRITERS.get(self._key) is self:
                    del _WRITERS[self._key]
            self._key = None

    def _connect(self, in_memory: bool) -> sqlite3.Connection:
        if in_memory:
            target, uri = MEMORY, False
        elif self.read_only:
            target, uri = "file:" + os.path.abspath(self.path) + "?mode=ro", True
        else:
            target, uri = self.path, False
        conn = sqlite3.connect(target, uri=uri, timeout=BUSY_TIMEOUT_MS / 1000.0, isolation_level=None,
                               check_same_thread=False)
        conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        conn.execute("PRAGMA foreign_keys = ON")
        return conn

    def _prepare(self) -> None:
        conn = self._conn
        if not self.read_only and self.path != MEMORY:
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise ExperienceStoreError(f"experience store {self.path}: cannot use WAL journal mode (got {mode})")
            conn.execute("PRAGMA synchronous = NORMAL")
        if self._is_empty():
            if self.read_only:
                raise ExperienceStoreError(f"experience store {self.path}: empty file, not a store (read-only mode)")
            with self._lock:
                conn.execute("BEGIN IMMEDIATE")  # two processes creating one file: the second sees the first's tables
                try:
                    if self._is_empty():
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                conn.execute(statement)
                        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                        LOGGER.log(logging.DEBUG if self.path == MEMORY else logging.INFO,
                                   "experience store %s: created (schema version %d)", self.path, SCHEMA_VERSION)
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
                conn.execute("COMMIT")
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        if version != SCHEMA_VERSION:
            raise SchemaMismatch(
                f"experience store {self.path}: schema version {version}, this prophec reads version "
                f"{SCHEMA_VERSION} (export it with the prophec that wrote it, or reset it)"
            )

    def _is_empty(self) -> bool:
        version = int(self._conn.execute("PRAGMA user_version").fetchone()[0])
        tables = self._conn.execute("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0]
        return version == 0 and tables == 0

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        if self.read_only:
            raise ExperienceStoreError(f"experience store {self.path}: opened read-only, cannot record")
        with self._lock:
            conn = self._connection()
            try:
                conn.execute("BEGIN IMMEDIATE")
            except sqlite3.Error as err:
                raise ExperienceStoreError(f"experience store {self.path}: cannot write: {err}") from None
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            try:
                conn.execute("COMMIT")
            except sqlite3.Error as err:
                raise ExperienceStoreError(f"experience store {self.path}: cannot commit: {err}") from None

    def _connection(self) -> sqlite3.Connection:
        conn = getattr(self, "_conn", None)
        if conn is None:
            raise ExperienceStoreError(f"experience store {self.path}: closed")
        return conn

    def _query(self, sql: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        with self._lock:
            try:
                return self._connection().execute(sql, args).fetchall()
            except sqlite3.Error as err:
                raise ExperienceStoreError(f"experience store {self.path}: cannot read: {err}") from None

    def close(self) -> None:
        """Close the connection (idempotent); a WAL file is checkpointed by SQLite on the last close."""
        with self._lock:
            conn = getattr(self, "_conn", None)
            if conn is not None:
                conn.close()
                self._conn = None  # type: ignore[assignment]
            self._release()

    def __enter__(self) -> SqliteExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SqliteExperienceStore({self.path!r}, read_only={self.read_only})"

    # -- writing ------------------------------------------------------------------------------

    def _open_episode(self, conn: sqlite3.Connection, episode_seq: int) -> None:
        if isinstance(episode_seq, bool) or not isinstance(episode_seq, int):
            raise ExperienceStoreError(f"episode_seq: {episode_seq!r} must be an int from begin_episode")
        row = conn.execute("SELECT finished_s FROM episodes WHERE seq = ?", (episode_seq,)).fetchone()
        if row is None:
            raise ExperienceStoreError(f"experience store {self.path}: no episode {episode_seq}")
        if row[0] is not None:
            raise ExperienceStoreError(f"experience store {self.path}: episode {episode_seq} is finished")

    def begin_episode(self, episode_id: str, home_id: str, target: str, time_s: float) -> int:
        _check_label(episode_id, "episode_id")
        _check_label(home_id, "home_id")
        _check_label(target, "target")
        time_s = _check_time(time_s, "time_s")
        with self._transaction() as conn:
            cursor = conn.execute(
                "INSERT INTO episodes (episode_id, home_id, target, began_s) VALUES (?, ?, ?, ?)",
                (episode_id, home_id, target, time_s),
            )
            return int(cursor.lastrowid)  # type: ignore[arg-type]

    def record_check(self, episode_seq: int, check: ContainerCheck) -> None:
        if not isinstance(check, ContainerCheck):
            raise ExperienceStoreError(f"record_check: {check!r} is not a ContainerCheck")
        with self._transaction() as conn:
            self._open_episode(conn, episode_seq)
            cursor = conn.execute(
                "INSERT INTO checks (episode_seq, container_id, room_class, furniture_class, time_s) VALUES (?, ?, ?, ?, ?)",
                (episode_seq, check.container_id, check.room_class, check.furniture_class, check.time_s),
            )
            conn.executemany(
                "INSERT INTO check_objects VALUES (?, ?, ?)",
                [(cursor.lastrowid, cls, instance) for cls, instance in check.objects],
            )

    def record_room(self, episode_seq: int, entry: RoomEntry) -> None:
        if not isinstance(entry, RoomEntry):
            raise ExperienceStoreError(f"record_room: {entry!r} is not a RoomEntry")
        with self._transaction() as conn:
            self._open_episode(conn, episode_seq)
            cursor = conn.execute(
                "INSERT INTO rooms (episode_seq, room_id, room_class, time_s) VALUES (?, ?, ?, ?)",
                (episode_seq, entry.room_id, entry.room_class, entry.time_s),
            )
            pieces: dict[str, int] = {}
            for label in entry.furniture_classes:
                pieces[label] = pieces.get(label, 0) + 1
            conn.executemany(
                "INSERT INTO room_furniture VALUES (?, ?, ?)", [(cursor.lastrowid, f, n) for f, n in pieces.items()]
            )

    def finish_episode(self, episode_seq: int, outcome: str, time_s: float) -> None:
        _check_label(outcome, "outcome")
        time_s = _check_time(time_s, "time_s")
        with self._transaction() as conn:
            self._open_episode(conn, episode_seq)
            conn.execute("UPDATE episodes SET finished_s = ?, outcome = ? WHERE seq = ?", (time_s, outcome, episode_seq))

    def reset(self) -> None:
        """Delete every record (the schema stays; ``revision`` changes)."""
        with self._transaction() as conn:
            for table in ("check_objects", "checks", "room_furniture", "rooms", "episodes"):
                conn.execute(f"DELETE FROM {table}")
            conn.execute("UPDATE meta SET value = CAST(value AS INTEGER) + 1 WHERE key = 'generation'")

    # -- reading ------------------------------------------------------------------------------

    def context_counts(self, object_class: str) -> Mapping[tuple[str, str], ContextCount]:
        _check_label(object_class, "object_class")
        rows = self._query(
            "SELECT c.room_class, c.furniture_class, COUNT(*), SUM(EXISTS (SELECT 1 FROM check_objects o "
            "WHERE o.check_seq = c.seq AND o.object_class = ?)) FROM checks c "
            f"WHERE c.episode_seq IN ({_FINISHED}) GROUP BY c.room_class, c.furniture_class",
            (object_class,),
        )
        return {(r, f): ContextCount(hits=int(h), checks=int(n)) for r, f, n, h in rows}

    def all_context_counts(self) -> list[tuple[str, str, str, int, int]]:
        """(room class, furniture class, object class, hits, checks) for every object class seen in a
        finished episode, sorted (``prophec_experience export --format csv``)."""
        classes = [c for (c,) in self._query(
            f"SELECT DISTINCT o.object_class FROM check_objects o JOIN checks c ON c.seq = o.check_seq "
            f"WHERE c.episode_seq IN ({_FINISHED}) ORDER BY o.object_class")]
        rows = []
        for cls in classes:
            for (room, furniture), count in sorted(self.context_counts(cls).items()):
                rows.append((room, furniture, cls, count.hits, count.checks))
        return rows

    def furniture_counts(self) -> Mapping[tuple[str, str], int]:
        rows = self._query(
            "SELECT r.room_class, f.furniture_class, SUM(f.pieces) FROM room_furniture f JOIN rooms r "
            f"ON r.seq = f.room_seq WHERE r.episode_seq IN ({_FINISHED}) GROUP BY r.room_class, f.furniture_class"
        )
        return {(r, f): int(n) for r, f, n in rows}

    def room_counts(self) -> Mapping[str, int]:
        rows = self._query(
            f"SELECT room_class, COUNT(*) FROM rooms WHERE episode_seq IN ({_FINISHED}) GROUP BY room_class"
        )
        return {r: int(n) for r, n in rows}

    def last_sightings(self, home_id: str, object_class: str | None = None) -> Sequence[Sighting]:
        _check_label(home_id, "home_id")
        if object_class is not None:
            _check_label(object_class, "object_class")
        # Checks of finished episodes in this home, then per instance its latest check that saw it,
        # then whether a later check of that container missed it.
        rows = self._query(
            "WITH home_checks AS (SELECT c.seq, c.episode_seq, c.container_id, c.time_s FROM checks c "
            "JOIN episodes e ON e.seq = c.episode_seq WHERE e.home_id = ? AND e.finished_s IS NOT NULL), "
            "seen AS (SELECT o.instance_id, o.object_class, h.seq AS check_seq, h.episode_seq, h.container_id, "
            "h.time_s, ROW_NUMBER() OVER (PARTITION BY o.instance_id ORDER BY h.seq DESC) AS latest "
            "FROM check_objects o JOIN home_checks h ON h.seq = o.check_seq WHERE (? IS NULL OR o.object_class = ?)) "
            "SELECT s.instance_id, s.object_class, s.container_id, s.time_s, s.episode_seq, NOT EXISTS ("
            "SELECT 1 FROM home_checks later WHERE later.container_id = s.container_id AND later.seq > s.check_seq) "
            "FROM seen s WHERE s.latest = 1 ORDER BY s.instance_id",
            (home_id, object_class, object_class),
        )
        return [Sighting(i, c, leaf, float(t), int(e), bool(p)) for i, c, leaf, t, e, p in rows]

    def episodes_in_home_since(self, home_id: str, episode_seq: int) -> int:
        _check_label(home_id, "home_id")
        rows = self._query(
            "SELECT COUNT(*) FROM episodes WHERE home_id = ? AND seq > ? AND finished_s IS NOT NULL",
            (home_id, int(episode_seq)),
        )
        return int(rows[0][0])

    def revision(self) -> int:
        rows = self._query(
            "SELECT (SELECT CAST(value AS INTEGER) FROM meta WHERE key = 'generation'), "
            "(SELECT COUNT(*) FROM episodes WHERE finished_s IS NOT NULL)"
        )
        generation, finished = rows[0]
        return (int(generation) << _REVISION_SHIFT) | int(finished)

    def info(self) -> StoreInfo:
        (episodes, finished), = self._query(
            "SELECT COUNT(*), COUNT(finished_s) FROM episodes"
        )
        (checks,), = self._query("SELECT COUNT(*) FROM checks")
        (rooms,), = self._query("SELECT COUNT(*) FROM rooms")
        (sightings,), = self._query("SELECT COUNT(*) FROM check_objects")
        homes = tuple(h for (h,) in self._query("SELECT DISTINCT home_id FROM episodes ORDER BY home_id"))
        return StoreInfo(self.path, SCHEMA_VERSION, int(episodes), int(finished), int(checks), int(rooms),
                         int(sightings), homes)

    def export(self) -> dict[str, list[dict[str, Any]]]:
        """Every row, as JSON-ready dicts per table (``prophec_experience export``)."""
        out: dict[str, list[dict[str, Any]]] = {}
        for table, order in (("episodes", "seq"), ("checks", "seq"), ("check_objects", "check_seq, instance_id"),
                             ("rooms", "seq"), ("room_furniture", "room_seq, furniture_class")):
            with self._lock:
                try:
                    cursor = self._connection().execute(f"SELECT * FROM {table} ORDER BY {order}")
                    names = [d[0] for d in cursor.description]
                    out[table] = [dict(zip(names, row)) for row in cursor.fetchall()]
                except sqlite3.Error as err:
                    raise ExperienceStoreError(f"experience store {self.path}: cannot read {table}: {err}") from None
        return out
