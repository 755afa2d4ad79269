"""Fuzzed input on every topic the nodes subscribe to, at full rate, over DDS.

Why: the nodes' inputs cross process boundaries (and, with a real robot, machines); a malformed or
hostile message must be rejected, counted and reported, never crash a node, never change the
result of the next episode. For each subscribed topic this publishes ``--per-topic`` generated
messages as fast as the publisher goes: random bytes as strings, truncated and mutated valid JSON,
valid JSON with wrong types, out-of-range numbers, unknown ids, unknown fields and schemas, huge
arrays, deep nesting, oversized payloads, raw CDR that is malformed or carries invalid UTF-8; and
for the nav_msgs/OccupancyGrid map topic malformed grids (wrong data length, zero/huge dims,
zero/negative/non-finite resolution, non-finite origin, malformed CDR).

Rejections are counted twice: from each node's log ("rejected message on <topic>") and from a live
subscription to /prophec/errors in a separate thread (the topic is latched with depth 100 only, so a
late reader would miss most). Each node's parameter service is probed right after a burst (while it
drains its queue) and after it. A normal episode runs before the fuzzing (clean start) and after it;
both must equal the episode runner's.

Run: ``python -m prophec_sim.hardening.fuzz --per-topic 10000`` (prints the figures).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import struct
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from prophec_msgs_py import messages, topics
from prophec_msgs_py.messages import MAX_DEPTH, MAX_ITEMS, MAX_NODES, MAX_PAYLOAD_BYTES
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_msgs_py.topics import TopicSpec

log = logging.getLogger(__name__)

#: Which node subscribes to which topic (every subscription of the three nodes).
SUBSCRIBERS: Mapping[str, tuple[str, ...]] = {
    topics.SEARCH_REQUEST.name: (topics.SIM_NODE, topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.ARRIVAL.name: (topics.SIM_NODE,),
    topics.SNAPSHOT_REQUEST.name: (topics.SIM_NODE,),
    topics.MAP.name: (topics.EXECUTOR_NODE,),
    topics.SCENE_GRAPH.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.OBSERVATION.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.LEAF_GOAL.name: (topics.EXECUTOR_NODE,),
}
FUZZED_TOPICS: tuple[TopicSpec, ...] = (
    topics.MAP, topics.ARRIVAL, topics.SNAPSHOT_REQUEST, topics.SCENE_GRAPH, topics.OBSERVATION,
    topics.LEAF_GOAL, topics.SEARCH_REQUEST,
)

#: Share of each kind of generated JSON-topic message (normalised).
PAYLOAD_KIND_WEIGHTS: Mapping[str, float] = {
    "random_bytes": 10, "random_text": 7, "truncated": 12, "mutated": 15, "wrong_type": 14,
    "out_of_range": 10, "unknown_ids": 8, "unknown_field": 3, "wrong_schema": 4, "not_an_object": 3,
    "huge_array": 2, "deep_nesting": 4, "oversize": 0.3, "raw_cdr": 3, "raw_bad_utf8": 4.7,
}
#: Share of each kind of malformed map.
MAP_KIND_WEIGHTS: Mapping[str, float] = {
    "wrong_length": 30, "zero_dims": 10, "huge_dims": 15, "bad_resolution": 25, "bad_origin": 10, "raw_cdr": 10,
}
#: Kinds that never reach the node's Python code: Fast DDS drops malformed CDR (logged by rcutils).
DROPPED_BY_RMW = frozenset({"raw_cdr"})
#: Longest random string / byte run (characters).
RANDOM_TEXT_MAX = 400
#: Items of an over-limit array (just above the codec's MAX_ITEMS / MAX_NODES).
HUGE_ITEMS = max(MAX_ITEMS, MAX_NODES) + 1
#: Deepest generated nesting (the codec's pre-scan must reject it in linear time).
DEEP_NESTING_MAX = 200_000
#: Largest malformed map side (cells) for wrong-length data.
MAP_SIDE_MAX = 400
#: Encapsulation header of little-endian plain CDR (what rmw_fastrtps writes).
CDR_HEADER = b"\x00\x01\x00\x00"

#: Subscription depth of the live error counter: deeper than any burst of reports it must absorb.
COUNTER_DEPTH = 20_000
#: A burst counts as drained once no node logged a new rejection for this long (s).
QUIET_S = 2.0
#: Longest wait for a node to drain its queue after a burst (s).
DRAIN_TIMEOUT_S = 300.0
#: Bound for a parameter-service answer (s): "the node stays responsive".
SERVICE_TIMEOUT_S = 30.0
#: Executor goal_wait_s during fuzzing: well-formed goals it cannot judge are dropped (and reported) this fast.
FUZZ_GOAL_WAIT_S = 2.0

REJECTION_RE = re.compile(rb"rejected message on (/[^\s:]+):")
CRASH_RE = re.compile(rb"Traceback \(most recent call last\)")


# -- generation (plain Python, no rclpy) ------------------------------------------------------------


@dataclass(frozen=True)
class FuzzItem:
    """One generated message: ``text`` for std_msgs/String, ``raw`` serialized bytes, or ``grid`` fields."""

    kind: str
    text: str | None = None
    raw: bytes | None = None
    grid: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class FuzzContext:
    """What the generator knows about the running suite (for plausible unknown ids)."""

    house_id: str
    current_episode: str
    node_ids: tuple[str, ...]


def _cdr_string(payload: bytes) -> bytes:
    """Serialized std_msgs/String whose data is ``payload`` (no NUL inside: rclpy stops at the first)."""
    payload = payload.replace(b"\x00", b"\x01")
    return CDR_HEADER + struct.pack("<I", len(payload) + 1) + payload + b"\x00"


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[tuple[Any, ...], Any]]:
    """Every (path, value) below a JSON-ready value, containers included (the root excluded)."""
    if isinstance(value, dict):
        for key, item in value.items():
            if prefix == () and key == "schema":
                continue
            yield (*prefix, key), item
            yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield (*prefix, i), item
            yield from _paths(item, (*prefix, i))


def _set(root: Any, path: tuple[Any, ...], value: Any) -> None:
    target = root
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


def _copy_json(value: Any) -> Any:
    """Copy of a JSON-ready value (faster than deepcopy, and only dict/list/scalars occur)."""
    if isinstance(value, dict):
        return {k: _copy_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy_json(v) for v in value]
    return value


#: Placeholder replaced by a raw JSON token that json.dumps cannot write (NaN, 1e999, 10**400).
_TOKEN = "__FUZZ_TOKEN__"
_OUT_OF_RANGE_TOKENS = (
    "-1", "-1e308", "1e308", str(2**63), str(2**64), str(-(2**63) - 1), "1e999", "-1e999", "NaN",
    "Infinity", "-Infinity", "1" * 400, "1" * 5000, "-0.0", "1e-400", "0.5", "true",
)


class PayloadFuzzer:
    """Seeded generator of malformed, hostile or semantically wrong payloads for one JSON topic."""

    def __init__(self, topic: str, rng: np.random.Generator, context: FuzzContext) -> None:
        self.topic = topic
        self.rng = rng
        self.context = context
        self.base = self._base_message()
        self.base_text = messages.encode(self.base)
        self.base_wire = json.loads(self.base_text)
        self._paths = [p for p, _ in _paths(self.base_wire)]
        self._numeric = [p for p, v in _paths(self.base_wire) if type(v) in (int, float)]
        kinds = list(PAYLOAD_KIND_WEIGHTS)
        weights = np.array([PAYLOAD_KIND_WEIGHTS[k] for k in kinds], dtype=float)
        self.kinds, self.weights = kinds, weights / weights.sum()
        self._oversize: str | None = None
        self._huge: list[str] = []

    # -- base messages (valid, but naming nothing that exists: a node accepting one changes nothing) --

    def _base_message(self) -> messages.Message:
        name = self.topic
        if name == topics.SEARCH_REQUEST.name:
            return messages.SearchRequest(episode_id="fuzz-request", target="book", method=Method.RANDOM,
                                          scenario=Scenario.PARTIALLY_OBSERVED, start_room="fuzz-no-such-room",
                                          planner=PlannerConfig(seed=1))
        if name == topics.ARRIVAL.name:
            return messages.Arrival(episode_id="fuzz-arrival", decision_index=0, node_id="fuzz-node", path_length_m=1.5)
        if name == topics.SNAPSHOT_REQUEST.name:
            return messages.SnapshotRequest(requester="fuzz", reason="fuzzing")
        if name == topics.SCENE_GRAPH.name:
            from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation

            nodes = (Node("fuzz-room", NodeClass.ROOM, "kitchen", (1.0, 2.0), contour=((0.0, 0.0), (2.0, 0.0), (2.0, 3.0))),
                     Node("fuzz-table", NodeClass.FURNITURE, "table", (1.5, 2.5), approach=(1.2, 2.2)))
            return messages.SceneGraphUpdate(kind=messages.UpdateKind.SNAPSHOT, seq=0, house_id="fuzz-house",
                                             episode_id="fuzz-graph", nodes=nodes,
                                             edges=(Edge("fuzz-room", "fuzz-table", Relation.CONTAINS),))
        if name == topics.OBSERVATION.name:
            return messages.Observation(episode_id="fuzz-observation", decision_index=0, node_reached="fuzz-node",
                                        found=False, revealed_node_ids=("fuzz-a", "fuzz-b"), path_length_m=2.0,
                                        graph_seq=1)
        if name == topics.LEAF_GOAL.name:
            return messages.LeafGoal(episode_id="fuzz-goal", decision_index=0, node_id="fuzz-node", position=(1.0, 1.0),
                                     method=Method.RANDOM, belief={"fuzz-node": 0.5, "fuzz-other": 0.5},
                                     first_actions=("fuzz-node",), best_values=(1.0,), planning_time_s=0.01, seed=5)
        raise ValueError(f"no base message for topic {name!r}")

    # -- helpers ----------------------------------------------------------------------------------

    def _int(self, low: int, high: int) -> int:
        return int(self.rng.integers(low, high))

    def _random_text(self, size: int) -> str:
        # Code points of every plane except surrogates (a Python str with lone surrogates cannot be published).
        points = self.rng.integers(0, 0x10FFFF, size=size)
        points = np.where((points >= 0xD800) & (points <= 0xDFFF), points - 0x800, points)
        return "".join(map(chr, points.tolist()))

    def _random_json(self, depth: int = 0) -> Any:
        choice = self._int(0, 9 if depth < 3 else 6)
        if choice == 0:
            return None
        if choice == 1:
            return bool(self._int(0, 2))
        if choice == 2:
            return int(self.rng.integers(-(2**62), 2**62))
        if choice == 3:
            return float(self.rng.normal(0, 1e6))
        if choice in (4, 5):
            return self._random_text(self._int(0, 20))
        if choice in (6, 7):
            return [self._random_json(depth + 1) for _ in range(self._int(0, 4))]
        return {self._random_text(self._int(0, 8)): self._random_json(depth + 1) for _ in range(self._int(0, 4))}

    def _dumps(self, wire: Any, token: str | None = None) -> str:
        text = json.dumps(wire, ensure_ascii=False, separators=(",", ":"))
        return text.replace(json.dumps(_TOKEN), token) if token is not None else text

    def _nested(self, depth: int) -> Any:
        value: Any = 0
        for i in range(depth):
            value = [value] if i % 2 else {"k": value}
        return value

    # -- kinds --------------------------------------------------------------------------------------

    def next(self) -> FuzzItem:
        kind = str(self.rng.choice(self.kinds, p=self.weights))
        return getattr(self, f"_gen_{kind}")(kind)

    def _gen_random_bytes(self, kind: str) -> FuzzItem:
        data = self.rng.bytes(self._int(0, RANDOM_TEXT_MAX))
        text = data.decode("latin-1") if self._int(0, 2) else data.decode("utf-8", errors="replace")
        return FuzzItem(kind, text=text)

    def _gen_random_text(self, kind: str) -> FuzzItem:
        return FuzzItem(kind, text=self._random_text(self._int(0, RANDOM_TEXT_MAX)))

    def _gen_truncated(self, kind: str) -> FuzzItem:
        return FuzzItem(kind, text=self.base_text[: self._int(0, len(self.base_text))])

    def _gen_mutated(self, kind: str) -> FuzzItem:
        text = self.base_text
        for _ in range(self._int(1, 5)):
            at = self._int(0, len(text) + 1)
            op = self._int(0, 3)
            chars = self._random_text(self._int(1, 3)) if self._int(0, 2) else str(self.rng.choice(list('{}[]":,0-e.\\')))
            if op == 0:
                text = text[:at] + text[at + len(chars):]
            elif op == 1:
                text = text[:at] + chars + text[at:]
            else:
                text = text[:at] + chars + text[at + len(chars):]
        return FuzzItem(kind, text=text)

    def _gen_wrong_type(self, kind: str) -> FuzzItem:
        wire = _copy_json(self.base_wire)
        path = self._paths[self._int(0, len(self._paths))]
        _set(wire, path, self._random_json())
        return FuzzItem(kind, text=self._dumps(wire))

    def _gen_out_of_range(self, kind: str) -> FuzzItem:
        wire = _copy_json(self.base_wire)
        if not self._numeric:
            return self._gen_wrong_type(kind)
        _set(wire, self._numeric[self._int(0, len(self._numeric))], _TOKEN)
        token = _OUT_OF_RANGE_TOKENS[self._int(0, len(_OUT_OF_RANGE_TOKENS))]
        return FuzzItem(kind, text=self._dumps(wire, token))

    def _unknown_id(self) -> str:
        return f"fuzz-{self._int(0, 10**9)}"

    def _gen_unknown_ids(self, kind: str) -> FuzzItem:
        """Well-formed messages naming unknown episodes, nodes or decisions (semantic rejections)."""
        ctx, base = self.context, self.base
        current = ctx.current_episode or self._unknown_id()
        episode = current if self._int(0, 2) else self._unknown_id()
        msg: messages.Message
        if isinstance(base, messages.SearchRequest):
            msg = replace(base, episode_id=self._unknown_id(), start_room=self._unknown_id())
        elif isinstance(base, messages.Arrival):
            msg = replace(base, episode_id=episode, decision_index=self._int(0, 10**6), node_id=self._unknown_id())
        elif isinstance(base, messages.SceneGraphUpdate):
            if self._int(0, 2):  # a delta of the current episode after a gap: reported, a snapshot is requested
                msg = replace(base, kind=messages.UpdateKind.DELTA, seq=self._int(10**6, 10**9),
                              house_id=ctx.house_id, episode_id=current)
            else:  # a delta of the current episode whose edge names an unknown node
                from prophec_msgs_py.scene_graph import Edge, Relation

                msg = replace(base, kind=messages.UpdateKind.DELTA, seq=self._int(10**6, 10**9), nodes=(),
                              house_id=ctx.house_id, episode_id=current,
                              edges=(Edge(self._unknown_id(), self._unknown_id(), Relation.NEAR),))
        elif isinstance(base, messages.Observation):
            msg = replace(base, episode_id=episode, decision_index=self._int(0, 10**6), node_reached=self._unknown_id())
        elif isinstance(base, messages.LeafGoal):
            node = self._unknown_id()
            msg = replace(base, episode_id=episode, decision_index=self._int(0, 10**6), node_id=node,
                          belief={node: 1.0}, first_actions=(), best_values=())
        else:  # a snapshot request is valid whatever it says: an unknown schema version instead
            return self._gen_wrong_schema(kind)
        return FuzzItem(kind, text=messages.encode(msg))

    def _gen_unknown_field(self, kind: str) -> FuzzItem:
        wire = _copy_json(self.base_wire)
        dicts = [p for p, v in _paths(wire) if isinstance(v, dict)]
        where: dict[str, Any] = wire
        if dicts and self._int(0, 2):
            where = wire
            for key in dicts[self._int(0, len(dicts))]:
                where = where[key]
        where[self._random_text(self._int(1, 10)) + "_x"] = self._random_json()
        return FuzzItem(kind, text=self._dumps(wire))

    def _gen_wrong_schema(self, kind: str) -> FuzzItem:
        wire = _copy_json(self.base_wire)
        choice = self._int(0, 5)
        if choice == 0:
            wire["schema"] = wire["schema"].rsplit("/", 1)[0] + f"/{self._int(2, 10**6)}"
        elif choice == 1:
            other = sorted(messages.MESSAGE_TYPES)
            wire["schema"] = other[self._int(0, len(other))]
        elif choice == 2:
            wire["schema"] = "prophec/" + self._random_text(self._int(0, 12)) + "/1"
        elif choice == 3:
            del wire["schema"]
        else:
            wire["schema"] = self._random_json()
        return FuzzItem(kind, text=self._dumps(wire))

    def _gen_not_an_object(self, kind: str) -> FuzzItem:
        value = self._random_json()
        while isinstance(value, dict):
            value = self._random_json()
        return FuzzItem(kind, text=json.dumps(value, ensure_ascii=False))

    def _gen_huge_array(self, kind: str) -> FuzzItem:
        """An over-limit array in a list field (or any field): rejected after parsing, by length."""
        if len(self._huge) < 4:  # a few distinct huge payloads, reused with a fresh id (cheap to generate)
            wire = _copy_json(self.base_wire)
            lists = [p for p, v in _paths(wire) if isinstance(v, list)]
            path = lists[self._int(0, len(lists))] if lists and self._int(0, 2) else self._paths[0]
            item: Any = "x" if self._int(0, 2) else 0
            _set(wire, path, [item] * HUGE_ITEMS)
            self._huge.append(self._dumps(wire))
        text = self._huge[self._int(0, len(self._huge))]
        return FuzzItem(kind, text=text.replace('"fuzz-', f'"fuzz{self._int(0, 10**6)}-', 1))

    def _gen_deep_nesting(self, kind: str) -> FuzzItem:
        choice = self._int(0, 4)
        depth = self._int(MAX_DEPTH + 1, DEEP_NESTING_MAX)
        if choice == 0:
            return FuzzItem(kind, text="[" * depth)
        if choice == 1:
            return FuzzItem(kind, text='{"a":' * depth + "0" + "}" * depth)
        wire = _copy_json(self.base_wire)
        path = self._paths[self._int(0, len(self._paths))]
        within = self._int(1, MAX_DEPTH) if choice == 3 else self._int(MAX_DEPTH + 1, 4 * MAX_DEPTH)
        _set(wire, path, self._nested(within))  # choice 3: nesting within the limit, wrong shape
        return FuzzItem(kind, text=self._dumps(wire))

    def _gen_oversize(self, kind: str) -> FuzzItem:
        if self._oversize is None:
            wire = _copy_json(self.base_wire)
            strings = [p for p, v in _paths(wire) if isinstance(v, str)]
            _set(wire, strings[0], _TOKEN)
            self._oversize = self._dumps(wire, '"' + "x" * (MAX_PAYLOAD_BYTES + 1) + '"')
        return FuzzItem(kind, text=self._oversize)

    def _gen_raw_cdr(self, kind: str) -> FuzzItem:
        """Malformed serialization: dropped by Fast DDS before rclpy (never reaches the node's code)."""
        choice = self._int(0, 3)
        if choice == 0:
            raw = self.rng.bytes(self._int(0, 64))
        elif choice == 1:  # a length prefix far beyond the data
            raw = CDR_HEADER + struct.pack("<I", self._int(1000, 2**32)) + self.rng.bytes(self._int(0, 16))
        else:
            raw = CDR_HEADER + self.rng.bytes(self._int(0, 3))
        return FuzzItem(kind, raw=raw)

    def _gen_raw_bad_utf8(self, kind: str) -> FuzzItem:
        """Well-formed CDR carrying invalid UTF-8 (rclpy decodes it with replacement characters)."""
        base = self.base_text.encode("utf-8")
        if self._int(0, 2):
            at = self._int(0, len(base))
            payload = base[:at] + bytes([0xC0 | self._int(0, 2), 0xFF, 0xFE]) + base[at:]
        else:
            payload = self.rng.bytes(self._int(1, RANDOM_TEXT_MAX))
        return FuzzItem(kind, raw=_cdr_string(payload))


class MapFuzzer:
    """Seeded generator of malformed nav_msgs/OccupancyGrid messages (as field mappings or raw CDR)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        kinds = list(MAP_KIND_WEIGHTS)
        weights = np.array([MAP_KIND_WEIGHTS[k] for k in kinds], dtype=float)
        self.kinds, self.weights = kinds, weights / weights.sum()

    def _int(self, low: int, high: int) -> int:
        return int(self.rng.integers(low, high))

    def _grid(self, width: int, height: int, cells: int, resolution: float = 0.05,
              origin: tuple[float, float] = (0.0, 0.0)) -> dict[str, Any]:
        data = self.rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=cells).tobytes()
        return {"width": width, "height": height, "resolution": resolution, "origin": origin, "data": data}

    def next(self) -> FuzzItem:
        kind = str(self.rng.choice(self.kinds, p=self.weights))
        side_w, side_h = self._int(1, MAP_SIDE_MAX), self._int(1, MAP_SIDE_MAX)
        if kind == "wrong_length":
            cells = self._int(0, 2 * side_w * side_h)
            if cells == side_w * side_h:
                cells += 1
            return FuzzItem(kind, grid=self._grid(side_w, side_h, cells))
        if kind == "zero_dims":
            width, height = (0, side_h) if self._int(0, 2) else (side_w, 0)
            return FuzzItem(kind, grid=self._grid(width, height, self._int(0, 100)))
        if kind == "huge_dims":
            width = (2**32 - 1) if self._int(0, 2) else self._int(2**16, 2**32)
            return FuzzItem(kind, grid=self._grid(width, self._int(2**16, 2**32), self._int(0, 1000)))
        if kind == "bad_resolution":
            resolution = float(self.rng.choice([0.0, -0.0, -0.05, -1e30, math.nan, math.inf, -math.inf]))
            return FuzzItem(kind, grid=self._grid(side_w, side_h, side_w * side_h, resolution=resolution))
        if kind == "bad_origin":
            bad = float(self.rng.choice([math.nan, math.inf, -math.inf]))
            origin = (bad, 0.0) if self._int(0, 2) else (0.0, bad)
            return FuzzItem(kind, grid=self._grid(side_w, side_h, side_w * side_h, origin=origin))
        return FuzzItem(kind, raw=self.rng.bytes(self._int(0, 80)))


def iterate(topic: str, count: int, seed: int, context: FuzzContext) -> Iterator[FuzzItem]:
    """``count`` fuzz items for ``topic``, reproducible from ``seed`` (generated lazily)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, sum(topic.encode())]))
    fuzzer: Any = MapFuzzer(rng) if topic == topics.MAP.name else PayloadFuzzer(topic, rng, context)
    for _ in range(count):
        yield fuzzer.next()


