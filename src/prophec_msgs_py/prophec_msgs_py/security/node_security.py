"""What a node needs to sign what it publishes and check what it receives: one object per node.

Why a facade: the nodes' publisher and subscription wrappers (``ros.adapter.make_publisher`` /
``make_subscription``) should need a few lines for the ``secure`` mode, not knowledge of keys,
caches and windows. ``NodeSecurity.configure`` loads the enclave's key and the keystore's CAs once
(at the node's configure); ``writer(topic)`` gives each publisher its own sequence; ``reader(topic)``
gives each subscription its own replay state, with no age window on latched topics (a late joiner
receives their history long after it was sent; sequence numbers still reject replays). Rejections
are ``AuthenticationError`` (the node reports it on ``/prophec/errors`` and drops the message).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

from prophec_msgs_py import topics
from prophec_msgs_py.security.errors import KeystoreError
from prophec_msgs_py.security.freshness import DEFAULT_MAX_AGE_S, DEFAULT_MAX_FUTURE_S
from prophec_msgs_py.topics import TopicSpec

if TYPE_CHECKING:  # the cryptography-backed modules load only when a node signs (``configure``)
    from prophec_msgs_py.security.envelope import EnvelopeReader, EnvelopeWriter, SigningKey, TrustStore

#: Parameter names the nodes declare for message-level security, and where the keystore defaults from.
SECURE_PARAMETER = "secure"
KEYSTORE_PARAMETER = "keystore"
ENCLAVE_PARAMETER = "enclave"
MAX_AGE_PARAMETER = "max_message_age_s"
MAX_FUTURE_PARAMETER = "max_clock_ahead_s"
KEYSTORE_ENV = "ROS_SECURITY_KEYSTORE"


@dataclass(frozen=True)
class SecurityConfig:
    """Message-level security settings of one node (frozen from its parameters)."""

    #: Sign every prophec message published and accept only verified ones.
    secure: bool = field(default=False, metadata={
        "description": "sign every prophec JSON message published and accept only verified ones (signed "
                       "envelopes; authentication, not encryption)"})
    #: Keystore folder (``prophec_security create-keystore``); empty: ``$ROS_SECURITY_KEYSTORE``.
    keystore: str = field(default="", metadata={
        "description": f"keystore folder (prophec_security create-suite); '' = ${KEYSTORE_ENV}"})
    #: This node's enclave; empty: ``/prophec/<node name>`` (what ``prophec_security create-suite`` makes).
    enclave: str = field(default="", metadata={
        "description": "this node's enclave in the keystore; '' = /prophec/<node name>"})
    #: Oldest a message on a non-latched topic may be when it arrives (s).
    max_message_age_s: float = field(default=DEFAULT_MAX_AGE_S, metadata={
        "description": "oldest a message on a non-latched topic may be when it arrives (s)"})
    #: How far a sender's clock may run ahead of this node's (s).
    max_clock_ahead_s: float = field(default=DEFAULT_MAX_FUTURE_S, metadata={
        "description": "how far a sender's clock may run ahead of this node's (s)"})

    def resolved(self, node_name: str) -> SecurityConfig:
        """The settings with defaults filled in and checked; ``KeystoreError`` naming the fault."""
        from prophec_msgs_py.security.keystore import suite_enclave, validate_enclave

        keystore = self.keystore or os.environ.get(KEYSTORE_ENV, "")
        if self.secure and not keystore:
            raise KeystoreError(f"{SECURE_PARAMETER} is on but neither the {KEYSTORE_PARAMETER} parameter nor "
                                f"${KEYSTORE_ENV} names a keystore")
        enclave = validate_enclave(self.enclave or suite_enclave(node_name))
        if not self.max_message_age_s > 0:
            raise KeystoreError(f"{MAX_AGE_PARAMETER} {self.max_message_age_s}: must be positive")
        if not self.max_clock_ahead_s >= 0:
            raise KeystoreError(f"{MAX_FUTURE_PARAMETER} {self.max_clock_ahead_s}: must not be negative")
        return SecurityConfig(self.secure, keystore, enclave, self.max_message_age_s, self.max_clock_ahead_s)


class NodeSecurity:
    """One node's signing key and trust store, built once at configure."""

    def __init__(self, config: SecurityConfig, key: SigningKey, trust: TrustStore,
                 namespace: str = topics.ROOT_NAMESPACE) -> None:
        self.config = config
        self.key = key
        self.trust = trust
        self.namespace = topics.validate_namespace(namespace)

    @classmethod
    def configure(cls, config: SecurityConfig, node_name: str, namespace: str = topics.ROOT_NAMESPACE,
                  domain_id: int | None = None) -> NodeSecurity | None:
        """The node's security, or None when ``config.secure`` is off; ``KeystoreError`` on a bad keystore."""
        if not config.secure:
            return None
        from prophec_msgs_py.security.envelope import SigningKey, TrustStore

        settled = config.resolved(node_name)
        root = Path(settled.keystore)
        return cls(settled, SigningKey.load(root, settled.enclave), TrustStore(root, domain_id), namespace)

    def writer(self, topic: TopicSpec) -> EnvelopeWriter:
        """The sealing side of one publisher on ``topic`` (resolved under the node's namespace)."""
        return self.key.writer(topic.resolved(self.namespace))

    def reader(self, topic: TopicSpec) -> EnvelopeReader:
        """The checking side of one subscription on ``topic``; latched topics have no age window."""
        max_age = None if topic.qos.latched else self.config.max_message_age_s
        return self.trust.reader(topic.resolved(self.namespace), max_age, self.config.max_clock_ahead_s)
