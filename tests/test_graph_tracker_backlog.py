"""The scene-graph tracker's buffer of other episodes' updates: kept unparsed, superseded ones dropped
unparsed, and the episode's graph rebuilt from what stays exactly as from every update.

The tracker runs on a node in this process's own rclpy Context (nothing is spun: updates are handed
to ``on_message`` directly, as the subscription would)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from std_msgs.msg import String

from prophec_msgs_py import messages
from prophec_msgs_py.ros.adapter import ErrorReporter
from prophec_msgs_py.ros.graph_tracker import GraphTracker
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.topics import ERRORS

#: Copies of one snapshot in the flood of a buffered episode.
COPIES = 50
BUFFERED = "not-running"
INSTANCE = "sim-a"
HOUSE = "h1"


@pytest.fixture
def tracker() -> Iterator[GraphTracker]:
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("tracker_test", context=context)
    try:
        yield GraphTracker(node, ErrorReporter(node, ERRORS))
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def parses(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every full parse of a scene-graph update (``messages.decode``), by episode."""
    real = messages.decode
    seen: list[str] = []

    def counting(text, expected=None):  # noqa: ANN001, ANN202 (the codec's signature)
        decoded = real(text, expected)
        if isinstance(decoded, messages.SceneGraphUpdate):
            seen.append(decoded.episode_id)
        return decoded

    monkeypatch.setattr(messages, "decode", counting)
    return seen


def _graph(rooms: int) -> SceneGraph:
    nodes = [Node("building", NodeClass.BUILDING, "house", (0.0, 0.0))]
    nodes += [Node(f"room{i}", NodeClass.ROOM, "kitchen", (float(i), 0.0)) for i in range(rooms)]
    return SceneGraph(nodes, [Edge("building", f"room{i}", Relation.CONTAINS) for i in range(rooms)])


def _send(tracker: GraphTracker, update: messages.SceneGraphUpdate) -> None:
    tracker.on_message(String(data=messages.encode(update)))


def _snapshot(rooms: int, seq: int, instance: str = INSTANCE) -> messages.SceneGraphUpdate:
    return messages.snapshot_of(_graph(rooms), seq, HOUSE, episode_id=BUFFERED, sim_instance=instance)


def _delta(before: int, after: int, seq: int) -> messages.SceneGraphUpdate:
    return messages.delta_between(_graph(before), _graph(after), seq, HOUSE, episode_id=BUFFERED,
                                  sim_instance=INSTANCE)


def test_a_flood_of_one_snapshot_is_kept_once_and_parsed_once(tracker: GraphTracker, parses: list[str]) -> None:
    for _ in range(COPIES):
        _send(tracker, _snapshot(3, 0))
    assert parses == [] and tracker.superseded == COPIES - 1 and tracker.last_update_episode == BUFFERED
    tracker.reset(BUFFERED)
    assert parses == [BUFFERED] and tracker.graph == _graph(3) and tracker.seq == 0


def test_a_newer_snapshot_supersedes_older_versions_and_the_graph_is_the_same(
        tracker: GraphTracker, parses: list[str]) -> None:
    _send(tracker, _snapshot(1, 0))
    _send(tracker, _delta(1, 2, 1))
    _send(tracker, _delta(2, 3, 2))
    _send(tracker, _snapshot(3, 2))  # the answer to a snapshot request: version 2 whole
    _send(tracker, _delta(3, 4, 3))
    assert tracker.superseded == 3 and parses == []
    tracker.reset(BUFFERED)
    assert tracker.graph == _graph(4) and tracker.seq == 3 and tracker.gaps == 0 and not tracker.conflict
    assert len(parses) == 2  # the snapshot and the delta after it


def test_another_instances_snapshot_or_other_contents_at_a_seq_supersede_nothing(tracker: GraphTracker) -> None:
    _send(tracker, _snapshot(2, 0))
    _send(tracker, _snapshot(2, 1, instance="sim-b"))
    _send(tracker, _snapshot(3, 0))  # same seq, other contents: kept, the conflict shows on reset
    assert tracker.superseded == 0
    tracker.reset(BUFFERED)
    assert "seq 0 differs from the version received before" in tracker.conflict, tracker.conflict


def test_the_tracked_episodes_updates_are_parsed_and_applied_at_once(tracker: GraphTracker, parses: list[str]) -> None:
    tracker.reset(BUFFERED)
    _send(tracker, _snapshot(2, 0))
    assert parses == [BUFFERED] and tracker.graph == _graph(2)
