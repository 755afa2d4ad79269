"""rosbag2 (MCAP) bags of search episodes: write, read, recover, summarise and verify (no rclpy here).

Why a library: the live recorder and player (``prophec_sim.bag_nodes``, rclpy) and the offline tools
(``info``, ``verify`` in ``prophec_sim.bag_cli``) share one writer and one reader. Bags are standard
rosbag2 folders written with ``rosbags`` (metadata.yaml, one ``.mcap`` file holding the message
definitions and CDR payloads, the topics' QoS as ``offered_qos_profiles``), so ``ros2 bag info`` /
``ros2 bag play`` of a full ROS install read them.

Crash safety: rosbags' MCAP writer only closes a chunk every MiB and writes the summary at close, so
a recorder killed mid-run leaves a file rosbags cannot open. ``BagWriter`` therefore closes a chunk
and flushes it to disk whenever the pending chunk holds ``CHUNK_BYTES`` or is ``CHUNK_MAX_AGE_S``
old (that uses the pinned rosbags 0.11.9 ``McapWriter`` internals ``chunk``/``close_chunk``/``bio``);
``read_bag`` recovers such a file with the ``mcap`` library's ``NonSeekingReader`` (in file order:
time order needs the missing summary) and says how much was recoverable. A SIGKILL then loses at
most the last ``CHUNK_MAX_AGE_S`` of traffic.

Verification (``verify_episode``) re-runs the planner library on a bag's recorded inputs (search
request with its seed and parameters, scene-graph updates, observations) exactly as the planner
node does, and compares every decision with the recorded ``LeafGoal``: the regression test for
planner changes.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import struct
import time
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from types import FrameType
from typing import Any

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig
from prophec_msgs_py.topics import Durability, QosSpec, Reliability, TopicSpec

from prophec_msgs_py import messages, topics

log = logging.getLogger(__name__)

#: rosbag2 metadata version written (Jazzy's rosbag2 writes and reads 9).
ROSBAG2_VERSION = 9
#: Type store whose definitions and RIHS01 hashes match the Jazzy message packages.
TYPESTORE_NAME = "ros2_jazzy"
#: A pending MCAP chunk is written to disk once it holds this many bytes (rosbags' own limit is 1 MiB).
CHUNK_BYTES = 64 * 1024
#: ... or once its oldest message is this old (s): the most a SIGKILLed recorder loses.
CHUNK_MAX_AGE_S = 0.25
#: First bytes of every MCAP file.
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: rosbag2 metadata file of a bag folder.
METADATA_FILE = "metadata.yaml"
#: custom_data key naming the writer (in metadata.yaml).
WRITER_KEY = "prophec.writer"
NS_PER_S = 1_000_000_000
#: Topics ``verify`` needs (the planner's inputs and its recorded outputs).
VERIFY_TOPICS = (topics.SEARCH_REQUEST.name, topics.SCENE_GRAPH.name, topics.LEAF_GOAL.name)
#: Topics carrying JSON contract payloads, by name.
JSON_TOPICS: Mapping[str, TopicSpec] = {spec.name: spec for spec in topics.ALL_TOPICS if spec.payload}
#: Topic specs by name.
TOPIC_SPECS: Mapping[str, TopicSpec] = {spec.name: spec for spec in topics.ALL_TOPICS}
#: Belief entries shown per side in a divergence report.
BELIEF_TOP_K = 5


class BagError(Exception):
    """A bag cannot be used: the message is one line naming the path and what is wrong."""


class BagNotFound(BagError):
    """The path does not exist."""


class NotABag(BagError):
    """The path exists but is not a rosbag2 bag (a text file, an empty folder, ...)."""


class TruncatedBag(BagError):
    """The bag's storage file is damaged and nothing is recoverable from it."""


class MissingTopics(BagError):
    """The bag lacks topics (or messages) the operation needs."""


# -- QoS and type store -----------------------------------------------------------------------------


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The Jazzy type store (built once; ``rosbags`` is imported here, not at module import)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores(TYPESTORE_NAME))


