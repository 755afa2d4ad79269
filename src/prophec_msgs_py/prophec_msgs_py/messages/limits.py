"""What the contract allows: schema id parts, size and count limits checked before and while parsing,
and the constrained field types (``Id``, ``Label``, ``Text``, ``Count``, ...) the messages declare.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import (
    Annotated,
)

from prophec_msgs_py.scene_graph import (
    Point,
)

#: Schema id prefix and the one wire version every message currently has.
SCHEMA_PREFIX = "prophec"


SCHEMA_VERSION = 1


#: One mebibyte / kibibyte (payload limits are in UTF-8 bytes).
MIB = 1024 * 1024
KIB = 1024

#: Largest scene-graph update (bytes). Largest real one: 18.5 KB (data-set snapshot, house 90, 60
#: nodes). Headroom for large buildings, measured: a synthetic 200-room / 2,000-furniture snapshot
#: (``planner_benchmark.synthetic_building(200, 2000)``, 4,201 nodes) is 1.57 MB, a 100-room building
#: with 20 furniture per room and ``near`` cliques 2.03 MB. The limit bounds what a flood of valid
#: snapshots can make a reader hold (limit x reader depth).
MAX_SCENE_GRAPH_UPDATE_BYTES = 4 * MIB
#: Largest leaf goal: its belief names every candidate leaf (2,200 leaves of a 200-room building: ~0.1 MB).
MAX_LEAF_GOAL_BYTES = 512 * KIB
#: Largest message of every other type: a few ids and labels (256 characters each) and at most one
#: reason (4,096 characters) plus an excerpt (512); 6 bytes per character at worst (JSON \u escapes)
#: is 33 KB. An observation's revealed ids are one container's contents (a room of the data set
#: reveals at most a few dozen ids).
MAX_SMALL_MESSAGE_BYTES = 64 * KIB

#: Payload limit per message name (UTF-8 bytes, checked before parsing, and by ``encode``).
MAX_PAYLOAD_BYTES_BY_MESSAGE: dict[str, int] = {
    "scene_graph_update": MAX_SCENE_GRAPH_UPDATE_BYTES,
    "leaf_goal": MAX_LEAF_GOAL_BYTES,
    "search_request": MAX_SMALL_MESSAGE_BYTES,
    "arrival": MAX_SMALL_MESSAGE_BYTES,
    "observation": MAX_SMALL_MESSAGE_BYTES,
    "episode_status": MAX_SMALL_MESSAGE_BYTES,
    "error_report": MAX_SMALL_MESSAGE_BYTES,
    "snapshot_request": MAX_SMALL_MESSAGE_BYTES,
    "cancel_request": MAX_SMALL_MESSAGE_BYTES,
    "map_info": MAX_SMALL_MESSAGE_BYTES,
    "goal_ack": MAX_SMALL_MESSAGE_BYTES,
}

#: Largest accepted payload of any type, in UTF-8 bytes (checked before the type is known).
MAX_PAYLOAD_BYTES = max(MAX_PAYLOAD_BYTES_BY_MESSAGE.values())


def max_payload_bytes(name: str) -> int:
    """The payload limit of message ``name``; a registered message without its own limit is a bug."""
    try:
        return MAX_PAYLOAD_BYTES_BY_MESSAGE[name]
    except KeyError:
        raise KeyError(f"message {name!r} has no payload limit in MAX_PAYLOAD_BYTES_BY_MESSAGE") from None


#: Most nodes in one scene-graph update (a synthetic 100-room / 2 000-leaf building uses ~2 100).
MAX_NODES = 20_000


#: Most edges in one scene-graph update (furniture ``near`` edges are cliques per room).
MAX_EDGES = 100_000


#: Deepest JSON nesting of arrays/objects (the deepest message needs 5: update/nodes/node/contour/point).
MAX_DEPTH = 16


#: Longest free-text string (reasons, topics), in characters.
MAX_STRING_LENGTH = 4096


#: Longest id (node ids, episode ids, house ids, node names), in characters.
MAX_ID_LENGTH = 256


#: Longest label (node type words, search targets), in characters.
MAX_LABEL_LENGTH = 256


#: Most vertices in a room contour, and most doorway points of a room (data set: at most 69 / 7).
MAX_POLYGON_POINTS = 4096


#: Most items in other sequences (revealed ids, first actions, best values, belief entries).
MAX_ITEMS = MAX_NODES


#: Longest payload excerpt an ``ErrorReport`` carries, in characters.
MAX_EXCERPT_CHARS = 512


#: How much of an offending value an error message quotes, in characters (keeps errors bounded).
MAX_QUOTED_CHARS = 80


#: |sum(belief) - 1| allowed in a ``LeafGoal`` (float summation over thousands of leaves).
BELIEF_SUM_TOLERANCE = 1e-6


#: Range of every wire integer unless a field says otherwise (what a ROS int64 holds).
INT64_MIN = -(2**63)


INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class Length:
    """Allowed length of a string (characters), sequence or mapping (items)."""

    min: int
    max: int
    limit_name: str


@dataclass(frozen=True)
class Bounds:
    """Allowed closed range of a number; ``None`` leaves a side open."""

    low: float | None = None
    high: float | None = None


_TEXT = Length(0, MAX_STRING_LENGTH, "MAX_STRING_LENGTH")


_ITEMS = Length(0, MAX_ITEMS, "MAX_ITEMS")


_INT64 = Bounds(INT64_MIN, INT64_MAX)


Id = Annotated[str, Length(1, MAX_ID_LENGTH, "MAX_ID_LENGTH")]


#: An id that may be empty (``SceneGraphUpdate.episode_id`` outside an episode).
MaybeId = Annotated[str, Length(0, MAX_ID_LENGTH, "MAX_ID_LENGTH")]


Label = Annotated[str, Length(1, MAX_LABEL_LENGTH, "MAX_LABEL_LENGTH")]


Text = Annotated[str, _TEXT]


Count = Annotated[int, Bounds(0, INT64_MAX)]


Seed = Annotated[int, Bounds(0, INT64_MAX)]


Seconds = Annotated[float, Bounds(0.0, None)]


Metres = Annotated[float, Bounds(0.0, None)]


Probability = Annotated[float, Bounds(0.0, 1.0)]


_PolygonPoints = Annotated[tuple[Point, ...], Length(0, MAX_POLYGON_POINTS, "MAX_POLYGON_POINTS")]
