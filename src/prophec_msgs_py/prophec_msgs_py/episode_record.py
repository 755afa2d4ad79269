"""Finished episodes, remembered across restarts: a small sqlite3 file of terminal statuses.

Why: "an id runs once" held per process only. The request topic is latched by its client's writer,
which outlives the nodes, while the planner's latched status history dies with the planner; so a
planner that restarted (alone, or with the sim and executor) saw a finished id's request as new and
ran it again, or gave a finished episode a second terminal status. The planner writes every terminal
status it publishes here before publishing it, and reads the file at start-up, before it admits any
request: a re-delivered finished request is then a repeat (``RequestLedger.finish``), reported, and
its episode gets no second terminal status. Pure Python (sqlite3), no rclpy.
"""

from __future__ import annotations

import logging
import sqlite3
from pathlib import Path

from prophec_msgs_py import messages

LOG = logging.getLogger(__name__)

#: Finished episodes read back at start-up (the newest first): as many as a node's ledger remembers.
MAX_LOADED = 1000
#: Seconds sqlite waits for a lock held by another process writing the same file.
LOCK_TIMEOUT_S = 5.0

_SCHEMA = """
CREATE TABLE IF NOT EXISTS finished (
    episode_id TEXT PRIMARY KEY,
    status TEXT NOT NULL,
    stamp_s REAL NOT NULL
)
"""


class EpisodeRecord:
    """Terminal statuses by episode id in ``path`` ('' = none kept: a record of this process only)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._memory: dict[str, messages.EpisodeStatus] = {}
        self._db: sqlite3.Connection | None = None
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(path, timeout=LOCK_TIMEOUT_S, isolation_level=None)
            self._db.execute(_SCHEMA)

    def load(self) -> list[messages.EpisodeStatus]:
        """The recorded terminal statuses, oldest first (at most ``MAX_LOADED``); a row the contract
        rejects (a damaged file) is logged and skipped."""
        if self._db is None:
            return list(self._memory.values())
        rows = self._db.execute("SELECT episode_id, status FROM finished ORDER BY stamp_s DESC, rowid DESC LIMIT ?",
                                (MAX_LOADED,)).fetchall()
        out = []
        for episode_id, text in reversed(rows):
            try:
                out.append(messages.decode(text, messages.EpisodeStatus))
            except messages.MessageError as exc:
                LOG.error("episode record %s: row %r skipped: %s", self.path, episode_id, exc)
        for status in out:
            self._memory[status.episode_id] = status
        return out

    def get(self, episode_id: str) -> messages.EpisodeStatus | None:
        return self._memory.get(episode_id)

    def add(self, status: messages.EpisodeStatus) -> bool:
        """Record a terminal status; False (nothing changed) when ``status.episode_id`` already ended."""
        if not status.state.terminal:
            raise ValueError(f"episode {status.episode_id!r}: only a terminal status is recorded, got {status.state}")
        if status.episode_id in self._memory:
            return False
        self._memory[status.episode_id] = status
        if self._db is not None:
            self._db.execute("INSERT OR IGNORE INTO finished (episode_id, status, stamp_s) VALUES (?, ?, ?)",
                             (status.episode_id, messages.encode(status), status.stamp_s))
        return True

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None
