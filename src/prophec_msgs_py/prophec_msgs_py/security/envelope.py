"""Message-level authentication: prophec payloads in signed envelopes, checked against the keystore.

This layer authenticates and does not encrypt: anyone on the domain can still read every message.
What it gives: a receiver knows which enclave sent a message, that the keystore's permissions let
that enclave publish on that topic, that nothing in it was changed, and that it is not a replay. It
exists because the Fast DDS of the PyPI wheels has no DDS Security (see ``keystore``); where DDS
Security is available it also encrypts, and both can run together.

Wire form (the ``data`` of a ``std_msgs/String``): one line of compact JSON, the header, then
``\\n``, then the payload exactly as the sender wrote it (prophec JSON, unescaped)::

    {"schema":"prophec/signed_envelope/1","enclave":"/prophec/planner","topic":"/prophec/leaf_goal",
     "writer":"<32 hex>","seq":7,"stamp_ns":1766375000000000000,"cert_sha256":"<64 hex>",
     "cert":"<base64 DER or null>","signature":"<base64 DER ECDSA>"}
    {"schema":"prophec/leaf_goal/1",...}

The signature (ECDSA P-256, SHA-256, by the sender enclave's ``key.pem``) covers the schema, the
enclave, the resolved topic, the writer id, the per-writer sequence number, the timestamp, the
certificate's fingerprint and the payload bytes. ``writer`` is random per ``EnvelopeWriter`` (one
per publisher), so a restarted node starts a new sequence. The certificate rides along in every
``cert_every``-th message (default: every one; latched topics reach late joiners); in the others
only its fingerprint, which a receiver knows from an earlier message.

A receiver (``EnvelopeReader``, one per subscription, sharing one ``TrustStore`` per node) checks,
in this order, and raises ``AuthenticationError`` with the first failed check's reason: the header
decodes strictly (``malformed envelope``); the certificate is known and issued by the keystore's
identity CA and names the enclave (``uncertified``, ``foreign CA``); the signature holds and was
made for this topic (``bad signature``); the enclave's ``permissions.p7s`` (verified against the
permissions CA) lets it publish here (``not permitted``); the timestamp is within the window
(``stale``); the sequence number is above the last one of that writer (``replayed``). Only a
message that passes every check updates the reader's state. Certificate checks and permissions
are cached per certificate fingerprint; the signing key loads once (``SigningKey.load``).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from prophec_msgs_py.security.freshness import DEFAULT_MAX_AGE_S, DEFAULT_MAX_FUTURE_S
from prophec_msgs_py.messages.limits import MAX_PAYLOAD_BYTES
from prophec_msgs_py.security import keystore, smime
from prophec_msgs_py.security.errors import AuthenticationError, KeystoreError, RejectReason
from prophec_msgs_py.security.permissions import Grant, grant_for, parse_permissions
from prophec_msgs_py.security.policy import TOPIC_PREFIX

ENVELOPE_NAME = "signed_envelope"
ENVELOPE_VERSION = 1
ENVELOPE_SCHEMA = f"prophec/{ENVELOPE_NAME}/{ENVELOPE_VERSION}"
HEADER_END = "\n"
#: The header's keys, in wire order.
HEADER_KEYS = ("schema", "enclave", "topic", "writer", "seq", "stamp_ns", "cert_sha256", "cert", "signature")
#: Longest header accepted (bytes): a P-256 certificate is about 400 bytes of DER.
MAX_HEADER_BYTES = 4096
#: Longest payload accepted (characters): the largest prophec message; the codec then applies each
#: message type's own limit.
MAX_ENVELOPE_PAYLOAD_BYTES = MAX_PAYLOAD_BYTES
WRITER_ID_BYTES = 16
FINGERPRINT_HEX = 64
MAX_SIGNATURE_BYTES = 80  # DER ECDSA P-256 signatures are at most 72 bytes
MAX_SEQ = 2**63 - 1
NS_PER_S = 1_000_000_000
#: Certificates whose verification result is kept (LRU); writers whose last sequence is kept per reader.
MAX_CACHED_CERTIFICATES = 256
MAX_TRACKED_WRITERS = 1024

Clock = Callable[[], int]


def _reject(reason: RejectReason, detail: str) -> AuthenticationError:
    return AuthenticationError(reason, detail)


def fingerprint(cert_der: bytes) -> str:
    """SHA-256 of a certificate's DER, lowercase hex."""
    return hashlib.sha256(cert_der).hexdigest()


