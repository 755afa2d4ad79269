"""The versioned JSON message contract of prophec (payloads of ``std_msgs/String.data``).

Every payload is one JSON object with a ``"schema": "prophec/<name>/<version>"`` field and the fields
of exactly one frozen dataclass of ``prophec_msgs_py.messages.types``. Why JSON in a String rather than custom .msg types: the three
packages are ament_python only (no rosidl build step), bags stay readable without our type
definitions, and one codec serves ROS topics, bag verification and offline tools alike.

Each message declares its fields once, as annotated dataclass fields; a small generic walker derives
the decoder and encoder from the type hints (str, int, float, bool, enums, ``tuple[X, ...]``,
fixed tuples such as points, ``X | None``, nested dataclasses, ``Mapping[str, X]``), so there is no
per-message parsing code and no if/elif ladder on schema strings: ``MESSAGE_TYPES`` maps schema ids
to classes. Per-message semantic checks (duplicate node ids, edges to unknown nodes, probabilities
summing to one, ...) live in each class's ``_check`` hook.

Decoding is strict and bounded, because these payloads cross process boundaries and are replayed
from bags: a size limit before anything else, a linear-time nesting pre-scan before ``json.loads``
(so a payload of 100 000 ``[`` cannot reach the parser's recursion), only finite numbers (the
``NaN``/``Infinity`` tokens and overflowing literals such as ``1e999`` are rejected), ints are ints
(``true`` is not 1), no unknown or duplicated keys, no unknown schema versions. Every fault raises
``MessageError`` whose message names the field path, e.g.
``scene_graph_update.nodes[3].class: 'rooom' is not one of building, floor, room, furniture, object``.

Wire-optional fields: every field is required on the wire, except fields typed ``X | None`` whose
default is ``None`` (``Node.approach``, ``SearchRequest.start_room``, ...); those may be omitted and
then decode as ``None``. ``encode`` always writes every field, in declaration order, ``schema`` first,
compact separators: the byte form is stable (the golden tests pin it).
"""

from __future__ import annotations

import collections.abc
import json
import math
import numbers
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, fields, is_dataclass
from enum import Enum
from types import MappingProxyType, NoneType, UnionType
from typing import (
    Annotated,
    Any,
    ClassVar,
    TypeVar,
    Union,
    get_args,
    get_origin,
    get_type_hints,
    overload,
)

import numpy as np

from prophec_msgs_py.messages.limits import (
    _INT64,
    _ITEMS,
    _TEXT,
    MAX_DEPTH,
    MAX_PAYLOAD_BYTES,
    max_payload_bytes,
    MAX_QUOTED_CHARS,
    SCHEMA_PREFIX,
    SCHEMA_VERSION,
    Bounds,
    Id,
    Label,
    Length,
    _PolygonPoints,
)
from prophec_msgs_py.scene_graph import (
    Edge,
    Node,
    NodeClass,
)
from prophec_msgs_py.search import (
    ConfigError,
)


class MessageError(ValueError):
    """A payload or message is invalid. ``path`` names the field (``leaf_goal.belief['r1']``)."""

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


class SequenceGapError(MessageError):
    """A scene-graph delta does not follow the last applied update: request a snapshot."""

    def __init__(self, path: str, reason: str, expected_seq: int | None, received_seq: int) -> None:
        super().__init__(path, reason)
        self.expected_seq = expected_seq
        self.received_seq = received_seq


#: Field overrides for types defined elsewhere (attribute -> (wire name, hint)): the scene-graph
#: types keep their plain hints, the wire adds id/length limits and names ``node_class`` ``class``.
_FOREIGN_FIELDS: Mapping[type, Mapping[str, tuple[str, Any]]] = MappingProxyType(
    {
        Node: MappingProxyType(
            {
                "id": ("id", Id),
                "node_class": ("class", NodeClass),
                "label": ("label", Label),
                "contour": ("contour", _PolygonPoints),
                "doorways": ("doorways", _PolygonPoints),
            }
        ),
        Edge: MappingProxyType({"source": ("source", Id), "target": ("target", Id)}),
    }
)


class _Fault(Exception):
    """Raised inside the walker; containers prepend their path segment while it propagates."""

    def __init__(self, reason: str, path: str = "") -> None:
        super().__init__(reason)
        self.reason = reason
        self.path = path

    def within(self, segment: str) -> _Fault:
        self.path = segment + self.path
        return self


