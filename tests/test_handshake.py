"""The session's opening in the pure layer: tokens, versions and clocks passed in."""

from __future__ import annotations

import json
from itertools import count

import pytest

from server.errors import CloseCode, ErrorCode, ProtocolError
from server.room.handshake import close_code, open_session
from server.room.room import Room
from server.room.tokens import SeatSigner
from tests.spaces import rectangle_table


def _setup() -> tuple[Room, SeatSigner, str]:
    n = count()
    room = Room("rm_a", tokens=lambda: f"reconnect-{next(n)}")
    signer = SeatSigner(b"k" * 32, lambda: f"nonce-{next(n)}")
    room.reserve_seat("pl_1", "ana", "sp", rectangle_table(3, 3), now=100.0)
    return room, signer, signer.issue("rm_a", "pl_1", expires=115.0)


def _hello(**fields: object) -> str:
    return json.dumps({"type": "hello", "protocol": 1, **fields})


def _refused(room: Room, signer: SeatSigner, frame: str, now: float) -> tuple[str, int]:
    with pytest.raises(ProtocolError) as info:
        open_session(room, frame, signer, now)
    return info.value.code.value, int(close_code(info.value))


def test_a_seat_token_opens_once_and_only_before_it_expires() -> None:
    room, signer, token = _setup()
    assert _refused(room, signer, _hello(seat_token=token), now=115.5) == (
        ErrorCode.TOKEN_EXPIRED,
        CloseCode.AUTH_FAILED,
    )
    player, effects = open_session(room, _hello(seat_token=token), signer, now=114.0)
    assert player == "pl_1" and effects
    assert _refused(room, signer, _hello(seat_token=token), now=114.5)[0] == "token_reused"


def test_bad_openings_are_named() -> None:
    room, signer, token = _setup()
    other = SeatSigner(b"x" * 32, lambda: "n").issue("rm_a", "pl_1", expires=115.0)
    cases = {
        _hello(seat_token=other): ("bad_token", 4003),
        _hello(seat_token=signer.issue("rm_b", "pl_1", 115.0)): ("wrong_room", 4003),
        _hello(seat_token="x.y"): ("bad_token", 4003),
        _hello(reconnect_token="nope"): ("bad_token", 4003),
        _hello(reconnect_token="ünïcode"): ("bad_token", 4003),  # once a TypeError
        _hello(): ("bad_token", 4003),
        json.dumps({"type": "hello", "protocol": 9, "seat_token": token}): (
            "unsupported_protocol",
            4002,
        ),
        json.dumps({"type": "ping", "t": 0}): ("hello_required", 4002),
        "not json": ("bad_json", 4002),
    }
    for frame, want in cases.items():
        assert _refused(room, signer, frame, now=101.0) == want, frame


def test_a_reconnect_token_rejoins_the_same_player() -> None:
    room, signer, token = _setup()
    open_session(room, _hello(seat_token=token), signer, now=101.0)
    room.disconnect("pl_1", now=102.0)
    reconnect = room.players["pl_1"].reconnect_token
    player, _ = open_session(room, _hello(reconnect_token=reconnect), signer, now=103.0)
    assert player == "pl_1" and room.players["pl_1"].connected
