"""Signed envelopes in bags: check every recorded prophec message of a bag made with ``secure`` on.

Why: a bag of a secured episode carries the envelopes exactly as they went over the wire (the
recorder subscribes to the raw ``std_msgs/String``), so ``prophec_bag verify --keystore DIR`` checks
each message as a receiver would (certificate, signature for the recorded topic, permissions,
replays per writer, freshness at the time it was recorded) and then verifies the decisions on the
opened payloads. A bag with envelopes read without a keystore is refused with that advice rather
than failing on the first envelope as bad JSON.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from prophec_msgs_py import topics
from prophec_sim.bags.storage import BagContents, BagError, BagMessage, topic_spec

#: How an envelope's text starts (its header's first key; ``security.envelope.ENVELOPE_SCHEMA``).
ENVELOPE_START = '{"schema":"prophec/signed_envelope/'


def is_sealed(text: str) -> bool:
    """Whether ``text`` is a signed envelope (rather than plain prophec JSON)."""
    return text.startswith(ENVELOPE_START)


def sealed_messages(contents: BagContents) -> int:
    """How many of the bag's JSON messages are signed envelopes."""
    return sum(1 for item in contents.messages if _json_topic(item) and is_sealed(item.text()))


def _json_topic(item: BagMessage) -> topics.TopicSpec | None:
    """The spec of a recorded prophec JSON topic (the ones that carry envelopes), else None."""
    spec = topic_spec(item.topic)
    return spec if spec is not None and item.ros_type == topics.STRING and spec.payload else None


@dataclass
class EnvelopeCheck:
    """What checking a bag's envelopes found: verified messages per sender enclave, rejections."""

    verified: Counter[str] = field(default_factory=Counter)
    #: (topic, log time ns, reason) of each rejected message.
    rejected: list[tuple[str, int, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.rejected

    def describe(self) -> str:
        senders = ", ".join(f"{enclave} {n}" for enclave, n in sorted(self.verified.items())) or "none"
        lines = [f"envelopes: {sum(self.verified.values())} verified (by sender: {senders}), "
                 f"{len(self.rejected)} rejected"]
        lines += [f"  rejected on {topic} at {stamp} ns: {reason}" for topic, stamp, reason in self.rejected]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"verified": dict(self.verified), "rejected": [
            {"topic": topic, "log_time_ns": stamp, "reason": reason} for topic, stamp, reason in self.rejected]}


def open_envelopes(contents: BagContents, keystore_root: Path | str) -> tuple[BagContents, EnvelopeCheck]:
    """The bag with every JSON message's envelope checked against the keystore and replaced by its
    payload (rejected messages are left out), and what the check found.

    Each topic gets one reader, as a node's subscription has: replays are detected per writer, and
    the age window of a non-latched topic is applied at the message's recorded time.
    ``KeystoreError`` (a ``ValueError``) when the keystore is not one."""
    from prophec_msgs_py.security.envelope import DEFAULT_MAX_AGE_S, DEFAULT_MAX_FUTURE_S, TrustStore
    from prophec_msgs_py.security.errors import AuthenticationError

    now = [0]
    trust = TrustStore(Path(keystore_root), clock=lambda: now[0])
    readers: dict[str, Any] = {}
    check = EnvelopeCheck()
    kept: list[BagMessage] = []
    for item in contents.messages:
        spec = _json_topic(item)
        if spec is None:
            kept.append(item)
            continue
        name = contents.recorded_name(item.topic)
        reader = readers.get(name)
        if reader is None:
            reader = readers[name] = trust.reader(name, None if spec.qos.latched else DEFAULT_MAX_AGE_S,
                                                  DEFAULT_MAX_FUTURE_S)
        now[0] = item.log_time_ns
        try:
            opened = reader.open(item.text())
        except AuthenticationError as error:
            check.rejected.append((item.topic, item.log_time_ns, str(error)))
            continue
        check.verified[opened.enclave] += 1
        kept.append(item.with_text(opened.payload))
    return replace(contents, messages=tuple(kept)), check


def require_plain(contents: BagContents) -> BagContents:
    """``contents`` when it has no envelopes; ``BagError`` saying to pass ``--keystore`` otherwise."""
    sealed = sealed_messages(contents)
    if sealed:
        raise BagError(f"{contents.path}: {sealed} messages are signed envelopes (recorded with secure on): "
                       "pass --keystore DIR to check and open them")
    return contents