class _NonFinite:
    """What ``json.loads`` yields for the ``NaN``/``Infinity`` tokens: rejected with a path later."""

    __slots__ = ("token",)

    def __init__(self, token: str) -> None:
        self.token = token


class _DuplicateKeys(dict):  # type: ignore[type-arg]
    """A JSON object that repeated a key (json.loads would silently keep the last one)."""

    duplicate: str = ""


def _object_from_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj = dict(pairs)
    if len(obj) == len(pairs):
        return obj
    seen: set[str] = set()
    marked = _DuplicateKeys(obj)
    for key, _ in pairs:
        if key in seen:
            marked.duplicate = key
            break
        seen.add(key)
    return marked


def _clip(text: str) -> str:
    return text if len(text) <= MAX_QUOTED_CHARS else text[: MAX_QUOTED_CHARS - 3] + "..."


def _show(value: object) -> str:
    """A bounded description of a decoded JSON value for error messages."""
    if value is None:
        return "null"
    if isinstance(value, _NonFinite):
        return value.token
    if type(value) is bool:
        return "true" if value else "false"
    if type(value) is int:
        return _clip(repr(value)) if value.bit_length() <= 64 else f"an integer of {value.bit_length()} bits"
    if type(value) is float:
        return repr(value)
    if type(value) is str:
        return f"a string {_clip(repr(value))}"
    if isinstance(value, list):
        return f"an array of {len(value)} items"
    if isinstance(value, dict):
        return "an object"
    return _clip(f"a {type(value).__name__} {value!r}")


def _segment_for_key(key: str) -> str:
    return f".{key}" if key.isidentifier() and len(key) <= MAX_QUOTED_CHARS else f"[{_clip(repr(key))}]"


Decoder = Callable[[Any], Any]


Encoder = Callable[[Any], Any]


_DECODERS: dict[Any, Decoder] = {}


_ENCODERS: dict[Any, Encoder] = {}


@dataclass(frozen=True)
class _FieldSpec:
    attr: str
    wire: str
    hint: Any
    required: bool


_FIELD_SPECS: dict[type, tuple[_FieldSpec, ...]] = {}


def _field_specs(cls: type) -> tuple[_FieldSpec, ...]:
    specs = _FIELD_SPECS.get(cls)
    if specs is None:
        hints = get_type_hints(cls, include_extras=True)
        overrides = _FOREIGN_FIELDS.get(cls, {})
        built = []
        for f in fields(cls):
            wire, hint = overrides.get(f.name, (f.name, hints[f.name]))
            optional = f.default is None and _admits_none(hint)
            has_default = f.default is not MISSING or f.default_factory is not MISSING
            built.append(_FieldSpec(f.name, wire, hint, required=not (optional and has_default)))
        specs = _FIELD_SPECS[cls] = tuple(built)
    return specs


def _strip_annotated(hint: Any) -> tuple[Any, Length | None, Bounds | None]:
    length = bounds = None
    if get_origin(hint) is Annotated:
        hint, *meta = get_args(hint)
        for item in meta:
            if isinstance(item, Length):
                length = item
            elif isinstance(item, Bounds):
                bounds = item
    return hint, length, bounds


def _admits_none(hint: Any) -> bool:
    base, _, _ = _strip_annotated(hint)
    return get_origin(base) in (Union, UnionType) and NoneType in get_args(base)


def _decoder(hint: Any) -> Decoder:
    decoder = _DECODERS.get(hint)
    if decoder is None:
        decoder = _DECODERS[hint] = _compile_decoder(hint)
    return decoder


def _compile_decoder(hint: Any) -> Decoder:
    base, length, bounds = _strip_annotated(hint)
    origin = get_origin(base)
    if base is str:
        return _str_decoder(length or _TEXT)
    if base is bool:
        return _bool_decoder
    if base is int:
        return _int_decoder(bounds or _INT64)
    if base is float:
        return _float_decoder(bounds or Bounds())
    if isinstance(base, type) and issubclass(base, Enum):
        return _enum_decoder(base)
    if origin in (Union, UnionType):
        members = [a for a in get_args(base) if a is not NoneType]
        if len(members) != 1:
            raise TypeError(f"unsupported union {base!r}: only X | None")
        return _optional_decoder(_decoder(members[0]))
    if origin is tuple:
        args = get_args(base)
        if len(args) == 2 and args[1] is Ellipsis:
            return _sequence_decoder(_decoder(args[0]), length or _ITEMS)
        return _fixed_tuple_decoder(tuple(_decoder(a) for a in args))
    if origin in (collections.abc.Mapping, dict):
        key_hint, value_hint = get_args(base)
        return _mapping_decoder(_decoder(key_hint), _decoder(value_hint), length or _ITEMS)
    if isinstance(base, type) and is_dataclass(base):
        return _dataclass_decoder(base)
    raise TypeError(f"unsupported type hint {hint!r}")


