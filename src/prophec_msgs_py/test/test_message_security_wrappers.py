"""The ROS layer's sealing publisher and opening callback (``ros.message_security``) without DDS: what a
node publishes is an envelope its receivers open, a callback keeps its arity, and every rejection is
counted, handed to the reporter with the node's tally and kept from the callback."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import takes_message_info
from prophec_msgs_py.ros.message_security import MessageSecurity, Tally, parse_tally, rejection_reason
from prophec_msgs_py.security import keystore
from prophec_msgs_py.security.errors import RejectReason
from prophec_msgs_py.security.node_security import NodeSecurity, SecurityConfig

#: The domain the test keystore's permissions name (receivers check it).
DOMAIN_ID = 0


class FakePublisher:
    """Stands in for an rclpy publisher: its resolved topic, and what was published."""

    def __init__(self, topic_name: str) -> None:
        self.topic_name = topic_name
        self.sent: list[String] = []

    def publish(self, msg: String) -> None:
        self.sent.append(msg)

    def get_subscription_count(self) -> int:
        return len(self.sent)


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("keystore") / "keystore"
    keystore.create_suite(folder, domain_id=DOMAIN_ID)
    return folder


def _security(root: Path, node: str, rejections: list[tuple[str, Any, str]]) -> MessageSecurity:
    config = SecurityConfig(secure=True, keystore=str(root))
    security = NodeSecurity.configure(config, node, domain_id=DOMAIN_ID)
    return MessageSecurity(security, lambda topic, error, text: rejections.append((topic, error, text)))


def _goal_text() -> str:
    goal = messages.LeafGoal(episode_id="e1", decision_index=0, node_id="table0", position=(1.0, 2.0),
                             method="greedy_domain", belief={"table0": 1.0}, planning_time_s=0.0, seed=3)
    return messages.encode(goal)


def test_a_sealed_goal_opens_on_the_receiver_and_a_replay_is_rejected(root: Path) -> None:
    rejections: list[tuple[str, Any, str]] = []
    planner = _security(root, topics.PLANNER_NODE, rejections)
    executor = _security(root, topics.EXECUTOR_NODE, rejections)
    wire = FakePublisher(topics.LEAF_GOAL.resolved())
    publisher = planner.seal(wire)
    text = _goal_text()
    msg = String()
    msg.data = text
    publisher.publish(msg)
    assert publisher.get_subscription_count() == 1  # everything but publish is the rclpy publisher's
    sealed = wire.sent[0].data
    assert sealed != text and sealed.endswith("\n" + text)

    got: list[tuple[str, Any]] = []
    callback = executor.opener(topics.LEAF_GOAL, topics.LEAF_GOAL.resolved(),
                               lambda m, info: got.append((m.data, info)), with_info=True)
    assert takes_message_info(callback)
    callback(wire.sent[0], "info")
    callback(wire.sent[0], "info")  # the same envelope again: a replay
    assert got == [(text, "info")]
    assert executor.accepted == 1 and executor.rejected == {RejectReason.REPLAYED: 1}
    ((topic, error, received),) = rejections
    assert topic == topics.LEAF_GOAL.name and error.reason is RejectReason.REPLAYED and received == sealed


def test_plain_json_and_an_unpermitted_sender_are_rejected_with_the_tally(root: Path) -> None:
    rejections: list[tuple[str, Any, str]] = []
    executor = _security(root, topics.EXECUTOR_NODE, rejections)
    client = _security(root, "prophec_search", rejections)
    got: list[str] = []
    callback = executor.opener(topics.LEAF_GOAL, topics.LEAF_GOAL.resolved(), lambda m: got.append(m.data),
                               with_info=False)
    assert not takes_message_info(callback)
    plain = String()
    plain.data = _goal_text()
    callback(plain)
    wire = FakePublisher(topics.LEAF_GOAL.resolved())
    client.seal(wire).publish(plain)  # a client may request and cancel, not send goals
    callback(wire.sent[0])
    assert got == []
    assert [e.reason for _, e, _ in rejections] == [RejectReason.MALFORMED, RejectReason.NOT_PERMITTED]
    assert executor.tally == Tally(rejected=2, accepted=0)
    reason = rejection_reason(rejections[-1][1], executor.tally)
    assert reason.startswith("authentication failed: not permitted: ")
    assert parse_tally(reason) == Tally(2, 0)
    assert parse_tally("map rejected: a grid no MapInfo announces [rejected 2, accepted 0 on this node]") is None
