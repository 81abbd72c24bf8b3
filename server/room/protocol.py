"""The WebSocket wire protocol, version 1: what clients send, parsed.

Client messages are parsed by one pydantic ``TypeAdapter`` over a union discriminated by
``type`` (built once: it is the fastest way pydantic offers). What the server sends is in
:mod:`server.room.messages`. ``docs/protocol.md`` documents both.
"""

from __future__ import annotations

import contextlib
import math
from typing import Annotated, Any, Literal, Self

import orjson
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from rdw_core.space import MAX_COORD
from server.errors import ErrorCode, ProtocolError

PROTOCOL_VERSION = 1

# Rooms lie within MAX_COORD metres of their origin; anything past that is a client bug.
_COORD = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD)]


def _radians(value: float) -> float:
    # Headings are radians; wrapped ones lie in [-pi, pi], Unity's pi/2 - yaw in
    # [-3pi/2, pi/2]. Anything past a full turn either way is a unit mistake (degrees).
    if not -TAU <= value <= TAU:
        raise PydanticCustomError(
            "heading_range",
            "heading {value} is outside [-2pi, 2pi]: headings are radians (degrees?)",
            {"value": value},
        )
    return value


TAU = 2 * math.pi
_ANGLE = Annotated[
    float, AfterValidator(_radians), Field(json_schema_extra={"minimum": -TAU, "maximum": TAU})
]
_TIME = Annotated[float, Field(ge=-1e12, le=1e12)]