def _str_decoder(length: Length) -> Decoder:
    def decode_str(value: Any) -> str:
        if type(value) is not str:
            raise _Fault(f"expected a string, got {_show(value)}")
        if len(value) < length.min:
            raise _Fault("must not be empty" if length.min == 1 else f"shorter than {length.min} characters")
        if len(value) > length.max:
            raise _Fault(f"{len(value)} characters exceed {length.limit_name}={length.max}")
        return value

    return decode_str


def _bool_decoder(value: Any) -> bool:
    if type(value) is not bool:
        raise _Fault(f"expected true or false, got {_show(value)}")
    return value


def _check_bounds(value: float, bounds: Bounds) -> None:
    if (bounds.low is not None and value < bounds.low) or (bounds.high is not None and value > bounds.high):
        low = "-inf" if bounds.low is None else repr(bounds.low)
        high = "inf" if bounds.high is None else repr(bounds.high)
        raise _Fault(f"{_show(value)} is out of range [{low}, {high}]")


def _int_decoder(bounds: Bounds) -> Decoder:
    def decode_int(value: Any) -> int:
        if type(value) is not int:
            raise _Fault(f"expected an integer, got {_show(value)}")
        _check_bounds(value, bounds)
        return value

    return decode_int


def _float_decoder(bounds: Bounds) -> Decoder:
    def decode_float(value: Any) -> float:
        kind = type(value)
        if kind is not float:
            if isinstance(value, _NonFinite):
                raise _Fault(f"{value.token} is not a finite number")
            if kind is not int:
                raise _Fault(f"expected a number, got {_show(value)}")
            try:
                value = float(value)
            except OverflowError:
                raise _Fault(f"{_show(value)} is too large for a float") from None
        if not math.isfinite(value):
            raise _Fault(f"{value!r} is not a finite number (overflowing literals count as infinite)")
        _check_bounds(value, bounds)
        return value

    return decode_float


def _enum_decoder(enum: type[Enum]) -> Decoder:
    members = {m.value: m for m in enum}
    choices = ", ".join(str(v) for v in members)

    def decode_enum(value: Any) -> Enum:
        try:
            return members[value]
        except (KeyError, TypeError):
            pass
        if type(value) is str:
            raise _Fault(f"{_clip(repr(value))} is not one of {choices}")
        raise _Fault(f"expected one of {choices}, got {_show(value)}")

    return decode_enum


def _optional_decoder(inner: Decoder) -> Decoder:
    def decode_optional(value: Any) -> Any:
        return None if value is None else inner(value)

    return decode_optional


def _sequence_decoder(item: Decoder, length: Length) -> Decoder:
    def decode_sequence(value: Any) -> tuple[Any, ...]:
        if type(value) is not list:
            raise _Fault(f"expected an array, got {_show(value)}")
        if len(value) > length.max:
            raise _Fault(f"{len(value)} items exceed {length.limit_name}={length.max}")
        if len(value) < length.min:
            raise _Fault(f"{len(value)} items, at least {length.min} needed")
        out = []
        index = 0
        try:
            for index, element in enumerate(value):
                out.append(item(element))
        except _Fault as fault:
            raise fault.within(f"[{index}]") from None
        return tuple(out)

    return decode_sequence


def _fixed_tuple_decoder(items: tuple[Decoder, ...]) -> Decoder:
    size = len(items)

    def decode_fixed(value: Any) -> tuple[Any, ...]:
        if type(value) is not list or len(value) != size:
            raise _Fault(f"expected an array of {size} items, got {_show(value)}")
        out = []
        index = 0
        try:
            for index, (dec, element) in enumerate(zip(items, value)):
                out.append(dec(element))
        except _Fault as fault:
            raise fault.within(f"[{index}]") from None
        return tuple(out)

    return decode_fixed