def generate(topic: str, count: int, seed: int, context: FuzzContext) -> list[FuzzItem]:
    """``count`` fuzz items for ``topic`` as a list (tests of the generator)."""
    return list(iterate(topic, count, seed, context))


def _size(item: FuzzItem) -> int:
    if item.raw is not None:
        return len(item.raw)
    if item.grid is not None:
        return len(item.grid["data"])
    return len((item.text or "").encode("utf-8", "replace"))


# -- counting -----------------------------------------------------------------------------------


class ErrorCounter:
    """Counts ErrorReports on /prophec/errors by (node, topic), from a private context in a thread."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from prophec_msgs_py.ros_adapter import make_subscription

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("prophec_fuzz_error_counter", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.counts: Counter[tuple[str, str]] = Counter()
        self.undecodable = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        make_subscription(self.node, topics.ERRORS, self._on_error, min_depth=COUNTER_DEPTH)
        self._thread = threading.Thread(target=self._spin, name="error-counter", daemon=True)
        self._thread.start()

    def _on_error(self, msg: Any) -> None:
        try:
            report = messages.decode(msg.data, messages.ErrorReport)
        except messages.MessageError:
            with self._lock:
                self.undecodable += 1
            return
        with self._lock:
            self.counts[(report.node, report.topic)] += 1

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def snapshot(self) -> Counter[tuple[str, str]]:
        with self._lock:
            return Counter(self.counts)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class LogTail:
    """Counts the rejections a node logged (``rejected message on <topic>``) by reading its log file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0
        self.counts: Counter[str] = Counter()
        self.crashes = 0
        self._rest = b""

    def update(self) -> Counter[str]:
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self.offset)
                chunk = handle.read()
        except OSError:
            return Counter(self.counts)
        self.offset += len(chunk)
        data = self._rest + chunk
        cut = data.rfind(b"\n") + 1
        complete, self._rest = data[:cut], data[cut:]
        for match in REJECTION_RE.finditer(complete):
            self.counts[match.group(1).decode("ascii", errors="replace")] += 1
        self.crashes += len(CRASH_RE.findall(complete))
        return Counter(self.counts)