def _whole(value: Any) -> Any:
    """``5.0`` is the integer 5, as JSON Schema counts it (some JSON writers put a point on
    every number); ``5.5``, ``"5"`` and ``true`` still fail the strict check that follows."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


_COUNT = Annotated[int, Field(ge=0, le=2**53), BeforeValidator(_whole)]


class _Msg(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True, allow_inf_nan=False)


class Hello(_Msg):
    type: Literal["hello"]
    # Bounded: an unbounded int would take a number thousands of digits long.
    protocol: Annotated[int, Field(ge=0, le=2**31 - 1), BeforeValidator(_whole)]
    seat_token: Annotated[str, Field(max_length=512)] | None = None
    reconnect_token: Annotated[str, Field(max_length=512)] | None = None


class Pose2D(_Msg):
    x: _COORD
    y: _COORD
    heading: _ANGLE


_UNIT = Annotated[float, Field(ge=-1.0, le=1.0)]
UNIT_TOLERANCE = 0.01  # how far from 1 a quaternion's norm may be (float32 rounding and more)


class Head(_Msg):
    """A tracked pose in the game's 3D frame: ``position`` in metres, ``orientation`` a
    unit quaternion ``[x, y, z, w]``. Relayed to the other players as it is."""

    position: tuple[_COORD, _COORD, _COORD]
    orientation: tuple[_UNIT, _UNIT, _UNIT, _UNIT]

    @model_validator(mode="after")
    def _unit_orientation(self) -> Self:
        # Relayed to every other player: a zero quaternion has no rotation to normalise to.
        norm = math.sqrt(sum(q * q for q in self.orientation))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise ValueError(
                f"orientation must be a unit quaternion [x, y, z, w]; its norm is {norm:.3g}"
            )
        return self


class Hand(Head):
    side: Literal["left", "right"]


class Pose(_Msg):
    type: Literal["pose"]
    seq: _COUNT
    t: _TIME | None = None  # the client's clock, for its own records; the server uses its own
    physical: Pose2D
    virtual: Pose2D
    # The virtual head (and hands) in 3D, for the other players' avatars; optional.
    head: Head | None = None
    hands: Annotated[list[Hand], Field(max_length=2)] | None = None

    # A field validator runs only for a pose that has hands (most have none).
    @field_validator("hands")
    @classmethod
    def _one_hand_a_side(cls, hands: list[Hand] | None) -> list[Hand] | None:
        if hands is not None and len({h.side for h in hands}) < len(hands):
            raise ValueError("hands has two of the same side")
        return hands


class Target(_Msg):
    type: Literal["target"]
    x: _COORD
    y: _COORD


class ResetDone(_Msg):
    type: Literal["reset_done"]
    reset_id: _COUNT


class Ping(_Msg):
    type: Literal["ping"]
    t: _TIME
    # The client's last measured round trip (s), so the server can trigger resets early
    # enough for the reset message to arrive in time.
    rtt: Annotated[float, Field(ge=0.0, le=10.0)] | None = None


class Bye(_Msg):
    type: Literal["bye"]


# Limits of what the room relays, in bytes of compact JSON.
MAX_EVENT_DATA = 1024
MAX_PROPS = 16 * 1024
_NAME = Annotated[str, Field(min_length=1, max_length=64)]


class Event(_Msg):
    """A game event (Photon's RaiseEvent): relayed to ``to``, or to everyone else."""

    type: Literal["event"]
    name: _NAME
    data: Any = None
    to: Annotated[str, Field(max_length=64)] | None = None

    @field_validator("data")
    @classmethod
    def _small(cls, data: Any) -> Any:
        _bounded(data, MAX_EVENT_DATA, "event data", ErrorCode.EVENT_TOO_LARGE)
        return data


class SetProps(_Msg):
    """Change shared room properties (a null value removes a key); with ``expect``, only
    if the properties are still at that version (compare-and-set)."""

    type: Literal["set_props"]
    props: Annotated[dict[_NAME, Any], Field(min_length=1, max_length=64)]
    expect: _COUNT | None = None

    @field_validator("props")
    @classmethod
    def _small(cls, props: dict[str, Any]) -> dict[str, Any]:
        _bounded(props, MAX_PROPS, "props", ErrorCode.PROPS_TOO_LARGE)
        return props


MAX_DEPTH = 32  # nesting of event data and props (the log encodes them a level deeper)


def _depth(value: Any, limit: int) -> int:
    """How deep ``value`` nests, counting at most to ``limit + 1`` (no recursion)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            if depth > limit:
                return depth
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return deepest


def _bounded(value: Any, limit: int, what: str, code: ErrorCode) -> None:
    if _depth(value, MAX_DEPTH) > MAX_DEPTH:
        raise ValueError(f"{what} nests deeper than {MAX_DEPTH} levels")
    try:
        size = len(orjson.dumps(value))
    except TypeError as exc:  # nesting too deep, or a number JSON cannot hold
        raise ValueError(f"{what} is not plain JSON: {exc}") from None
    if size > limit:
        # The error's type carries our code, so the reply names it (see _describe).
        raise PydanticCustomError(
            code.value,
            "{what} is {size} bytes of JSON; at most {limit}",
            {"what": what, "size": size, "limit": limit},
        )


ClientMessage = Annotated[
    Hello | Pose | Target | ResetDone | Ping | Bye | Event | SetProps,
    Field(discriminator="type"),
]
CLIENT_MESSAGE: TypeAdapter[ClientMessage] = TypeAdapter(ClientMessage)
KNOWN_TYPES = frozenset(
    {"hello", "pose", "target", "reset_done", "ping", "bye", "event", "set_props"}
)


_SIZE_CODES = {ErrorCode.EVENT_TOO_LARGE.value, ErrorCode.PROPS_TOO_LARGE.value}


def parse_client_message(raw: str | bytes) -> ClientMessage:
    """Parse one frame; raises :class:`ProtocolError` naming what is wrong."""
    if isinstance(raw, bytes):
        raise ProtocolError(ErrorCode.BINARY_FRAME, "frames are JSON text, not binary")
    # Strict validation: a number sent as a string, or a boolean for a number, is the
    # wrong type, not something to convert (JSON's arrays still fill the tuples: strict
    # JSON mode allows it). pydantic's parser takes NaN and the infinities (and 1e400),
    # which are not JSON: the typed fields refuse them (allow_inf_nan), but inside event
    # data or props they would be relayed as null. So orjson, which refuses them, parses
    # those messages first, and any frame that spells NaN or Infinity out or is not ASCII;
    # a pose is parsed once. (A number out of range in a field the server ignores is
    # ignored with it.)
    if raw.isascii() and "NaN" not in raw and "Infinity" not in raw:
        with contextlib.suppress(ValidationError):
            message = CLIENT_MESSAGE.validate_json(raw, strict=True)
            if not isinstance(message, Event | SetProps):
                return message
    try:
        data = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise ProtocolError(ErrorCode.BAD_JSON, f"not valid JSON: {exc}") from None
    try:
        return CLIENT_MESSAGE.validate_json(raw, strict=True)
    except ValidationError as exc:
        invalid = exc
    if not isinstance(data, dict):
        raise ProtocolError(ErrorCode.INVALID_MESSAGE, "a message must be a JSON object")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in KNOWN_TYPES:  # a list is not even hashable
        raise ProtocolError(ErrorCode.UNKNOWN_TYPE, f"unknown message type {kind!r}")
    if any(e["type"] == "json_invalid" for e in invalid.errors()):
        # Nested past the validator's own JSON limit, which orjson's is above: the check
        # on the parsed data names the field and its depth, where it can.
        try:
            CLIENT_MESSAGE.validate_python(data)
        except ValidationError as deeper:
            invalid = deeper
    codes = {e["type"] for e in invalid.errors()} & _SIZE_CODES
    code = ErrorCode(codes.pop()) if codes else ErrorCode.INVALID_MESSAGE
    raise ProtocolError(code, _describe(invalid))


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        where = ".".join(str(p) for p in err["loc"]) or "message"
        parts.append(f"{where}: {err['msg']}")
    return "; ".join(parts)