def _mapping_decoder(key: Decoder, item: Decoder, length: Length) -> Decoder:
    def decode_mapping(value: Any) -> Mapping[Any, Any]:
        if not isinstance(value, dict):
            raise _Fault(f"expected an object, got {_show(value)}")
        if type(value) is _DuplicateKeys:
            raise _Fault("duplicate key", _segment_for_key(value.duplicate))
        if len(value) > length.max:
            raise _Fault(f"{len(value)} entries exceed {length.limit_name}={length.max}")
        out = {}
        for k, v in value.items():
            try:
                out[key(k)] = item(v)
            except _Fault as fault:
                raise fault.within(f"[{_clip(repr(k))}]") from None
        return MappingProxyType(out)

    return decode_mapping


def _dataclass_decoder(cls: type) -> Decoder:
    specs = _field_specs(cls)
    decoders = [(spec, _decoder(spec.hint)) for spec in specs]
    allowed = {spec.wire for spec in specs}
    attributes = {spec.attr: spec.wire for spec in specs}
    reserved = {"schema"} if issubclass(cls, Message) else set()
    expected = ", ".join(spec.wire for spec in specs)
    check = cls._check if issubclass(cls, Message) else None

    def decode_dataclass(value: Any) -> Any:
        if not isinstance(value, dict):
            raise _Fault(f"expected an object, got {_show(value)}")
        if type(value) is _DuplicateKeys:
            raise _Fault("duplicate key", _segment_for_key(value.duplicate))
        for key in value:
            if key not in allowed and key not in reserved:
                raise _Fault(f"unknown field (expected {expected})", _segment_for_key(str(key)))
        kwargs = {}
        for spec, decode in decoders:
            if spec.wire in value:
                try:
                    kwargs[spec.attr] = decode(value[spec.wire])
                except _Fault as fault:
                    raise fault.within(f".{spec.wire}") from None
            elif spec.required:
                raise _Fault("missing required field", f".{spec.wire}")
        try:
            obj = cls(**kwargs)
        except ConfigError as exc:  # "<field>: reason" from PlannerConfig.__post_init__
            name, sep, reason = str(exc).partition(": ")
            if sep and name in attributes:
                raise _Fault(reason, f".{attributes[name]}") from None
            raise _Fault(str(exc)) from None
        except (ValueError, TypeError) as exc:  # SceneGraphError and friends from __post_init__
            raise _Fault(str(exc)) from None
        if check is not None:
            check(obj)
        return obj

    return decode_dataclass


def _encoder(hint: Any) -> Encoder:
    encoder = _ENCODERS.get(hint)
    if encoder is None:
        encoder = _ENCODERS[hint] = _compile_encoder(hint)
    return encoder


def _same(value: Any) -> Any:
    return value


def _encode_int(value: Any) -> Any:
    # numpy integers become ints; bools and floats pass through so validation names them.
    if type(value) is int or isinstance(value, (bool, float)):
        return value
    return operator.index(value) if hasattr(value, "__index__") else value


def _encode_float(value: Any) -> Any:
    return float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else value


def _compile_encoder(hint: Any) -> Encoder:
    base, _, _ = _strip_annotated(hint)
    origin = get_origin(base)
    if base in (str, bool):
        return _same
    if base is int:
        return _encode_int
    if base is float:
        return _encode_float
    if isinstance(base, type) and issubclass(base, Enum):
        return lambda value: value.value if isinstance(value, Enum) else value
    if origin in (Union, UnionType):
        (member,) = [a for a in get_args(base) if a is not NoneType]
        inner = _encoder(member)
        return lambda value: None if value is None else inner(value)
    if origin is tuple:
        args = get_args(base)
        if len(args) == 2 and args[1] is Ellipsis:
            item = _encoder(args[0])
            return lambda value: [item(v) for v in value]
        items = tuple(_encoder(a) for a in args)
        return lambda value: [enc(v) for enc, v in zip(items, value)]
    if origin in (collections.abc.Mapping, dict):
        key_enc, value_enc = (_encoder(a) for a in get_args(base))
        return lambda value: {key_enc(k): value_enc(v) for k, v in value.items()}
    if isinstance(base, type) and is_dataclass(base):
        pairs = [(spec.attr, spec.wire, _encoder(spec.hint)) for spec in _field_specs(base)]
        return lambda value: {wire: enc(getattr(value, attr)) for attr, wire, enc in pairs}
    raise TypeError(f"unsupported type hint {hint!r}")