# -- responsiveness ------------------------------------------------------------------------------


def parameter_latency_s(monitor: Any, node_name: str, timeout_s: float = SERVICE_TIMEOUT_S) -> float | None:
    """Seconds until ``/<node>/get_parameters`` answers (None: no answer within ``timeout_s``)."""
    from rcl_interfaces.srv import GetParameters

    client = monitor.node.create_client(GetParameters, f"/{node_name}/get_parameters")
    try:
        started = time.monotonic()
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        request = GetParameters.Request()
        request.names = ["use_sim_time"]
        future = client.call_async(request)
        end = started + timeout_s
        while not future.done() and time.monotonic() < end:
            monitor.executor.spin_once(timeout_sec=0.02)
        return time.monotonic() - started if future.done() else None
    finally:
        monitor.node.destroy_client(client)


# -- the fuzz run -------------------------------------------------------------------------------


@dataclass
class TopicFigures:
    topic: str
    sent: int = 0
    dropped_by_rmw: int = 0  # malformed CDR sent (Fast DDS drops it: no rejection expected)
    kinds: Counter[str] = field(default_factory=Counter)
    bytes_sent: int = 0
    generate_s: float = 0.0
    publish_s: float = 0.0
    drain_s: float = 0.0
    logged: dict[str, int] = field(default_factory=dict)  # node -> rejections on this topic (log)
    live: dict[str, int] = field(default_factory=dict)  # node -> ErrorReports on this topic (live subscription)
    other_reports: dict[str, int] = field(default_factory=dict)  # "node@topic" -> reports on other topics
    latency_busy_s: dict[str, float | None] = field(default_factory=dict)
    latency_idle_s: dict[str, float | None] = field(default_factory=dict)
    running: dict[str, bool] = field(default_factory=dict)

    @property
    def rate_per_s(self) -> float:
        return self.sent / self.publish_s if self.publish_s > 0 else math.inf

    def line(self) -> str:
        nodes = ", ".join(
            f"{n}: {self.logged.get(n, 0)} logged / {self.live.get(n, 0)} live, "
            f"param service {_ms(self.latency_busy_s.get(n))} busy / {_ms(self.latency_idle_s.get(n))} idle"
            for n in SUBSCRIBERS[self.topic]
        )
        extra = f"; reports on other topics {self.other_reports}" if self.other_reports else ""
        return (f"{self.topic}: sent {self.sent} ({self.dropped_by_rmw} malformed CDR), "
                f"{self.bytes_sent / 1e6:.1f} MB in {self.publish_s + self.generate_s:.2f} s = {self.rate_per_s:,.0f} msg/s "
                f"(publish calls {self.publish_s:.2f} s); "
                f"drained in {self.drain_s:.1f} s; {nodes}{extra}")


