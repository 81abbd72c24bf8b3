"""Exceptions raised by the server package.

Tree::

    ServerError
     +-- RoomError        a request about a room that cannot be served (full, closed)
     +-- ProtocolError    a client message or credential that cannot be used; has a code
"""

from __future__ import annotations

import enum


class ErrorCode(enum.StrEnum):
    """Stable codes of ``error`` messages."""

    BAD_JSON = "bad_json"
    BINARY_FRAME = "binary_frame"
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
    RESET_NOT_SENT = "reset_not_sent"
    NOT_FACING = "not_facing"
    IMPLAUSIBLE_POSE = "implausible_pose"
    TARGET_NOT_ALLOWED = "target_not_allowed"
    RATE_LIMITED = "rate_limited"
    FRAME_TOO_LARGE = "frame_too_large"
    SLOW_CONSUMER = "slow_consumer"
    ROOM_CLOSED = "room_closed"
    SPECTATORS_FULL = "spectators_full"
    EVENT_TOO_LARGE = "event_too_large"
    EVENT_RATE_LIMITED = "event_rate_limited"
    UNKNOWN_PLAYER = "unknown_player"
    PROPS_TOO_LARGE = "props_too_large"
    PROPS_CONFLICT = "props_conflict"
    RESET_MISSED = "reset_missed"
    ROOM_INTERRUPTED = "room_interrupted"
    ROOM_ELSEWHERE = "room_elsewhere"


class CloseCode(enum.IntEnum):
    """WebSocket close codes the server uses."""

    NORMAL = 1000
    GOING_AWAY = 1001  # server shutdown
    POLICY = 1008
    TOO_BIG = 1009
    INTERNAL_ERROR = 1011
    PROTOCOL_ERROR = 4002
    AUTH_FAILED = 4003
    HELLO_TIMEOUT = 4004
    RATE_LIMITED = 4008
    REPLACED = 4009  # the same player connected again with their reconnect token
    ROOM_CLOSED = 4010
    ROOM_INTERRUPTED = 4011  # a cluster's process holding the room is gone
    ROOM_ELSEWHERE = 4012  # a cluster's other process holds the room: the message says where


class ServerError(Exception):
    """Root of every error the server raises on purpose."""


class RoomError(ServerError):
    """A request about a room that cannot be served (full, closed, bad settings)."""


class ProtocolError(ServerError):
    """A client message that cannot be used; ``code`` goes into the ``error`` reply."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