def rosbags_qos(spec: QosSpec) -> Any:
    """A ``QosSpec`` as the rosbags ``Qos`` written to metadata.yaml (``ros2 bag play`` reuses it)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    unset = QosTime(0, 0)  # rosbag2 writes 0/0 for "default" deadline/lifespan/lease
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=spec.depth,
        reliability=QosReliability.RELIABLE if spec.reliability is Reliability.RELIABLE else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if spec.durability is Durability.TRANSIENT_LOCAL
                    else QosDurability.VOLATILE),
        deadline=unset,
        lifespan=unset,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=unset,
        avoid_ros_namespace_conventions=False,
    )


def select_topics(names: Sequence[str] | None) -> tuple[TopicSpec, ...]:
    """The topic specs named (all prophec topics when ``names`` is empty); unknown names raise."""
    if not names:
        return topics.ALL_TOPICS
    chosen = []
    for name in names:
        full = name if name.startswith("/") else f"{topics.NAMESPACE}/{name}"
        spec = TOPIC_SPECS.get(full)
        if spec is None:
            raise MissingTopics(f"unknown topic {name!r} (known: {', '.join(TOPIC_SPECS)})")
        if spec not in chosen:
            chosen.append(spec)
    return tuple(chosen)


def string_cdr(text: str) -> bytes:
    """CDR bytes of a std_msgs/String (identical to rclpy's ``serialize_message``)."""
    store = typestore()
    return bytes(store.serialize_cdr(store.types[topics.STRING](data=text), topics.STRING))


def string_of_cdr(data: bytes) -> str:
    """The ``data`` field of a CDR std_msgs/String."""
    return str(typestore().deserialize_cdr(data, topics.STRING).data)


# -- writing ------------------------------------------------------------------------------------------


class BagWriter:
    """A rosbag2 MCAP bag being written, crash-friendly (small chunks flushed to disk).

    Use as a context manager. Why not rosbags' own ``with Writer()``: an exception escaping that
    block aborts the bag (no metadata, storage rolled back); here the bag is always closed normally
    and the exception is logged and re-raised afterwards, so whatever was recorded is kept.
    """

    def __init__(self, path: Path | str, specs: Iterable[TopicSpec] = topics.ALL_TOPICS,
                 chunk_bytes: int = CHUNK_BYTES, chunk_max_age_s: float = CHUNK_MAX_AGE_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; a bag is never overwritten")
        if not self.path.parent.is_dir():
            raise BagError(f"{self.path}: parent folder {self.path.parent} does not exist")
        self._specs = tuple(specs)
        self._chunk_bytes = chunk_bytes
        self._chunk_max_age_s = chunk_max_age_s
        self._clock = clock
        self._writer = Writer(self.path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer_error = WriterError
        self._connections: dict[str, Any] = {}
        self._chunk_opened_at: float | None = None
        self.count = 0
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self._open = False

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        if exc is not None:
            log.error("closing bag %s after an error: %s", self.path, exc)
        self.close()

    def open(self) -> None:
        try:
            self._writer.open()
        except (self._writer_error, OSError) as exc:
            raise BagError(f"{self.path}: cannot create the bag: {exc}") from None
        self._writer.set_custom_data(WRITER_KEY, f"prophec_sim.bags chunk_bytes={self._chunk_bytes} "
                                                 f"chunk_max_age_s={self._chunk_max_age_s}")
        self._open = True
        for spec in self._specs:
            self.add_topic(spec.name, spec.ros_type, spec.qos)

    def add_topic(self, name: str, ros_type: str, qos: QosSpec | None = None) -> None:
        """Register a topic (its definition and QoS go into the bag); idempotent per name."""
        if name in self._connections:
            return
        store = typestore()
        if ros_type not in store.types:
            raise BagError(f"{self.path}: topic {name}: message type {ros_type!r} is unknown to the {TYPESTORE_NAME} "
                           "type store")
        self._connections[name] = self._writer.add_connection(
            name, ros_type, typestore=store, offered_qos_profiles=[rosbags_qos(qos)] if qos else [],
        )
        self.counts.setdefault(name, 0)

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(self._connections)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Append one CDR message (receive time ``log_time_ns``, ns since the epoch)."""
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f"{self.path}: topic {topic!r} was not added to the bag")
        self._writer.write(connection, int(log_time_ns), bytes(data))
        self.count += 1
        self.counts[topic] += 1
        self.first_ns = log_time_ns if self.first_ns is None else min(self.first_ns, log_time_ns)
        self.last_ns = log_time_ns if self.last_ns is None else max(self.last_ns, log_time_ns)
        if self._chunk_opened_at is None:
            self._chunk_opened_at = self._clock()
        self.flush_if_due()

    def flush_if_due(self) -> bool:
        """Write the pending chunk to disk when it is big or old enough; True when it did."""
        storage = self._writer.storage
        if storage is None or self._chunk_opened_at is None or not storage.chunk.msgs:
            return False
        big = storage.chunk.bio.tell() >= self._chunk_bytes
        old = self._clock() - self._chunk_opened_at >= self._chunk_max_age_s
        if not (big or old):
            return False
        storage.close_chunk()
        storage.bio.flush()
        self._chunk_opened_at = None
        return True

    def close(self) -> None:
        """Finish the bag (summary, metadata.yaml); safe to call twice."""
        if not self._open:
            return
        self._open = False
        self._writer.close()

    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.path.iterdir() if p.is_file()) if self.path.is_dir() else 0


def write_bag(path: Path | str, items: Iterable[BagMessage], specs: Iterable[TopicSpec] = ()) -> Path:
    """Write ``items`` into a new bag (tests and tools that rewrite bags); topics not in ``specs``
    are added with their ``topics.py`` QoS, or none."""
    with BagWriter(path, specs) as writer:
        for item in items:
            spec = TOPIC_SPECS.get(item.topic)
            writer.add_topic(item.topic, item.ros_type, spec.qos if spec else None)
            writer.write(item.topic, item.log_time_ns, item.data)
    return Path(path)


# -- reading ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, ROS type, receive time (ns since the epoch) and CDR bytes."""

    topic: str
    ros_type: str
    log_time_ns: int
    data: bytes

    def text(self) -> str:
        """The JSON text of a std_msgs/String message."""
        if self.ros_type != topics.STRING:
            raise BagError(f"{self.topic} carries {self.ros_type}, not {topics.STRING}")
        return string_of_cdr(self.data)

    def payload(self) -> messages.Message:
        """The decoded contract message (raises ``messages.MessageError``)."""
        return messages.decode(self.text())

    def with_text(self, text: str) -> BagMessage:
        """The same message carrying another JSON text (doctored bags in tests)."""
        return replace(self, data=string_cdr(text))


@dataclass(frozen=True)
class BagContents:
    """Everything read from a bag, in time order (file order for a recovered bag)."""

    path: Path
    storage: str
    messages: tuple[BagMessage, ...]
    topic_types: Mapping[str, str]
    complete: bool = True
    recovery_note: str = ""
    size_bytes: int = 0

    @property
    def start_ns(self) -> int | None:
        return min((m.log_time_ns for m in self.messages), default=None)

    @property
    def end_ns(self) -> int | None:
        return max((m.log_time_ns for m in self.messages), default=None)

    @property
    def duration_s(self) -> float:
        start, end = self.start_ns, self.end_ns
        return 0.0 if start is None or end is None else (end - start) / NS_PER_S

    def counts(self) -> dict[str, int]:
        out = {name: 0 for name in self.topic_types}
        for msg in self.messages:
            out[msg.topic] = out.get(msg.topic, 0) + 1
        return out

    def on(self, *names: str) -> tuple[BagMessage, ...]:
        wanted = set(names)
        return tuple(m for m in self.messages if m.topic in wanted)

    def require(self, names: Iterable[str], why: str) -> None:
        """Raise ``MissingTopics`` naming the first of ``names`` without messages."""
        counts = self.counts()
        for name in names:
            if counts.get(name, 0) == 0:
                present = ", ".join(f"{t} ({n})" for t, n in counts.items() if n) or "none"
                raise MissingTopics(f"{self.path}: no messages on {name}: {why} (topics with messages: {present})")


class _CountingReader:
    """A plain read-only file wrapper counting the bytes handed out (not a RawIOBase: mcap would
    wrap that in a read-ahead buffer and the count would no longer say where a record ended)."""

    def __init__(self, handle: Any) -> None:
        self._handle = handle
        self.position = 0

    def read(self, size: int = -1) -> bytes:
        data = self._handle.read(size)
        self.position += len(data)
        return data


def _mcap_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix == ".mcap" and p.is_file())


def _check_magic(file: Path) -> None:
    with file.open("rb") as handle:
        head = handle.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        if len(head) < len(MCAP_MAGIC):
            raise TruncatedBag(f"{file}: {file.stat().st_size} bytes, too short to be an MCAP file")
        raise NotABag(f"{file}: not an MCAP file (no MCAP magic at the start)")


#: What the mcap library raises on a damaged or truncated file.
_MCAP_READ_ERRORS: tuple[type[Exception], ...] = (EOFError, ValueError, OSError, struct.error)


def _mcap_errors() -> tuple[type[Exception], ...]:
    from mcap.exceptions import McapError

    return (McapError, *_MCAP_READ_ERRORS)


def _unreadable_tail(file: Path) -> int:
    """Bytes after the last complete top-level record (0: the file ends on a record boundary)."""
    from mcap.stream_reader import StreamReader

    with file.open("rb") as handle:
        counting = _CountingReader(handle)
        last_end = 0
        try:
            for _ in StreamReader(counting, emit_chunks=True).records:
                last_end = counting.position
        except _mcap_errors():
            pass
        else:
            return 0
    return file.stat().st_size - last_end


def recover_mcap(file: Path, topic_filter: set[str] | None = None) -> tuple[list[BagMessage], dict[str, str], str]:
    """Messages of the complete chunks of a (possibly truncated) MCAP file, in file order.

    Uses ``mcap``'s ``NonSeekingReader.iter_messages(log_time_order=False)``: time order would need
    the summary section a killed writer never wrote. Returns (messages, topic types, note); raises
    ``TruncatedBag`` when nothing is recoverable.
    """
    from mcap.reader import NonSeekingReader

    _check_magic(file)
    size = file.stat().st_size
    out: list[BagMessage] = []
    types: dict[str, str] = {}
    problem = ""
    with file.open("rb") as handle:
        reader = NonSeekingReader(_CountingReader(handle))
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                ros_type = schema.name if schema is not None else ""
                types.setdefault(channel.topic, ros_type)
                if topic_filter is None or channel.topic in topic_filter:
                    out.append(BagMessage(channel.topic, ros_type, int(message.log_time), bytes(message.data)))
        except _mcap_errors() as exc:
            problem = type(exc).__name__ + (f": {exc}" if str(exc) else "")
    if not out and not types:
        raise TruncatedBag(f"{file}: truncated MCAP file of {size} bytes with no complete chunk: nothing to recover"
                           + (f" ({problem})" if problem else ""))
    if not problem:
        return out, types, ""
    tail = _unreadable_tail(file)
    start = min((m.log_time_ns for m in out), default=0)
    end = max((m.log_time_ns for m in out), default=0)
    where = (f"the file ends in a truncated chunk (its last {tail} bytes are an incomplete record)"
             if tail > 0 else "the file ends after a complete record, without the MCAP summary and footer")
    note = (f"recovered {len(out)} messages up to t={(end - start) / NS_PER_S:.1f} s; {where}; "
            "the recorder did not close the bag (killed?)")
    return out, types, note


def read_bag(path: Path | str, topic_names: Iterable[str] | None = None) -> BagContents:
    """Read a bag folder (or a single ``.mcap`` file), recovering a truncated MCAP file.

    Raises a ``BagError`` subclass naming the path and the fault: missing path, not a bag, nothing
    recoverable. A recovered bag has ``complete=False`` and a ``recovery_note``.
    """
    path = Path(path)
    wanted = set(topic_names) if topic_names else None
    if not path.exists():
        raise BagNotFound(f"{path}: no such file or folder")
    if path.is_file():
        if path.suffix != ".mcap":
            raise NotABag(f"{path}: a file, not a rosbag2 bag (a bag is a folder with {METADATA_FILE} and an "
                          ".mcap file, or an .mcap file)")
        return _read_storage(path, path, wanted)
    if not path.is_dir():
        raise NotABag(f"{path}: neither a file nor a folder")
    files = _mcap_files(path)
    has_metadata = (path / METADATA_FILE).is_file()
    if not files:
        entries = sorted(p.name for p in path.iterdir())
        if not entries:
            raise NotABag(f"{path}: an empty folder, not a bag (no {METADATA_FILE}, no .mcap file)")
        if has_metadata:
            raise NotABag(f"{path}: {METADATA_FILE} names no readable .mcap file here (this tool reads MCAP bags; "
                          f"folder holds {', '.join(entries[:5])})")
        raise NotABag(f"{path}: not a bag: no {METADATA_FILE} and no .mcap file (folder holds "
                      f"{', '.join(entries[:5])}{', ...' if len(entries) > 5 else ''})")
    if len(files) > 1:
        raise NotABag(f"{path}: {len(files)} .mcap files; split bags are not supported")
    if not has_metadata:
        return _recover(path, files[0], wanted, f"no {METADATA_FILE}")
    return _read_storage(path, path, wanted, mcap_file=files[0])


def _read_storage(path: Path, open_path: Path, wanted: set[str] | None, mcap_file: Path | None = None) -> BagContents:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    mcap_file = mcap_file or open_path
    _check_magic(mcap_file)
    try:
        with Reader(open_path) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            chosen = [c for c in reader.connections if wanted is None or c.topic in wanted]
            items = [BagMessage(conn.topic, conn.msgtype, int(stamp), bytes(raw))
                     for conn, stamp, raw in reader.messages(connections=chosen)] if chosen else []
    except (ReaderError, KeyError, ValueError, EOFError, OSError, struct.error) as exc:
        log.info("rosbags cannot read %s (%s): recovering with mcap", path, exc)
        return _recover(path, mcap_file, wanted, f"rosbags: {exc}")
    items.sort(key=lambda m: m.log_time_ns)
    return BagContents(path, "mcap", tuple(items), types, True, "", _size_of(path))


def _recover(path: Path, file: Path, wanted: set[str] | None, why: str) -> BagContents:
    items, types, note = recover_mcap(file, wanted)
    if not note:
        note = f"{why}; every message of the complete MCAP file was read ({len(items)} messages)"
    log.info("%s: %s (%s)", path, note, why)
    return BagContents(path, "mcap", tuple(items), types, False, note, _size_of(path))


def _size_of(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.iterdir() if p.is_file())


# -- episodes -----------------------------------------------------------------------------------------


@dataclass
class EpisodeRecord:
    """One episode's recorded messages, decoded with the contract (first message per decision index)."""

    request: messages.SearchRequest
    requested_ns: int
    updates: list[messages.SceneGraphUpdate] = field(default_factory=list)
    goals: dict[int, messages.LeafGoal] = field(default_factory=dict)
    observations: dict[int, messages.Observation] = field(default_factory=dict)
    statuses: list[messages.EpisodeStatus] = field(default_factory=list)
    conflicting_goals: list[int] = field(default_factory=list)
    last_ns: int = 0

    @property
    def episode_id(self) -> str:
        return self.request.episode_id

    @property
    def terminal(self) -> messages.EpisodeStatus | None:
        return next((s for s in reversed(self.statuses) if s.state.terminal), None)

    @property
    def decisions(self) -> int:
        return len(self.goals)


@dataclass(frozen=True)
class Episodes:
    """The episodes of a bag in request order, plus what could not be attributed."""

    episodes: tuple[EpisodeRecord, ...]
    undecodable: Mapping[str, int]
    orphans: int


def episodes_of(contents: BagContents) -> Episodes:
    """Group the bag's JSON messages by episode (messages failing the contract are counted, not fatal:
    a bag faithfully records injected garbage too)."""
    records: dict[str, EpisodeRecord] = {}
    pending: list[tuple[BagMessage, messages.Message]] = []
    undecodable: dict[str, int] = {}
    for item in contents.messages:
        if item.topic not in JSON_TOPICS or item.ros_type != topics.STRING:
            continue
        try:
            payload = item.payload()
        except (messages.MessageError, BagError, ValueError, KeyError, IndexError, struct.error):
            undecodable[item.topic] = undecodable.get(item.topic, 0) + 1
            continue
        if isinstance(payload, messages.SearchRequest):
            if payload.episode_id not in records:
                records[payload.episode_id] = EpisodeRecord(payload, item.log_time_ns, last_ns=item.log_time_ns)
            continue
        pending.append((item, payload))
    orphans = 0
    for item, payload in pending:
        episode_id = getattr(payload, "episode_id", None)
        record = records.get(episode_id) if episode_id else None
        if record is None:
            if episode_id:
                orphans += 1
            continue
        record.last_ns = max(record.last_ns, item.log_time_ns)
        if isinstance(payload, messages.SceneGraphUpdate):
            record.updates.append(payload)
        elif isinstance(payload, messages.LeafGoal):
            known = record.goals.setdefault(payload.decision_index, payload)
            if known.node_id != payload.node_id and payload.decision_index not in record.conflicting_goals:
                record.conflicting_goals.append(payload.decision_index)
        elif isinstance(payload, messages.Observation):
            record.observations.setdefault(payload.decision_index, payload)
        elif isinstance(payload, messages.EpisodeStatus):
            record.statuses.append(payload)
    return Episodes(tuple(records.values()), undecodable, orphans)


def read_live(path: Path | str) -> BagContents:
    """What a running recorder has flushed to disk so far (its chunks are complete every ``CHUNK_MAX_AGE_S``)."""
    path = Path(path)
    files = _mcap_files(path) if path.is_dir() else []
    if len(files) != 1:
        raise NotABag(f"{path}: no .mcap file being recorded here")
    items, types, note = recover_mcap(files[0])
    return BagContents(path, "mcap", tuple(items), types, False, note, _size_of(path))


def episode_fully_recorded(path: Path | str, episode_id: str) -> bool:
    """True once the bag being recorded holds the episode's terminal status and every observation it counts.

    Why: the recorder is one more subscriber; stopping it as soon as *another* node saw the end of
    the episode can cut the last messages still queued for it.
    """
    try:
        contents = read_live(path)
    except BagError:
        return False
    record = next((r for r in episodes_of(contents).episodes if r.episode_id == episode_id), None)
    terminal = record.terminal if record is not None else None
    return terminal is not None and len(record.observations) >= terminal.decisions


def wait_until_recorded(path: Path | str, episode_id: str, timeout_s: float, poll_s: float = CHUNK_MAX_AGE_S) -> bool:
    """Poll ``episode_fully_recorded`` until it holds or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while True:
        if episode_fully_recorded(path, episode_id):
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(poll_s)


# -- info ---------------------------------------------------------------------------------------------


def summarize(contents: BagContents) -> dict[str, Any]:
    """JSON-ready summary: storage, completeness, duration, counts per topic, one entry per episode."""
    prophec = [name for name in contents.topic_types if name in TOPIC_SPECS]
    if not prophec:
        present = ", ".join(contents.topic_types) or "none"
        raise MissingTopics(f"{contents.path}: none of the prophec topics is in this bag (topics: {present})")
    grouped = episodes_of(contents)
    start = contents.start_ns
    episodes = []
    for record in grouped.episodes:
        terminal = record.terminal
        request = record.request
        episodes.append({
            "episode_id": record.episode_id,
            "target": request.target,
            "method": request.method.value,
            "scenario": request.scenario.value,
            "start_room": request.start_room,
            "seed": request.planner.seed,
            "decisions": record.decisions,
            "observations": len(record.observations),
            "outcome": terminal.state.value if terminal else "unfinished",
            "reason": terminal.reason if terminal else "no terminal episode status in the bag",
            "found_at": terminal.found_at if terminal else None,
            "goals": [record.goals[i].node_id for i in sorted(record.goals)],
            "start_s": (record.requested_ns - start) / NS_PER_S if start is not None else 0.0,
            "duration_s": (record.last_ns - record.requested_ns) / NS_PER_S,
            "conflicting_goals": list(record.conflicting_goals),
        })
    counts = contents.counts()
    return {
        "path": str(contents.path),
        "storage": contents.storage,
        "complete": contents.complete,
        "recovery_note": contents.recovery_note,
        "size_bytes": contents.size_bytes,
        "duration_s": contents.duration_s,
        "start_time_ns": start,
        "message_count": len(contents.messages),
        "topics": {name: {"type": contents.topic_types[name], "count": counts.get(name, 0)}
                   for name in contents.topic_types},
        "episodes": episodes,
        "undecodable": dict(grouped.undecodable),
        "orphan_messages": grouped.orphans,
    }


def format_info(summary: Mapping[str, Any]) -> str:
    """Human-readable ``prophec_bag info`` text."""
    lines = [
        f"bag:       {summary['path']} ({summary['storage']}, {summary['size_bytes'] / 1024:.1f} KiB"
        f"{'' if summary['complete'] else ', RECOVERED'})",
    ]
    if summary["recovery_note"]:
        lines.append(f"recovery:  {summary['recovery_note']}")
    lines.append(f"duration:  {summary['duration_s']:.2f} s, {summary['message_count']} messages")
    lines.append(f"episodes:  {len(summary['episodes'])}")
    for ep in summary["episodes"]:
        where = f" at {ep['found_at']}" if ep["found_at"] else ""
        lines.append(
            f"  {ep['episode_id']}: find {ep['target']!r} with {ep['method']} ({ep['scenario']}, start "
            f"{ep['start_room'] or '-'}, seed {ep['seed']}): {ep['decisions']} decisions, {ep['outcome']}{where}, "
            f"{ep['duration_s']:.2f} s"
        )
        if ep["goals"]:
            lines.append(f"    goals: {' -> '.join(ep['goals'])}")
        if ep["conflicting_goals"]:
            lines.append(f"    WARNING: different goals recorded for decisions {ep['conflicting_goals']}")
    lines.append("topics:")
    width = max((len(name) for name in summary["topics"]), default=0)
    for name, entry in summary["topics"].items():
        lines.append(f"  {name:<{width}}  {entry['count']:>6}  {entry['type']}")
    if summary["undecodable"]:
        lines.append(f"undecodable JSON messages (rejected by the contract): {summary['undecodable']}")
    return "\n".join(lines)


# -- verify -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Divergence:
    """The first decision where the replayed planner disagrees with the bag."""

    decision_index: int
    expected: str                    # recorded goal node id, or "<state>" when the episode ended there
    got: str                         # replayed leaf, or "<state>" when the replay ended the episode
    expected_first_actions: tuple[str, ...] = ()
    got_first_actions: tuple[str, ...] = ()
    expected_belief: Mapping[str, float] = field(default_factory=dict)
    got_belief: Mapping[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        some = bool(self.expected_first_actions or self.got_first_actions)

        def actions(values: tuple[str, ...]) -> str:
            if not some:
                return ""
            return f" (first actions {', '.join(values)})" if values else " (no first actions)"

        def top(belief: Mapping[str, float]) -> str:
            best = sorted(belief.items(), key=lambda kv: (-kv[1], kv[0]))[:BELIEF_TOP_K]
            return ", ".join(f"{k} {v:.3f}" for k, v in best) or "-"

        return (f"decision {self.decision_index}: expected {self.expected}{actions(self.expected_first_actions)}, "
                f"got {self.got}{actions(self.got_first_actions)}\n"
                f"  recorded belief: {top(self.expected_belief)}\n  replayed belief: {top(self.got_belief)}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "decision_index": self.decision_index, "expected": self.expected, "got": self.got,
            "expected_first_actions": list(self.expected_first_actions),
            "got_first_actions": list(self.got_first_actions),
            "expected_belief": dict(self.expected_belief), "got_belief": dict(self.got_belief),
        }


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of one episode's verification."""

    episode_id: str
    method: Method
    decisions: int                    # recorded goals re-decided identically
    divergence: Divergence | None
    outcome: str                      # replayed outcome: found / exhausted / failed / diverged / unfinished
    outcome_matched: bool = False     # the replay ended the episode as the bag's terminal status says
    note: str = ""
    max_belief_diff: float = 0.0      # largest |recorded - replayed| belief entry over the matching decisions

    @property
    def ok(self) -> bool:
        return self.divergence is None

    def describe(self) -> str:
        head = f"episode {self.episode_id} ({self.method.value}): "
        if self.divergence is not None:
            return head + "DIVERGENCE at " + self.divergence.describe()
        outcome = f"outcome {self.outcome} matches" if self.outcome_matched else f"outcome {self.outcome}"
        return (head + f"{self.decisions} decisions match the bag; {outcome}; largest belief difference "
                f"{self.max_belief_diff:.2e}" + (f" ({self.note})" if self.note else ""))

    def to_dict(self) -> dict[str, Any]:
        return {"episode_id": self.episode_id, "method": self.method.value, "ok": self.ok,
                "decisions": self.decisions, "outcome": self.outcome, "outcome_matched": self.outcome_matched,
                "note": self.note, "max_belief_diff": self.max_belief_diff,
                "divergence": self.divergence.to_dict() if self.divergence else None}


def start_room_of(request: messages.SearchRequest, graph: SceneGraph) -> str:
    """``messages.start_room_of`` with its fault as a ``BagError`` (the bag's request is at fault)."""
    try:
        return messages.start_room_of(request, graph)
    except ValueError as err:
        raise BagError(str(err)) from None


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["seed=4", "temperature=0.5"]`` -> typed PlannerConfig field values; bad names/values raise BagError."""
    hints = typing.get_type_hints(PlannerConfig)
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in hints:
            raise BagError(f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(PlannerConfig.field_names())}")
        kind = hints[name]
        try:
            out[name] = kind(text) if kind is not int else int(text, 10)
        except ValueError:
            raise BagError(f"--set {item!r}: {text!r} is not a valid {kind.__name__}") from None
    return out


class _GraphCursor:
    """The episode's observed graph, advanced through the recorded updates up to a given seq."""

    def __init__(self, updates: Sequence[messages.SceneGraphUpdate]) -> None:
        self._updates = updates
        self._next = 0
        self._receiver = messages.SceneGraphReceiver()

    def at_least(self, seq: int) -> SceneGraph | None:
        receiver = self._receiver
        while receiver.graph is None or receiver.last_seq is None or receiver.last_seq < seq:
            if self._next >= len(self._updates):
                return None
            update = self._updates[self._next]
            self._next += 1
            try:
                receiver.apply(update)
            except messages.MessageError as exc:  # a gap the sim healed later with a snapshot
                log.info("recorded update seq %d skipped: %s", update.seq, exc)
        return receiver.graph

    @property
    def last_seq(self) -> int:
        seq = self._receiver.last_seq
        return -1 if seq is None else seq


def verify_episode(record: EpisodeRecord, link_model: LinkModel | None = None,
                   overrides: Mapping[str, Any] | None = None, method: Method | None = None) -> VerifyResult:
    """Re-decide every recorded decision of ``record`` with the planner library; stop at the first divergence.

    Mirrors ``prophec_planner.planner_node``: decision k plans on the graph that includes the update
    named by observation k-1's ``graph_seq``, with tried = goals of observations 0..k-1 and the robot
    at the last reached goal (the start room at first). Raises ``BagError`` when the bag is
    inconsistent (an observation at another node than its goal) or lacks a decision's inputs.
    """
    from prophec_planner.decision import (
        NoCandidateLeaves,
        SearchState,
        observed_target_container,
    )
    from prophec_planner.factory import make_planner

    request = record.request
    try:
        config = replace(request.planner, **(overrides or {}))
    except (ValueError, TypeError) as exc:
        raise BagError(f"episode {record.episode_id}: invalid planner parameters: {exc}") from None
    method = method or request.method
    planner = make_planner(method, config, link_model)
    cursor = _GraphCursor(record.updates)
    terminal = record.terminal
    goals, observations = record.goals, record.observations
    matched = 0
    max_diff = 0.0

    def result(outcome: str, divergence: Divergence | None = None, note: str = "",
               outcome_matched: bool = False) -> VerifyResult:
        return VerifyResult(record.episode_id, method, matched, divergence, outcome, outcome_matched, note, max_diff)

    def ended(k: int, state: EpisodeState, reason: str) -> VerifyResult:
        """The replay ends the episode before decision k: compare with the bag."""
        if k in goals:
            goal = goals[k]
            return result("diverged", Divergence(k, goal.node_id, f"<{state.value}: {reason}>",
                                                 tuple(goal.first_actions), (), dict(goal.belief), {}))
        if terminal is None:
            return result(state.value, note="the bag has no terminal status to compare")
        if terminal.state is not state:
            return result("diverged", Divergence(k, f"<{terminal.state.value}: {terminal.reason}>",
                                                 f"<{state.value}: {reason}>"))
        return result(state.value, outcome_matched=True)

    k = 0
    while True:
        if k > 0:
            last = observations.get(k - 1)
            if last is None:
                return result("unfinished", note=f"the bag ends before observation {k - 1}")
            if last.node_reached != goals[k - 1].node_id:
                raise BagError(f"episode {record.episode_id}: observation {k - 1} is at {last.node_reached!r} but "
                               f"goal {k - 1} was {goals[k - 1].node_id!r}: inconsistent bag")
            if last.found:
                return ended(k, EpisodeState.FOUND, f"{request.target} found at {last.node_reached}")
        needed = observations[k - 1].graph_seq if k > 0 else 0
        graph = cursor.at_least(needed)
        if graph is None:
            if k in goals or terminal is not None:
                raise BagError(f"episode {record.episode_id}: decision {k} needs scene-graph seq {needed}, the bag's "
                               f"updates end at seq {cursor.last_seq}")
            return result("unfinished", note=f"the bag ends before scene-graph seq {needed}")
        if k == 0 and (visible := observed_target_container(graph, request.target)) is not None:
            return ended(k, EpisodeState.FOUND, f"{request.target} visible at the start at {visible}")
        if k >= config.max_decisions:
            return ended(k, EpisodeState.FAILED, f"step limit of {config.max_decisions} decisions")
        tried = frozenset(observations[i].node_reached for i in range(k))
        reached = [observations[i].node_reached for i in range(k) if observations[i].reached]
        robot_node = reached[-1] if reached else start_room_of(request, graph)
        try:
            decision = planner.decide(SearchState(graph, robot_node, request.target, tried, k))
        except NoCandidateLeaves:
            return ended(k, EpisodeState.EXHAUSTED, "no untried leaf remains")
        goal = goals.get(k)
        if goal is None:
            if terminal is None:
                return result("unfinished", note=f"the bag ends before goal {k}")
            return result("diverged", Divergence(k, f"<{terminal.state.value}: {terminal.reason}>", decision.leaf, (),
                                                 tuple(decision.first_actions), {}, dict(decision.belief)))
        if goal.node_id != decision.leaf or tuple(goal.first_actions) != tuple(decision.first_actions):
            return result("diverged", Divergence(k, goal.node_id, decision.leaf, tuple(goal.first_actions),
                                                 tuple(decision.first_actions), dict(goal.belief),
                                                 dict(decision.belief)))
        for key in set(goal.belief) | set(decision.belief):
            max_diff = max(max_diff, abs(goal.belief.get(key, 0.0) - float(decision.belief.get(key, 0.0))))
        matched += 1
        k += 1


def verify_bag(contents: BagContents, link_model: LinkModel | None = None, overrides: Mapping[str, Any] | None = None,
               method: Method | None = None, episode_id: str | None = None) -> list[VerifyResult]:
    """Verify every episode of the bag (or the one named); ``MissingTopics`` when there is nothing to verify."""
    contents.require(VERIFY_TOPICS, "verify needs the search request, scene-graph updates and recorded goals")
    grouped = episodes_of(contents)
    chosen = [r for r in grouped.episodes if episode_id is None or r.episode_id == episode_id]
    if not chosen:
        known = ", ".join(r.episode_id for r in grouped.episodes) or "none"
        raise MissingTopics(f"{contents.path}: no episode {episode_id!r} in the bag (episodes: {known})"
                            if episode_id else f"{contents.path}: no decodable search request in the bag")
    results = []
    for record in chosen:
        if not record.goals and record.terminal is None:
            raise MissingTopics(f"{contents.path}: episode {record.episode_id} has no recorded goals and no "
                                "terminal status: nothing to compare")
        results.append(verify_episode(record, link_model, overrides, method))
    return results


class StopFlag:
    """Set by SIGINT/SIGTERM; the loops poll it so the bag writer always closes normally."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __bool__(self) -> bool:
        return self.signal is not None

    def install(self) -> Callable[[], None]:
        """Handle SIGINT and SIGTERM; returns a function restoring the previous handlers."""
        def handler(signum: int, frame: FrameType | None) -> None:
            self.signal = signum

        previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}

        def restore() -> None:
            for sig, old in previous.items():
                signal.signal(sig, old)

        return restore


# -- play ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScheduledMessage:
    """A message and when to publish it, in seconds after play starts."""

    at_s: float
    message: BagMessage


def play_schedule(items: Sequence[BagMessage], rate: float = 1.0, start_offset_s: float = 0.0) -> list[ScheduledMessage]:
    """Publication times that keep the recorded spacing, scaled by ``1/rate``.

    Messages recorded before ``start_offset_s`` (seconds after the bag's first message) are
    skipped; the first kept message is published at once.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise BagError(f"--rate {rate!r}: must be a finite number > 0")
    if not (math.isfinite(start_offset_s) and start_offset_s >= 0):
        raise BagError(f"--start-offset {start_offset_s!r}: must be a finite number >= 0")
    if not items:
        return []
    ordered = sorted(items, key=lambda m: m.log_time_ns)
    origin = ordered[0].log_time_ns + int(round(start_offset_s * NS_PER_S))
    kept = [m for m in ordered if m.log_time_ns >= origin]
    if not kept:
        return []
    first = kept[0].log_time_ns
    return [ScheduledMessage((m.log_time_ns - first) / NS_PER_S / rate, m) for m in kept]


def decision_key(item: BagMessage) -> tuple[str, int] | None:
    """(episode id, decision index) of an observation message, for lock-step play; None otherwise."""
    if item.topic != topics.OBSERVATION.name:
        return None
    try:
        payload = item.payload()
    except (messages.MessageError, BagError):
        return None
    if isinstance(payload, messages.Observation):
        return payload.episode_id, payload.decision_index
    return None


def environment_summary() -> str:
    """ROS domain and discovery range in use (printed by the CLI so runs are traceable)."""
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
            f"discovery {os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')}")