def _ms(value: float | None) -> str:
    return "NO ANSWER" if value is None else f"{1000 * value:.0f} ms"


@dataclass
class FuzzReport:
    per_topic: list[TopicFigures]
    before: Any  # EpisodeOutcome of the clean-start episode
    after: Any  # EpisodeOutcome of the episode after fuzzing
    same_goals: bool
    peak_rss_bytes: dict[str, int]
    rss_before_bytes: dict[str, int]  # after the clean-start episode, before fuzzing
    rss_after_bytes: dict[str, int]  # after the episode that follows the fuzzing (retained memory)
    crashes: dict[str, int]
    running: dict[str, bool]
    undecodable_reports: int

    def lines(self) -> list[str]:
        from prophec_sim.hardening.long_run import mib

        out = [t.line() for t in self.per_topic]
        total = sum(t.sent for t in self.per_topic)
        logged = sum(sum(t.logged.values()) for t in self.per_topic)
        live = sum(sum(t.live.values()) for t in self.per_topic)
        out.append(f"total: {total} messages sent, {logged} rejections logged by the nodes, "
                   f"{live} ErrorReports received live ({self.undecodable_reports} undecodable)")
        for name, outcome in (("before fuzzing (clean start)", self.before), ("after fuzzing", self.after)):
            verdict = "identical to the runner" if outcome.correct else f"MISMATCH: {'; '.join(outcome.mismatches)}"
            out.append(f"episode {name}: {outcome.state.value if outcome.state else 'TIMEOUT'}, "
                       f"{outcome.decisions} decisions, {outcome.elapsed_s:.2f} s, {verdict}")
        out.append(f"goals after fuzzing equal the clean start's: {self.same_goals}")
        out.append("peak RSS (VmHWM): " + ", ".join(f"{n} {mib(b):.1f} MiB" for n, b in self.peak_rss_bytes.items()))
        out.append("RSS before -> after fuzzing: " + ", ".join(
            f"{n} {mib(self.rss_before_bytes.get(n, 0)):.1f} -> {mib(b):.1f} MiB" for n, b in self.rss_after_bytes.items()))
        out.append(f"tracebacks in node logs: {self.crashes}; nodes running: {self.running}")
        return out