class Message:
    """Base of every wire message: a frozen dataclass with a registered schema name."""

    NAME: ClassVar[str] = ""
    VERSION: ClassVar[int] = SCHEMA_VERSION

    @classmethod
    def schema_id(cls) -> str:
        return f"{SCHEMA_PREFIX}/{cls.NAME}/{cls.VERSION}"

    @property
    def schema(self) -> str:
        return self.schema_id()

    def _check(self) -> None:
        """Semantic checks beyond the field types; raise ``_Fault(reason, relative_path)``."""

    def summary(self) -> str:
        """One-line human summary for logs (without the schema name)."""
        return ""


M = TypeVar("M", bound=Message)


_BY_NAME: dict[str, type[Message]] = {}


#: Schema id (``prophec/leaf_goal/1``) -> message class; read-only.
_BY_SCHEMA: dict[str, type[Message]] = {}


MESSAGE_TYPES: Mapping[str, type[Message]] = MappingProxyType(_BY_SCHEMA)


def _register(name: str) -> Callable[[type[M]], type[M]]:
    def register(cls: type[M]) -> type[M]:
        if name in _BY_NAME:
            raise TypeError(f"message name {name!r} registered twice")
        cls.NAME = name
        _BY_NAME[name] = cls
        _BY_SCHEMA[cls.schema_id()] = cls
        return cls

    return register


_SCHEMA_RE = re.compile(r"([a-z][a-z0-9_]*)/([0-9]{1,9})")


#: Every byte that is not a bracket: deleted before the nesting count (bytes.translate, C speed).
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


_STRING_RE = re.compile(rb'"[^"]*"')


def _nesting_depth(data: bytes) -> int:
    """Deepest array/object nesting of a JSON text, in linear time, without parsing it.

    Escaped backslashes are removed pairwise, then escaped quotes, so every remaining quote
    delimits a string; strings are dropped, then the brackets are counted. UTF-8 continuation bytes
    never equal an ASCII byte, so working on bytes is exact. For invalid JSON the count may be off,
    which is harmless: ``json.loads`` rejects it next.
    """
    if b"\\" in data:
        data = data.replace(b"\\\\", b"").replace(b'\\"', b"")
    brackets = _STRING_RE.sub(b"", data).translate(None, _NOT_BRACKETS)
    if not brackets:
        return 0
    codes = np.frombuffer(brackets, dtype=np.uint8)
    steps = np.where((codes == ord("[")) | (codes == ord("{")), 1, -1).astype(np.int32)
    return int(np.cumsum(steps).max())


def _too_big(size: int | None, limit: int, name: str | None) -> MessageError:
    """The size error: ``size`` None = more characters than the limit has bytes."""
    limit_name = "MAX_PAYLOAD_BYTES" if name is None else f"MAX_PAYLOAD_BYTES_BY_MESSAGE[{name!r}]"
    told = f"more than {limit_name}={limit} bytes" if size is None else f"{size} bytes exceed {limit_name}={limit}"
    return MessageError("payload", told)


