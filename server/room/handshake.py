"""The opening of a player's session, inside the pure layer (as python-websockets keeps its
handshake in its sans-I/O core): the first frame in, the player and effects out."""

from __future__ import annotations

from server.errors import CloseCode, ErrorCode, ProtocolError
from server.room.effects import Effect
from server.room.protocol import PROTOCOL_VERSION, Hello, parse_client_message
from server.room.room import Room
from server.room.tokens import SeatSigner

AUTH_CODES = frozenset(
    {ErrorCode.BAD_TOKEN, ErrorCode.TOKEN_EXPIRED, ErrorCode.TOKEN_REUSED, ErrorCode.WRONG_ROOM}
)


def open_session(
    room: Room, first_frame: str | bytes, signer: SeatSigner, now: float
) -> tuple[str, list[Effect]]:
    """Check the ``hello`` and redeem its seat or reconnect token.

    Returns the player's id and the room's effects; raises :class:`ProtocolError` naming
    what is wrong (:func:`close_code` says how to close the socket then).
    """
    hello = parse_client_message(first_frame)
    if not isinstance(hello, Hello):
        raise ProtocolError(ErrorCode.HELLO_REQUIRED, "the first message must be hello")
    if hello.protocol != PROTOCOL_VERSION:
        raise ProtocolError(
            ErrorCode.UNSUPPORTED_PROTOCOL,
            f"protocol {hello.protocol} is not supported; use {PROTOCOL_VERSION}",
        )
    if hello.seat_token:
        claim = signer.verify(hello.seat_token, room.room_id, now)
        return claim.player_id, room.connect(claim.player_id, claim.nonce, now)
    if hello.reconnect_token:
        return room.reconnect(hello.reconnect_token, now)
    raise ProtocolError(ErrorCode.BAD_TOKEN, "hello needs a seat_token or reconnect_token")


def close_code(error: ProtocolError) -> CloseCode:
    if error.code is ErrorCode.ROOM_CLOSED:
        return CloseCode.ROOM_CLOSED
    return CloseCode.AUTH_FAILED if error.code in AUTH_CODES else CloseCode.PROTOCOL_ERROR