def _publisher(monitor: Any, topic: TopicSpec) -> Any:
    from prophec_msgs_py.ros_adapter import make_publisher

    return make_publisher(monitor.node, topic)


def _grid_msg(fields_: Mapping[str, Any]) -> Any:
    import array

    from nav_msgs.msg import OccupancyGrid as GridMsg

    msg = GridMsg()
    msg.header.frame_id = topics.MAP_FRAME_ID
    msg.info.width = int(fields_["width"])
    msg.info.height = int(fields_["height"])
    msg.info.resolution = float(fields_["resolution"])
    msg.info.origin.position.x = float(fields_["origin"][0])
    msg.info.origin.position.y = float(fields_["origin"][1])
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", fields_["data"])
    return msg


def _ros_message(topic: TopicSpec, item: FuzzItem) -> Any:
    """The object to publish: raw bytes, a String, or a GridMsg."""
    if item.raw is not None:
        return item.raw
    if item.grid is not None:
        return _grid_msg(item.grid)
    from std_msgs.msg import String

    msg = String()
    msg.data = item.text or ""
    return msg


def fuzz_topic(session: Any, counter: ErrorCounter, tails: Mapping[str, LogTail], topic: TopicSpec,
               count: int, seed: int, context: FuzzContext) -> TopicFigures:
    """Flood ``topic`` with ``count`` generated messages, wait for the nodes to drain, count and probe."""
    figures = TopicFigures(topic.name)
    live_before = counter.snapshot()
    logged_before = {name: tail.update() for name, tail in tails.items()}
    monitor = session.monitor
    publisher = _publisher(monitor, topic)
    subscribers = len(SUBSCRIBERS[topic.name])
    monitor.spin_until(lambda: publisher.get_subscription_count() >= subscribers, 30.0)
    started = time.monotonic()
    for item in iterate(topic.name, count, seed, context):
        msg = _ros_message(topic, item)  # generated on the fly: maps would not fit in memory all at once
        figures.kinds[item.kind] += 1
        figures.dropped_by_rmw += item.kind in DROPPED_BY_RMW
        figures.bytes_sent += _size(item)
        sent_at = time.monotonic()
        publisher.publish(msg)
        figures.publish_s += time.monotonic() - sent_at
        figures.sent += 1
    figures.generate_s = time.monotonic() - started - figures.publish_s
    for name in SUBSCRIBERS[topic.name]:
        figures.latency_busy_s[name] = parameter_latency_s(monitor, name)
    # Drain: until no node logs a new rejection for QUIET_S (goals that wait are dropped after goal_wait_s).
    quiet_needed = QUIET_S + (FUZZ_GOAL_WAIT_S if topic.name == topics.LEAF_GOAL.name else 0.0)
    last = {name: tail.update() for name, tail in tails.items()}
    last_change = time.monotonic()
    while time.monotonic() - last_change < quiet_needed and time.monotonic() - started < DRAIN_TIMEOUT_S:
        monitor.spin_for(0.25)
        now = {name: tail.update() for name, tail in tails.items()}
        if now != last:
            last, last_change = now, time.monotonic()
    figures.drain_s = last_change - started
    monitor.spin_for(0.5)  # the last ErrorReports are in flight
    live_after = counter.snapshot()
    for name, tail in tails.items():
        counts = tail.update()
        figures.logged[name] = counts[topic.name] - logged_before[name][topic.name]
        figures.live[name] = live_after[(name, topic.name)] - live_before[(name, topic.name)]
        for other in counts:
            delta = counts[other] - logged_before[name][other]
            if other != topic.name and delta:
                figures.other_reports[f"{name}@{other}"] = delta
    for name in SUBSCRIBERS[topic.name]:
        figures.latency_idle_s[name] = parameter_latency_s(monitor, name)
    monitor.node.destroy_publisher(publisher)  # its latched fuzz sample goes with it
    figures.running = session.running()
    return figures


