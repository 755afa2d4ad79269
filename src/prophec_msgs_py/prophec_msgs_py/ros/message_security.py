"""Signed envelopes on the wire: what ``adapter.make_publisher`` / ``make_subscription`` do when a node
runs with ``secure`` on.

Why in the ROS layer and not in the nodes: every prophec JSON message goes through those two helpers,
so sealing each outgoing ``std_msgs/String`` and opening each incoming one there covers every node
and client with no change to their logic. A node with ``secure`` off has no ``MessageSecurity`` and
its wire format is the plain prophec JSON.

Scope: only the JSON topics (``TopicSpec.payload`` set) carry envelopes. The ROS standard messages
(the floor-plan ``OccupancyGrid``s, paths, poses, markers) stay plain so RViz and ``ros2 bag`` tools
read them; a floor plan is used only when a ``MapInfo`` (signed) announces its digest, so a forged
grid is never driven on. Confidentiality is not provided: anyone on the domain can read every message.

A rejected message is dropped before the node sees it and reported through ``on_reject`` (the node's
``ErrorReporter``: ``/prophec/errors``), the report's reason ending with this node's tally
(``tally_text``; ``parse_tally`` reads it back), so a supervisor or test counts rejections per node
from the reports alone.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from std_msgs.msg import String

from prophec_msgs_py.security.errors import AuthenticationError, RejectReason
from prophec_msgs_py.topics import STRING, TopicSpec

#: Node attribute holding the node's ``MessageSecurity`` (absent or None: ``secure`` off).
SECURITY_ATTRIBUTE = "_prophec_message_security"
#: What a rejection's report reason starts with (before the ``AuthenticationError`` text).
REJECTION_PREFIX = "authentication failed"
#: The tally at the end of a rejection's report reason.
TALLY_PATTERN = re.compile(r"\[rejected (?P<rejected>\d+), accepted (?P<accepted>\d+) on this node\]$")

#: Called with (topic name as in ``topics``, error, received text) for each rejected message.
RejectHandler = Callable[[str, AuthenticationError, str], None]


def sealed_topic(topic: TopicSpec) -> bool:
    """Whether ``topic`` carries signed envelopes in secure mode: the prophec JSON topics."""
    return topic.ros_type == STRING and bool(topic.payload)


@dataclass(frozen=True)
class Tally:
    """A node's counts of opened envelopes, read back from a rejection report."""

    rejected: int
    accepted: int


def parse_tally(reason: str) -> Tally | None:
    """The tally at the end of a rejection report's reason (None for any other report)."""
    match = TALLY_PATTERN.search(reason)
    if not reason.startswith(REJECTION_PREFIX) or match is None:
        return None
    return Tally(int(match["rejected"]), int(match["accepted"]))


def rejection_reason(error: AuthenticationError, tally: Tally) -> str:
    """The report reason of a rejection: prefix, the error (its reason word first), the tally."""
    return f"{REJECTION_PREFIX}: {error} {tally_text(tally)}"


def tally_text(tally: Tally) -> str:
    return f"[rejected {tally.rejected}, accepted {tally.accepted} on this node]"


class SealingPublisher:
    """A publisher whose ``publish`` seals ``msg.data`` in a signed envelope (one writer sequence).

    Everything else (``get_subscription_count``, ``topic_name``, ...) is the rclpy publisher's."""

    def __init__(self, publisher: Any, writer: Any) -> None:
        self.publisher = publisher
        self._writer = writer

    def publish(self, msg: String) -> None:
        sealed = String()
        sealed.data = self._writer.seal(msg.data)
        self.publisher.publish(sealed)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.publisher, name)


class MessageSecurity:
    """One node's sealing and opening: its ``NodeSecurity`` (key and trust store, loaded once at
    configure), an envelope reader per subscription and the node's tally."""

    def __init__(self, security: Any, on_reject: RejectHandler | None = None) -> None:
        self.security = security
        self.on_reject = on_reject
        self.accepted = 0
        self.rejected: Counter[RejectReason] = Counter()

    @property
    def tally(self) -> Tally:
        return Tally(sum(self.rejected.values()), self.accepted)

    def seal(self, publisher: Any) -> SealingPublisher:
        """``publisher`` (rclpy) wrapped to sign for its resolved topic."""
        return SealingPublisher(publisher, self.security.key.writer(publisher.topic_name))

    def opener(self, topic: TopicSpec, resolved: str, callback: Callable[..., None],
               with_info: bool) -> Callable[..., None]:
        """A subscription callback that opens each envelope and hands ``callback`` a String with the
        verified payload (and the MessageInfo when ``with_info``); a rejected one is counted,
        reported and dropped. The wrapper keeps ``callback``'s arity (the lifecycle gate and rclpy
        look at it to decide whether to pass the MessageInfo)."""
        max_age = None if topic.qos.latched else self.security.config.max_message_age_s
        reader = self.security.trust.reader(resolved, max_age, self.security.config.max_clock_ahead_s)

        def opened(msg: String) -> String | None:
            try:
                envelope = reader.open(msg.data)
            except AuthenticationError as error:
                self.rejected[error.reason] += 1
                if self.on_reject is not None:
                    self.on_reject(topic.name, error, msg.data)  # named as the nodes' other reports name it
                return None
            self.accepted += 1
            plain = String()
            plain.data = envelope.payload
            return plain

        def receive(msg: String) -> None:
            plain = opened(msg)
            if plain is not None:
                callback(plain)

        def receive_with_info(msg: String, msg_info: Any) -> None:
            plain = opened(msg)
            if plain is not None:
                callback(plain, msg_info)

        return receive_with_info if with_info else receive


def security_of(node: Any) -> MessageSecurity | None:
    """The node's ``MessageSecurity`` (None: ``secure`` off)."""
    return getattr(node, SECURITY_ATTRIBUTE, None)