def _parse(payload: str | bytes | bytearray, limit: int = MAX_PAYLOAD_BYTES, name: str | None = None
           ) -> tuple[Any, int]:
    """Size (against ``limit``, the limit of message ``name``; None = of any message), encoding and
    nesting checks, then ``json.loads`` with non-finite tokens marked; the value and its size in bytes."""
    if isinstance(payload, str):
        if len(payload) > limit:
            raise _too_big(None, limit, name)
        try:
            data = payload.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise MessageError("payload", f"not encodable as UTF-8 at character {exc.start} ({exc.reason})") from None
        text = payload
    elif isinstance(payload, (bytes, bytearray)):
        data = bytes(payload)
        text = None
    else:
        raise MessageError("payload", f"expected str or bytes, got {type(payload).__name__}")
    if len(data) > limit:
        raise _too_big(len(data), limit, name)
    if text is None:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MessageError("payload", f"not valid UTF-8 at byte {exc.start} ({exc.reason})") from None
    depth = _nesting_depth(data)
    if depth > MAX_DEPTH:
        raise MessageError("payload", f"JSON nesting depth {depth} exceeds MAX_DEPTH={MAX_DEPTH}")
    try:
        return json.loads(text, parse_constant=_NonFinite, object_pairs_hook=_object_from_pairs), len(data)
    except json.JSONDecodeError as exc:
        raise MessageError("payload", f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except (ValueError, RecursionError) as exc:  # e.g. integer literals beyond Python's digit limit
        raise MessageError("payload", f"invalid JSON: {_clip(str(exc))}") from None


def _message_class(data: Any) -> type[Message]:
    if not isinstance(data, dict):
        raise MessageError("payload", f"expected a JSON object, got {_show(data)}")
    if "schema" not in data:
        raise MessageError("payload.schema", "missing required field")
    schema = data["schema"]
    if type(schema) is not str:
        raise MessageError("payload.schema", f"expected a string, got {_show(schema)}")
    prefix, _, rest = schema.partition("/")
    match = _SCHEMA_RE.fullmatch(rest) if prefix == SCHEMA_PREFIX else None
    if match is None:
        raise MessageError("payload.schema", f"{_clip(repr(schema))} is not of the form '{SCHEMA_PREFIX}/<name>/<version>'")
    name, version = match.group(1), int(match.group(2))
    cls = _BY_NAME.get(name)
    if cls is None:
        raise MessageError("payload.schema", f"unknown message {name!r} (known: {', '.join(sorted(_BY_NAME))})")
    if version != cls.VERSION:
        raise MessageError(
            f"{name}.schema",
            f"unsupported version {version} of {SCHEMA_PREFIX}/{name} (supported: {cls.VERSION}, i.e. {cls.schema_id()!r})",
        )
    return cls


def _decode_as(cls: type[M], data: Any) -> M:
    try:
        return _decoder(cls)(data)  # type: ignore[no-any-return]
    except _Fault as fault:
        raise MessageError(f"{cls.NAME}{fault.path}", fault.reason) from None


@overload
def decode(text: str | bytes, expected: type[M]) -> M: ...


@overload
def decode(text: str | bytes, expected: None = None) -> Message: ...


def decode(text: str | bytes, expected: type[Message] | None = None) -> Message:
    """Parse and validate one payload; ``expected`` rejects any other message type.

    Raises ``MessageError`` (only) naming the field path and the reason.
    """
    if expected is not None and _BY_NAME.get(getattr(expected, "NAME", "")) is not expected:
        raise MessageError("expected", f"{expected!r} is not a registered message type")
    if expected is None:
        data, size = _parse(text)
    else:
        data, size = _parse(text, max_payload_bytes(expected.NAME), expected.NAME)
    cls = _message_class(data)
    if expected is not None and cls is not expected:
        raise MessageError("payload.schema", f"expected {expected.schema_id()!r}, got {cls.schema_id()!r}")
    if size > max_payload_bytes(cls.NAME):
        raise _too_big(size, max_payload_bytes(cls.NAME), cls.NAME)
    return _decode_as(cls, data)


def to_wire(msg: Message) -> dict[str, Any]:
    """The JSON-ready dict of ``msg`` (schema first, then fields in declaration order), unvalidated."""
    cls = type(msg)
    if _BY_NAME.get(getattr(cls, "NAME", "")) is not cls:
        raise MessageError("message", f"{cls.__name__} is not a registered message type")
    try:
        return {"schema": cls.schema_id(), **_encoder(cls)(msg)}
    except (TypeError, AttributeError, ValueError) as exc:
        raise MessageError(cls.NAME, f"cannot encode: {_clip(str(exc))}") from None


def encode(msg: Message, *, validate: bool = True) -> str:
    """Compact, stable JSON text of ``msg``.

    With ``validate`` (default) the message is first checked exactly as ``decode`` would check it,
    so nothing invalid is ever published; raises ``MessageError`` naming the field.
    """
    wire = to_wire(msg)
    if validate:
        _decode_as(type(msg), wire)
    try:
        text = json.dumps(wire, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise MessageError(msg.NAME, f"cannot encode: {_clip(str(exc))}") from None
    size = len(text.encode("utf-8", errors="replace"))
    limit = max_payload_bytes(msg.NAME)
    if size > limit:
        raise MessageError(msg.NAME, f"encoded size {size} bytes exceeds MAX_PAYLOAD_BYTES_BY_MESSAGE[{msg.NAME!r}]={limit}")
    return text


def describe(msg: Message) -> str:
    """One-line human summary for logs, e.g. ``leaf_goal episode=e1 #2 -> sofa0 at (1.20, 3.40) ...``."""
    return f"{msg.NAME} {msg.summary()}"