def normal_request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target="book", method=Method.PROPHEC_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0",
                                  planner=PlannerConfig(seed=3))


def run_fuzz(session: Any, per_topic: int, seed: int,
             fuzzed: Sequence[TopicSpec] = FUZZED_TOPICS,
             on_topic: Callable[[TopicFigures], None] | None = None) -> FuzzReport:
    """Episode on a clean start, every topic fuzzed, episode again; ``session`` is started and ready."""
    from prophec_sim.hardening.long_run import peak_rss_bytes
    from prophec_sim.suite import distinct_by_index

    counter = ErrorCounter()
    try:
        before = session.run_episode(normal_request("fuzz-before"))
        goals_before = [g.node_id for g in distinct_by_index(
            session.monitor.of(topics.LEAF_GOAL, messages.LeafGoal, "fuzz-before")).values()]
        session.forget()
        rss_before = {name: sample.rss_bytes for name, sample in session.samples().items()}
        tails = {name: LogTail(proc.log_path) for name, proc in session.processes.items()}
        context = FuzzContext(session.house.id, "fuzz-before", tuple(session.house.graph.nodes))
        per: list[TopicFigures] = []
        for topic in fuzzed:
            figures = fuzz_topic(session, counter, tails, topic, per_topic, seed, context)
            per.append(figures)
            session.forget()
            if on_topic is not None:
                on_topic(figures)
            if not all(figures.running.values()):
                break
        after = session.run_episode(normal_request("fuzz-after"))
        goals_after = [g.node_id for g in distinct_by_index(
            session.monitor.of(topics.LEAF_GOAL, messages.LeafGoal, "fuzz-after")).values()]
        for tail in tails.values():
            tail.update()
        return FuzzReport(
            per_topic=per, before=before, after=after, same_goals=goals_before == goals_after,
            peak_rss_bytes={name: peak_rss_bytes(pid) for name, pid in session.pids().items()},
            rss_before_bytes=rss_before,
            rss_after_bytes={name: sample.rss_bytes for name, sample in session.samples().items()},
            crashes={name: tail.crashes for name, tail in tails.items()},
            running=session.running(), undecodable_reports=counter.undecodable,
        )
    finally:
        counter.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-topic", type=int, default=10_000, help="messages per fuzzed topic")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--out", type=Path, default=None, help="folder for node logs (default: a temp folder)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from prophec_sim.hardening.long_run import SuiteSession
    from prophec_sim.ros_env import claim_domain, private_ros_environment

    out = args.out or Path(tempfile.mkdtemp(prefix="prophec-fuzz-"))
    domain, _lock = claim_domain()
    private_ros_environment(domain, out / "ros_log")
    session = SuiteSession(out / "node_logs", executor_params={"goal_wait_s": FUZZ_GOAL_WAIT_S},
                           monitor_name="prophec_fuzzer")
    try:
        session.start()
        if not session.wait_ready():
            print("nodes did not come up\n" + session.logs())
            return 1
        print(f"fuzzing on domain {domain}: {args.per_topic} messages per topic, seed {args.seed}, logs in {out}",
              flush=True)
        started = time.monotonic()
        report = run_fuzz(session, args.per_topic, args.seed,
                          on_topic=lambda f: print(f.line() + f"\n    kinds: {dict(f.kinds)}", flush=True))
        print(f"\nfuzz run: {time.monotonic() - started:.1f} s wall")
        for line in report.lines():
            print(line)
        ok = (report.before.correct and report.after.correct and all(report.running.values())
              and not any(report.crashes.values()))
        return 0 if ok else 1
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
