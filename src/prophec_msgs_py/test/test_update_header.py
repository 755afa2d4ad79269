"""``peek_header`` (a scene-graph update's header from its prefix) against its slow twin, the full
``decode``: equal on every payload ``decode`` accepts, None (parse in full) on any other layout."""

from __future__ import annotations

import json
import random

import pytest

from prophec_msgs_py import messages
from prophec_msgs_py.messages.update_header import UpdateHeader, peek_header
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation

#: Seed of the random updates compared with the full decode.
SEED = 11
#: Random updates compared.
CASES = 200


def _update(rng: random.Random, i: int) -> messages.SceneGraphUpdate:
    rooms = [Node(f"room{j}", NodeClass.ROOM, "kitchen", (float(j), 0.0)) for j in range(rng.randint(0, 5))]
    nodes = (Node("building", NodeClass.BUILDING, "house", (0.0, 0.0)), *rooms)
    edges = tuple(Edge("building", room.id, Relation.CONTAINS) for room in rooms)
    kind = rng.choice(list(messages.UpdateKind))
    odd = '\\"quoted,"nodes":\u00e9\x01'  # characters JSON escapes, and the header's end key as text
    return messages.SceneGraphUpdate(
        kind=kind, seq=rng.randint(0, 10**6), house_id=rng.choice(["h1", f"house {i}", odd]),
        episode_id=rng.choice(["", f"ep-{i}", odd]), sim_instance=rng.choice([None, f"sim-{i}", odd]),
        nodes=nodes, edges=edges)


def test_the_header_read_from_the_prefix_is_the_decoded_header() -> None:
    rng = random.Random(SEED)
    for i in range(CASES):
        text = messages.encode(_update(rng, i))
        assert peek_header(text) == UpdateHeader.of(messages.decode(text, messages.SceneGraphUpdate)), text[:300]


def _reordered(text: str, first: str) -> str:
    wire = json.loads(text)
    return json.dumps({first: wire.pop(first), **wire}, separators=(",", ":"))


@pytest.mark.parametrize("first", ["nodes", "episode_id", "sim_instance"])
def test_another_key_order_is_not_read_from_the_prefix(first: str) -> None:
    text = messages.encode(_update(random.Random(SEED), 0))
    moved = _reordered(text, first)
    assert messages.decode(moved, messages.SceneGraphUpdate) == messages.decode(text, messages.SceneGraphUpdate)
    assert peek_header(moved) is None  # still a valid payload: the caller parses it in full


def test_a_header_the_codec_refuses_or_a_cut_payload_gives_none() -> None:
    text = messages.encode(_update(random.Random(SEED), 0))
    assert peek_header(text.replace('"kind":"', '"kind":"x', 1)) is None  # not an update kind
    assert peek_header(text.replace('"schema":"prophec/scene_graph_update/1"',
                                    '"schema":"prophec/scene_graph_update/9"', 1)) is None
    assert peek_header(text[: text.index(',"nodes":')]) is None
    assert peek_header("flood sentinel (not a JSON payload)") is None
    without_instance = text.replace(',"sim_instance":null', "", 1) if '"sim_instance":null' in text else None
    if without_instance is not None:
        assert peek_header(without_instance) is None  # a defaulted field left out: not the encoder's layout
