"""The header of a scene-graph update (kind, seq, house, episode, sim instance), read without parsing
its nodes and edges.

Why: a snapshot of a large building is megabytes of JSON (the flood's: 4,366 nodes, 4 MiB) and takes
about 0.3 s to parse and validate at load 10 on 2 cores (more on a busier machine). A receiver that gets a flood of them for an
episode it is not running only needs to know whose they are and which version they carry, to buffer
them or drop the ones a newer snapshot supersedes: parsing fifty of them delays the next episode by
tens of seconds. ``encode`` writes the header fields first, in declaration order, before ``nodes``; a
payload whose text starts that way has its header read from that prefix alone (microseconds).

Exactness: the prefix is validated by the codec itself (the header with empty ``nodes`` and
``edges``), and it must hold every header field, in ``encode``'s order, each once. A valid payload
cannot repeat a key after them (``decode`` rejects repeated keys), so for every payload ``decode``
accepts, ``peek_header`` gives the header ``decode`` gives (``test_update_header`` compares them).
Anything else (another key order, a payload cut short, a header field the codec refuses) gives None,
and the caller parses the payload in full, as it would without this shortcut. A payload that is
malformed after its header is only found out when it is parsed: a receiver that drops one unparsed
(superseded) drops it unreported.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from prophec_msgs_py.messages import codec
from prophec_msgs_py.messages.limits import MAX_ID_LENGTH
from prophec_msgs_py.messages.types import SceneGraphUpdate, UpdateKind

#: Header keys in the order ``encode`` writes them (the schema first, then the dataclass fields
#: before ``nodes``).
HEADER_KEYS = ("schema", "kind", "seq", "house_id", "episode_id", "frame_id", "sim_instance")
#: The key that ends the header in ``encode``'s output.
NODES_KEY = ',"nodes":'
#: Most characters a header can take: four ids of ``MAX_ID_LENGTH`` characters, each at most 6
#: characters when JSON-escaped (``\\u0001``), plus the keys, schema, kind, seq and frame.
MAX_HEADER_CHARS = 4 * 6 * MAX_ID_LENGTH + 512
#: What closes the header prefix into a payload the codec validates (no nodes, no edges).
_EMPTY_BODY = ',"nodes":[],"edges":[]}'


@dataclass(frozen=True)
class UpdateHeader:
    """What a receiver needs to route an update before parsing it."""

    kind: UpdateKind
    seq: int
    house_id: str
    episode_id: str
    sim_instance: str | None

    @staticmethod
    def of(update: SceneGraphUpdate) -> UpdateHeader:
        """The header of a decoded update (the slow, readable twin of ``peek_header``)."""
        return UpdateHeader(update.kind, update.seq, update.house_id, update.episode_id, update.sim_instance)


def _keys_in_order(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [key for key, _ in pairs]
    if tuple(keys) != HEADER_KEYS:
        raise ValueError(f"header keys {keys} are not {list(HEADER_KEYS)}")
    return dict(pairs)


def peek_header(text: str) -> UpdateHeader | None:
    """The header of scene-graph update ``text`` read from its prefix (None: not readable that way;
    parse the payload in full)."""
    end = text.find(NODES_KEY, 0, MAX_HEADER_CHARS)
    if end < 0:
        return None
    prefix = text[:end]
    try:
        json.loads(prefix + "}", object_pairs_hook=_keys_in_order)
        update = codec.decode(prefix + _EMPTY_BODY, SceneGraphUpdate)
    except (ValueError, codec.MessageError):  # json.JSONDecodeError is a ValueError
        return None
    return UpdateHeader.of(update)
