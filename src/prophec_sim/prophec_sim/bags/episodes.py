"""The search episodes a bag holds (request, graph updates, goals, observations, statuses per
episode id), whether one is fully recorded yet, the building floors its MapInfos announce (and
whether each floor's grid is in the bag), and the ``prophec_bag info`` summary.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from prophec_msgs_py import messages, topics
from prophec_sim.bags.storage import (
    CHUNK_MAX_AGE_S,
    JSON_TOPICS,
    NS_PER_S,
    BagContents,
    BagError,
    BagMessage,
    MissingTopics,
    read_live,
    topic_spec,
)

#: What reading one recorded JSON message may raise (a bag faithfully records injected garbage too).
UNREADABLE = (messages.MessageError, BagError, ValueError, KeyError, IndexError, struct.error)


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
        except UNREADABLE:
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


def episode_fully_recorded(path: Path | str, episode_id: str, keystore: Path | str | None = None) -> bool:
    """True once the bag being recorded holds the episode's terminal status and every observation it counts.

    Why: the recorder is one more subscriber; stopping it as soon as *another* node saw the end of
    the episode can cut the last messages still queued for it. ``keystore``: the bag of a secured
    suite, whose signed envelopes are opened first (``bags.envelopes``).
    """
    try:
        contents = read_live(path)
    except BagError:
        return False
    if keystore is not None:
        from prophec_sim.bags.envelopes import open_envelopes

        contents, _ = open_envelopes(contents, keystore)
    record = next((r for r in episodes_of(contents).episodes if r.episode_id == episode_id), None)
    terminal = record.terminal if record is not None else None
    return terminal is not None and len(record.observations) >= terminal.decisions


def wait_until_recorded(path: Path | str, episode_id: str, timeout_s: float, poll_s: float = CHUNK_MAX_AGE_S,
                        keystore: Path | str | None = None) -> bool:
    """Poll ``episode_fully_recorded`` until it holds or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while True:
        if episode_fully_recorded(path, episode_id, keystore):
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(poll_s)


def floors_of(contents: BagContents) -> list[dict[str, Any]]:
    """Every building floor a recorded ``MapInfo`` announces (first announcement per sim instance and
    floor), with its map topic and how many grids the bag holds on it, by sim instance and floor index."""
    counts = contents.counts()
    floors: dict[tuple[str, str], dict[str, Any]] = {}
    for item in contents.on(topics.MAP_INFO.resolved()):
        try:
            info = messages.decode(item.text(), messages.MapInfo)
        except UNREADABLE:
            continue  # counted as undecodable by episodes_of's caller
        if info.floor is None or (info.sim_instance, info.floor.floor_id) in floors:
            continue
        topic = topics.floor_map_topic(info.floor.floor_id).resolved()
        floors[(info.sim_instance, info.floor.floor_id)] = {
            "sim_instance": info.sim_instance, "house_id": info.house_id, "floor_id": info.floor.floor_id,
            "index": info.floor.index, "count": info.floor.count, "digest": info.digest,
            "topic": contents.recorded_name(topic),
            "grids": counts.get(topic, 0),
        }
    return sorted(floors.values(), key=lambda f: (f["sim_instance"], f["index"], f["floor_id"]))


def summarize(contents: BagContents) -> dict[str, Any]:
    """JSON-ready summary: storage, completeness, duration, counts per topic, one entry per episode,
    the announced building floors."""
    prophec = [name for name in contents.topic_types if topic_spec(name) is not None]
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
        "namespace": contents.namespace,
        "topics": {contents.recorded_name(name): {"type": contents.topic_types[name], "count": counts.get(name, 0)}
                   for name in contents.topic_types},
        "episodes": episodes,
        "floors": floors_of(contents),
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
    if summary["namespace"] != topics.ROOT_NAMESPACE:
        lines.append(f"namespace: {summary['namespace']} (topics recorded as {summary['namespace']}/prophec/...)")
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
    if summary["floors"]:
        lines.append(f"floors:    {len(summary['floors'])} announced by MapInfo")
        for floor in summary["floors"]:
            grids = f"{floor['grids']} grid(s)" if floor["grids"] else "grid NOT RECORDED"
            lines.append(f"  {floor['floor_id']} ({floor['index'] + 1}/{floor['count']}) of {floor['house_id']} from "
                         f"{floor['sim_instance']}: digest {floor['digest'][:12]}, {floor['topic']}: {grids}")
    lines.append("topics:")
    width = max((len(name) for name in summary["topics"]), default=0)
    for name, entry in summary["topics"].items():
        lines.append(f"  {name:<{width}}  {entry['count']:>6}  {entry['type']}")
    if summary["undecodable"]:
        lines.append(f"undecodable JSON messages (rejected by the contract): {summary['undecodable']}")
    return "\n".join(lines)
