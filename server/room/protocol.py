"""The WebSocket wire protocol, version 1: what clients send, parsed.

Client messages are parsed by one pydantic ``TypeAdapter`` over a union discriminated by
``type`` (built once: it is the fastest way pydantic offers). What the server sends is in
:mod:`server.room.messages`. ``docs/protocol.md`` documents both.
"""

from __future__ import annotations

from typing import Annotated, Literal

import orjson
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from rdw_core.space import MAX_COORD
from server.errors import ErrorCode, ProtocolError

PROTOCOL_VERSION = 1

# Rooms lie within MAX_COORD metres of their origin; anything past that is a client bug.
_COORD = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD)]
_ANGLE = Annotated[float, Field(ge=-1e3, le=1e3)]
_TIME = Annotated[float, Field(ge=-1e12, le=1e12)]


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