def _signed_bytes(enclave: str, topic: str, writer: str, seq: int, stamp_ns: int, cert_sha256: str,
                  payload: bytes) -> bytes:
    fields = json.dumps([enclave, topic, writer, seq, stamp_ns, cert_sha256], separators=(",", ":"))
    return f"{ENVELOPE_SCHEMA}\n{fields}\n".encode() + payload


def _common_name(cert: x509.Certificate) -> str | None:
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if len(names) == 1 else None


def _check_topic(topic: str) -> str:
    if not isinstance(topic, str) or not topic.startswith("/"):
        raise KeystoreError(f"topic {topic!r}: must be a resolved (absolute) name such as /prophec/leaf_goal")
    return topic


class SigningKey:
    """An enclave's key and certificate, loaded once (at configure)."""

    def __init__(self, enclave: str, cert: x509.Certificate, key: ec.EllipticCurvePrivateKey) -> None:
        if _common_name(cert) != enclave:
            raise KeystoreError(f"certificate names {cert.subject.rfc4514_string()}, not CN={enclave}")
        public = key.public_key().public_bytes(serialization.Encoding.DER,
                                               serialization.PublicFormat.SubjectPublicKeyInfo)
        if public != cert.public_key().public_bytes(serialization.Encoding.DER,
                                                    serialization.PublicFormat.SubjectPublicKeyInfo):
            raise KeystoreError(f"enclave {enclave}: key.pem does not belong to cert.pem")
        self.enclave = enclave
        self.cert = cert
        self._key = key
        der = cert.public_bytes(serialization.Encoding.DER)
        self.cert_b64 = base64.b64encode(der).decode("ascii")
        self.fingerprint = fingerprint(der)

    @classmethod
    def load(cls, keystore_root: Path | str, enclave: str) -> SigningKey:
        """The key of ``enclave`` in the keystore at ``keystore_root``; ``KeystoreError`` naming the fault."""
        store = keystore.Keystore(Path(keystore_root))
        folder = store.enclave_dir(enclave)
        return cls(keystore.validate_enclave(enclave), store.load_cert(folder / keystore.CERT),
                   store.load_key(folder / keystore.KEY))

    def sign(self, data: bytes) -> bytes:
        return self._key.sign(data, ec.ECDSA(hashes.SHA256()))

    def writer(self, topic: str, clock: Clock = time.time_ns, writer_id: str | None = None,
               cert_every: int = 1) -> EnvelopeWriter:
        """A writer for one publisher on resolved ``topic``."""
        return EnvelopeWriter(self, topic, clock, writer_id, cert_every)


class EnvelopeWriter:
    """Seals one publisher's payloads: its own writer id and sequence numbers (1, 2, ...)."""

    def __init__(self, key: SigningKey, topic: str, clock: Clock = time.time_ns, writer_id: str | None = None,
                 cert_every: int = 1) -> None:
        if cert_every < 1:
            raise KeystoreError(f"cert_every {cert_every}: must be at least 1")
        self.key = key
        self.topic = _check_topic(topic)
        self.writer_id = writer_id if writer_id is not None else secrets.token_hex(WRITER_ID_BYTES)
        if len(self.writer_id) != 2 * WRITER_ID_BYTES or not _is_hex(self.writer_id):
            raise KeystoreError(f"writer id {self.writer_id!r}: must be {2 * WRITER_ID_BYTES} lowercase hex digits")
        self.cert_every = cert_every
        self._clock = clock
        self.seq = 0

    def seal(self, payload: str) -> str:
        """``payload`` in a signed envelope (the next sequence number, the clock's time)."""
        self.seq += 1
        stamp = int(self._clock())
        body = payload.encode("utf-8")
        signature = self.key.sign(_signed_bytes(self.key.enclave, self.topic, self.writer_id, self.seq, stamp,
                                                self.key.fingerprint, body))
        header = {
            "schema": ENVELOPE_SCHEMA, "enclave": self.key.enclave, "topic": self.topic,
            "writer": self.writer_id, "seq": self.seq, "stamp_ns": stamp, "cert_sha256": self.key.fingerprint,
            "cert": self.key.cert_b64 if (self.seq - 1) % self.cert_every == 0 else None,
            "signature": base64.b64encode(signature).decode("ascii"),
        }
        return json.dumps(header, separators=(",", ":")) + HEADER_END + payload


