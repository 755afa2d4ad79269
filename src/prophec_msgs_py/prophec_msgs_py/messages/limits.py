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


#: Largest accepted payload, in UTF-8 bytes (checked before parsing).
MAX_PAYLOAD_BYTES = 8 * 1024 * 1024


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
