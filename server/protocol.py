"""The WebSocket wire protocol, version 1: parse client messages, build server messages.

Client messages are parsed by one pydantic ``TypeAdapter`` over a union discriminated by
``type`` (built once: it is the fastest way pydantic offers). Server messages are plain
dicts serialised with orjson. ``docs/protocol.md`` documents both.
"""

from __future__ import annotations

import enum
from typing import Annotated, Any, Literal

import orjson
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

PROTOCOL_VERSION = 1

# Room coordinates are metres and rooms are at most 100 m across; anything past this is
# a client bug, not a pose.
_COORD = Annotated[float, Field(ge=-1e4, le=1e4)]
_ANGLE = Annotated[float, Field(ge=-1e3, le=1e3)]
_TIME = Annotated[float, Field(ge=-1e12, le=1e12)]


class ErrorCode(enum.StrEnum):
    """Stable codes of ``error`` messages."""

    BAD_JSON = "bad_json"
    UNKNOWN_TYPE = "unknown_type"
    INVALID_MESSAGE = "invalid_message"
    HELLO_REQUIRED = "hello_required"
    HELLO_TIMEOUT = "hello_timeout"
    UNSUPPORTED_PROTOCOL = "unsupported_protocol"
    BAD_TOKEN = "bad_token"
    TOKEN_EXPIRED = "token_expired"
    TOKEN_REUSED = "token_reused"
    WRONG_ROOM = "wrong_room"
    SEQ_BACKWARDS = "seq_backwards"
    POSE_OUTSIDE_SPACE = "pose_outside_space"
    UNKNOWN_RESET = "unknown_reset"
    TARGET_NOT_ALLOWED = "target_not_allowed"
    RATE_LIMITED = "rate_limited"
    FRAME_TOO_LARGE = "frame_too_large"
    SLOW_CONSUMER = "slow_consumer"
    ROOM_CLOSED = "room_closed"
    RESET_MISSED = "reset_missed"


class CloseCode(enum.IntEnum):
    """WebSocket close codes the server uses."""

    NORMAL = 1000
    GOING_AWAY = 1001  # server shutdown
    POLICY = 1008
    TOO_BIG = 1009
    PROTOCOL_ERROR = 4002
    AUTH_FAILED = 4003
    HELLO_TIMEOUT = 4004
    RATE_LIMITED = 4008
    REPLACED = 4009  # the same player connected again with their reconnect token
    ROOM_CLOSED = 4010


class _Msg(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True, allow_inf_nan=False)


class Hello(_Msg):
    type: Literal["hello"]
    protocol: int
    seat_token: Annotated[str, Field(max_length=512)] | None = None
    reconnect_token: Annotated[str, Field(max_length=512)] | None = None


class Pose2D(_Msg):
    x: _COORD
    y: _COORD
    heading: _ANGLE


class Pose(_Msg):
    type: Literal["pose"]
    seq: Annotated[int, Field(ge=0, le=2**53)]
    t: _TIME
    physical: Pose2D
    virtual: Pose2D


class Target(_Msg):
    type: Literal["target"]
    x: _COORD
    y: _COORD


class ResetDone(_Msg):
    type: Literal["reset_done"]
    reset_id: Annotated[int, Field(ge=0, le=2**53)]


class Ping(_Msg):
    type: Literal["ping"]
    t: _TIME
    # The client's last measured round trip (s), so the server can trigger resets early
    # enough for the reset message to arrive in time.
    rtt: Annotated[float, Field(ge=0.0, le=10.0)] | None = None


class Bye(_Msg):
    type: Literal["bye"]


ClientMessage = Annotated[
    Hello | Pose | Target | ResetDone | Ping | Bye, Field(discriminator="type")
]
CLIENT_MESSAGE: TypeAdapter[ClientMessage] = TypeAdapter(ClientMessage)
KNOWN_TYPES = frozenset({"hello", "pose", "target", "reset_done", "ping", "bye"})


class ProtocolError(Exception):
    """A client message that cannot be used; ``code`` goes into the ``error`` reply."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def parse_client_message(raw: str | bytes) -> ClientMessage:
    """Parse one frame; raises :class:`ProtocolError` naming what is wrong."""
    try:
        data = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise ProtocolError(ErrorCode.BAD_JSON, f"not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ProtocolError(ErrorCode.INVALID_MESSAGE, "a message must be a JSON object")
    kind = data.get("type")
    if kind not in KNOWN_TYPES:
        raise ProtocolError(ErrorCode.UNKNOWN_TYPE, f"unknown message type {kind!r}")
    try:
        return CLIENT_MESSAGE.validate_python(data)
    except ValidationError as exc:
        raise ProtocolError(ErrorCode.INVALID_MESSAGE, _describe(exc)) from None


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        where = ".".join(str(p) for p in err["loc"]) or "message"
        parts.append(f"{where}: {err['msg']}")
    return "; ".join(parts)


def dumps(message: dict[str, Any]) -> str:
    """Serialise a server message (orjson, as text for a WebSocket text frame)."""
    return orjson.dumps(message).decode()


def error(code: ErrorCode, message: str) -> dict[str, Any]:
    return {"type": "error", "code": code.value, "message": message}