def _is_hex(text: str) -> bool:
    return all(c in "0123456789abcdef" for c in text)


@dataclass(frozen=True)
class Header:
    enclave: str
    topic: str
    writer: str
    seq: int
    stamp_ns: int
    cert_sha256: str
    cert: str | None
    signature: bytes


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result = dict(pairs)
    if len(result) != len(pairs):
        keys = [k for k, _ in pairs]
        raise _reject(RejectReason.MALFORMED, f"duplicated key {next(k for k in keys if keys.count(k) > 1)!r}")
    return result


def _non_finite(token: str) -> Any:
    raise _reject(RejectReason.MALFORMED, f"non-finite number {token}")


def _field(header: dict[str, Any], key: str, kind: type, nullable: bool = False) -> Any:
    value = header[key]
    if value is None and nullable:
        return None
    if type(value) is not kind:  # noqa: E721 -- bool is not int here
        raise _reject(RejectReason.MALFORMED, f"{key}: expected {kind.__name__}, got {type(value).__name__}")
    return value


def decode_header(data: str) -> tuple[Header, str]:
    """(header, payload) of a wire envelope; ``AuthenticationError`` (malformed envelope) naming the fault."""
    if not isinstance(data, str):
        raise _reject(RejectReason.MALFORMED, f"expected text, got {type(data).__name__}")
    end = data.find(HEADER_END, 0, MAX_HEADER_BYTES + 1)
    if end < 0:
        raise _reject(RejectReason.MALFORMED, f"no header line within {MAX_HEADER_BYTES} bytes (not a signed envelope)")
    payload = data[end + 1:]
    if len(payload) > MAX_ENVELOPE_PAYLOAD_BYTES:
        raise _reject(RejectReason.MALFORMED, f"payload of {len(payload)} characters exceeds {MAX_ENVELOPE_PAYLOAD_BYTES}")
    try:
        header = json.loads(data[:end], object_pairs_hook=_no_duplicates, parse_constant=_non_finite)
    except ValueError as error:
        if isinstance(error, AuthenticationError):
            raise
        raise _reject(RejectReason.MALFORMED, f"header is not JSON ({error})") from None
    if not isinstance(header, dict):
        raise _reject(RejectReason.MALFORMED, "header is not a JSON object")
    schema = header.get("schema")
    if schema != ENVELOPE_SCHEMA:
        if isinstance(schema, str) and schema.startswith(f"prophec/{ENVELOPE_NAME}/"):
            raise _reject(RejectReason.MALFORMED, f"unsupported envelope version {schema!r} (this build reads "
                          f"{ENVELOPE_SCHEMA!r})")
        raise _reject(RejectReason.MALFORMED, f"schema {schema!r} is not {ENVELOPE_SCHEMA!r}")
    missing = [k for k in HEADER_KEYS if k not in header]
    unknown = sorted(set(header) - set(HEADER_KEYS))
    if missing or unknown:
        raise _reject(RejectReason.MALFORMED, f"missing keys {missing}, unknown keys {unknown}")
    enclave = _field(header, "enclave", str)
    topic = _field(header, "topic", str)
    writer = _field(header, "writer", str)
    seq = _field(header, "seq", int)
    stamp = _field(header, "stamp_ns", int)
    cert_sha256 = _field(header, "cert_sha256", str)
    cert = _field(header, "cert", str, nullable=True)
    signature_text = _field(header, "signature", str)
    if not enclave.startswith("/"):
        raise _reject(RejectReason.MALFORMED, f"enclave {enclave!r} is not absolute")
    if not topic.startswith("/"):
        raise _reject(RejectReason.MALFORMED, f"topic {topic!r} is not absolute")
    if len(writer) != 2 * WRITER_ID_BYTES or not _is_hex(writer):
        raise _reject(RejectReason.MALFORMED, f"writer {writer!r} is not {2 * WRITER_ID_BYTES} lowercase hex digits")
    if not 1 <= seq <= MAX_SEQ:
        raise _reject(RejectReason.MALFORMED, f"seq {seq} is outside 1..{MAX_SEQ}")
    if not 0 <= stamp <= MAX_SEQ:
        raise _reject(RejectReason.MALFORMED, f"stamp_ns {stamp} is outside 0..{MAX_SEQ}")
    if len(cert_sha256) != FINGERPRINT_HEX or not _is_hex(cert_sha256):
        raise _reject(RejectReason.MALFORMED, "cert_sha256 is not 64 lowercase hex digits")
    try:
        signature = base64.b64decode(signature_text, validate=True)
    except (binascii.Error, ValueError):
        raise _reject(RejectReason.MALFORMED, "signature is not base64") from None
    if not 0 < len(signature) <= MAX_SIGNATURE_BYTES:
        raise _reject(RejectReason.MALFORMED, f"signature of {len(signature)} bytes")
    return Header(enclave, topic, writer, seq, stamp, cert_sha256, cert, signature), payload


