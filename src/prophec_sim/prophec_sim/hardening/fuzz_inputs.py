"""The fuzzed inputs, as data: per subscribed topic, seeded generators of malformed and hostile
messages (random bytes, truncated and mutated JSON, wrong types, out-of-range numbers, unknown ids,
fields and schemas, huge arrays, deep nesting, oversized payloads, malformed CDR; malformed
occupancy grids for the map topic). On ``map_info`` the unknown ids are valid announcements by
foreign sim instances (random digests, or the real map's digest claimed by another instance); on
``goal_ack`` valid acknowledgements of unknown episodes, decisions and nodes. No ROS here:
``prophec_sim.hardening.fuzz`` publishes them.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from prophec_msgs_py.messages import MAX_DEPTH, MAX_ITEMS, MAX_NODES, MAX_PAYLOAD_BYTES
from prophec_msgs_py.messages.types import DIGEST_HEX_CHARS
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_msgs_py.topics import TopicSpec

from prophec_msgs_py import messages, topics

FUZZED_TOPICS: tuple[TopicSpec, ...] = (
    topics.MAP, topics.MAP_INFO, topics.ARRIVAL, topics.SNAPSHOT_REQUEST, topics.SCENE_GRAPH, topics.OBSERVATION,
    topics.LEAF_GOAL, topics.GOAL_ACK, topics.SEARCH_REQUEST,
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
    #: Digest of the real sim's map (``sim_identity.grid_digest``; '' = unknown): a foreign instance
    #: claiming it is the most plausible forged announcement.
    map_digest: str = ""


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
        if name == topics.MAP_INFO.name:
            return messages.MapInfo(sim_instance="fuzz-sim", house_id="fuzz-house", digest="0" * DIGEST_HEX_CHARS,
                                    width=10, height=10, resolution_m=0.05)
        if name == topics.GOAL_ACK.name:
            return messages.GoalAck(episode_id="fuzz-ack", decision_index=0, node_id="fuzz-node", path_length_m=1.5,
                                    expected_s=1.5)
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
        elif isinstance(base, messages.MapInfo):  # a valid announcement by a foreign sim instance
            digest = (ctx.map_digest if ctx.map_digest and self._int(0, 2)
                      else self.rng.bytes(DIGEST_HEX_CHARS // 2).hex())
            msg = replace(base, sim_instance=self._unknown_id(), house_id=ctx.house_id if self._int(0, 2)
                          else self._unknown_id(), digest=digest)
        elif isinstance(base, messages.GoalAck):
            msg = replace(base, episode_id=episode, decision_index=self._int(0, 10**6), node_id=self._unknown_id())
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