@dataclass(frozen=True)
class Sender:
    """A certified enclave: what a verified certificate and its signed permissions say."""

    enclave: str
    fingerprint: str
    cert_b64: str
    public_key: ec.EllipticCurvePublicKey
    not_after: datetime
    grant: Grant


@dataclass(frozen=True)
class Opened:
    """A payload that passed every check, with who sent it."""

    payload: str
    enclave: str
    writer: str
    seq: int
    stamp_ns: int


class TrustStore:
    """What a node trusts: the keystore's CAs and the enclaves' signed permissions (one per node).

    Built at configure: the CA certificates are read once. Certificate verdicts (a ``Sender`` or
    the rejection) are cached per fingerprint, each enclave's verified grants per enclave.
    """

    def __init__(self, keystore_root: Path | str, domain_id: int | None = None, clock: Clock = time.time_ns) -> None:
        self.store = keystore.Keystore(Path(keystore_root)).require_valid()
        self.identity_ca = self.store.identity_ca()
        self.permissions_ca = self.store.permissions_ca()
        self.domain_id = domain_id
        self.clock = clock
        self._senders: OrderedDict[str, tuple[str, Sender | AuthenticationError]] = OrderedDict()
        self._grants: dict[str, tuple[Grant, ...] | AuthenticationError] = {}

    def clear_cache(self) -> None:
        """Forget every cached verdict (the next message of each sender is checked in full)."""
        self._senders.clear()
        self._grants.clear()

    def reader(self, topic: str, max_age_s: float | None = DEFAULT_MAX_AGE_S,
               max_future_s: float = DEFAULT_MAX_FUTURE_S) -> EnvelopeReader:
        """A reader for one subscription on resolved ``topic``.

        ``max_age_s=None`` accepts old timestamps: for latched topics, whose history a late joiner
        receives long after it was sent (sequence numbers still reject replays within a writer).
        """
        return EnvelopeReader(self, topic, max_age_s, max_future_s)

    def _enclave_grants(self, enclave: str) -> tuple[Grant, ...]:
        cached = self._grants.get(enclave)
        if cached is None:
            try:
                path = self.store.enclave_dir(enclave) / keystore.PERMISSIONS_P7S
                try:
                    signed = path.read_bytes()
                except OSError:
                    raise _reject(RejectReason.UNCERTIFIED, f"enclave {enclave} has no {path.name} in the keystore") from None
                document = smime.verify(signed, self.permissions_ca, f"{enclave}/{path.name}")
                cached = parse_permissions(document, f"{enclave}/{path.name}")
            except KeystoreError as error:
                cached = _reject(RejectReason.NOT_PERMITTED, f"permissions of {enclave} are not valid: {error}")
            except AuthenticationError as error:
                cached = error
            self._grants[enclave] = cached
        if isinstance(cached, AuthenticationError):
            raise cached
        return cached

    def _carried_cert(self, header: Header) -> tuple[x509.Certificate, str]:
        """The certificate the envelope carries (parsed, and as carried), whose DER has the claimed fingerprint."""
        if header.cert is None:
            raise _reject(RejectReason.UNCERTIFIED, f"no certificate with fingerprint {header.cert_sha256[:16]}... "
                          "is known and the message carries none")
        try:
            der = base64.b64decode(header.cert, validate=True)
            cert = x509.load_der_x509_certificate(der)
        except (binascii.Error, ValueError):
            raise _reject(RejectReason.UNCERTIFIED, "the carried certificate is not base64 DER X.509") from None
        if fingerprint(der) != header.cert_sha256:
            raise _reject(RejectReason.UNCERTIFIED, "the carried certificate does not have the fingerprint cert_sha256")
        return cert, header.cert

    def _certify(self, cert: x509.Certificate, cert_b64: str, cert_sha256: str) -> Sender:
        if cert.issuer != self.identity_ca.subject:
            raise _reject(RejectReason.FOREIGN_CA, f"certificate of {cert.subject.rfc4514_string()} is issued by "
                          f"{cert.issuer.rfc4514_string()}, not the keystore's identity CA")
        try:
            cert.verify_directly_issued_by(self.identity_ca)
        except (ValueError, TypeError, InvalidSignature):
            raise _reject(RejectReason.FOREIGN_CA, f"certificate of {cert.subject.rfc4514_string()} is not signed by "
                          "the keystore's identity CA") from None
        try:
            constraints = cert.extensions.get_extension_for_class(x509.BasicConstraints).value
        except x509.ExtensionNotFound:
            constraints = None
        if constraints is not None and constraints.ca:
            raise _reject(RejectReason.UNCERTIFIED, f"certificate of {cert.subject.rfc4514_string()} is a CA")
        enclave = _common_name(cert)
        if enclave is None:
            raise _reject(RejectReason.UNCERTIFIED, "certificate has no single common name")
        public_key = cert.public_key()
        if not isinstance(public_key, ec.EllipticCurvePublicKey) or not isinstance(public_key.curve, ec.SECP256R1):
            raise _reject(RejectReason.UNCERTIFIED, f"certificate of {enclave} has no ECDSA P-256 key")
        grant = grant_for(self._enclave_grants(enclave), cert.subject.rfc4514_string())
        if grant is None:
            raise _reject(RejectReason.NOT_PERMITTED, f"permissions of {enclave} have no grant for "
                          f"{cert.subject.rfc4514_string()}")
        return Sender(enclave, cert_sha256, cert_b64, public_key, cert.not_valid_after_utc, grant)

    def sender(self, header: Header) -> Sender:
        """The certified sender of ``header``: cached per certificate fingerprint, a verdict being
        stored only under the fingerprint of a certificate actually carried (so a forged
        ``cert_sha256`` cannot spoil a genuine sender's entry)."""
        entry = self._senders.get(header.cert_sha256)
        if entry is not None and (header.cert is None or header.cert == entry[0]):
            self._senders.move_to_end(header.cert_sha256)
            cached = entry[1]
        else:
            cert, cert_b64 = self._carried_cert(header)
            try:
                cached = self._certify(cert, cert_b64, header.cert_sha256)
            except AuthenticationError as error:
                cached = error
            self._senders[header.cert_sha256] = (cert_b64, cached)
            if len(self._senders) > MAX_CACHED_CERTIFICATES:
                self._senders.popitem(last=False)
        if isinstance(cached, AuthenticationError):
            raise cached
        now = datetime.fromtimestamp(self.clock() / NS_PER_S, timezone.utc)
        if now > cached.not_after:
            raise _reject(RejectReason.UNCERTIFIED, f"certificate of {cached.enclave} expired at {cached.not_after}")
        if not cached.grant.valid_at(now):
            raise _reject(RejectReason.NOT_PERMITTED, f"permissions of {cached.enclave} are not valid at {now}")
        return cached


class EnvelopeReader:
    """Opens one subscription's envelopes: every check of the module docstring, replay state per writer."""

    def __init__(self, trust: TrustStore, topic: str, max_age_s: float | None = DEFAULT_MAX_AGE_S,
                 max_future_s: float = DEFAULT_MAX_FUTURE_S) -> None:
        if max_age_s is not None and max_age_s <= 0:
            raise KeystoreError(f"max_age_s {max_age_s}: must be positive (or None: no age check)")
        if max_future_s < 0:
            raise KeystoreError(f"max_future_s {max_future_s}: must not be negative")
        self.trust = trust
        self.topic = _check_topic(topic)
        self.dds_topic = f"{TOPIC_PREFIX}{self.topic}"
        self.max_age_s = max_age_s
        self.max_future_s = max_future_s
        self._last_seq: OrderedDict[tuple[str, str], int] = OrderedDict()

    def open(self, data: str) -> Opened:
        """The payload of envelope ``data`` if it passes every check; ``AuthenticationError`` otherwise."""
        header, payload = decode_header(data)
        sender = self.trust.sender(header)
        if header.enclave != sender.enclave:
            raise _reject(RejectReason.UNCERTIFIED, f"envelope claims enclave {header.enclave}, its certificate "
                          f"names {sender.enclave}")
        if header.topic != self.topic:
            raise _reject(RejectReason.BAD_SIGNATURE, f"signed for topic {header.topic}, received on {self.topic}")
        signed = _signed_bytes(header.enclave, header.topic, header.writer, header.seq, header.stamp_ns,
                               header.cert_sha256, payload.encode("utf-8"))
        try:
            sender.public_key.verify(header.signature, signed, ec.ECDSA(hashes.SHA256()))
        except InvalidSignature:
            raise _reject(RejectReason.BAD_SIGNATURE, f"signature of {sender.enclave} does not match the message "
                          f"on {self.topic}") from None
        if not sender.grant.may_publish(self.dds_topic, self.trust.domain_id):
            raise _reject(RejectReason.NOT_PERMITTED, f"enclave {sender.enclave} is not permitted on topic {self.topic}")
        now = self.trust.clock()
        age_s = (now - header.stamp_ns) / NS_PER_S
        if self.max_age_s is not None and age_s > self.max_age_s:
            raise _reject(RejectReason.STALE, f"stale by {age_s - self.max_age_s:.3f} s (sent {age_s:.3f} s ago, "
                          f"window {self.max_age_s:g} s)")
        if -age_s > self.max_future_s:
            raise _reject(RejectReason.STALE, f"stamped {-age_s:.3f} s ahead of this clock (at most "
                          f"{self.max_future_s:g} s)")
        key = (header.cert_sha256, header.writer)
        last = self._last_seq.get(key)
        if last is not None and header.seq <= last:
            raise _reject(RejectReason.REPLAYED, f"replayed seq {header.seq} <= {last} from {sender.enclave}")
        self._last_seq[key] = header.seq
        self._last_seq.move_to_end(key)
        if len(self._last_seq) > MAX_TRACKED_WRITERS:
            self._last_seq.popitem(last=False)
        return Opened(payload, sender.enclave, header.writer, header.seq, header.stamp_ns)
