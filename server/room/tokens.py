"""Seat tokens: HMAC-signed, bound to one room and one player, short-lived, single use.

A token is ``base64url(room_id.player_id.expires_ms.nonce).base64url(hmac_sha256)``. The
signature proves the server issued it; the room remembers redeemed nonces so a token works
once. Pure: the secret, the nonces and the clock come from the caller.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
from collections.abc import Callable
from dataclasses import dataclass

from server.errors import ErrorCode, ProtocolError


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode()


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


@dataclass(frozen=True)
class SeatClaim:
    room_id: str
    player_id: str
    nonce: str


class SeatSigner:
    """Issues and checks seat tokens; ``nonces`` makes the single-use part (the shell
    passes a CSPRNG, tests a counter), so this module reads no randomness itself."""

    def __init__(self, secret: bytes, nonces: Callable[[], str]) -> None:
        self._secret = secret
        self._nonces = nonces

    def issue(self, room_id: str, player_id: str, expires: float) -> str:
        nonce = self._nonces()
        payload = f"{room_id}.{player_id}.{int(expires * 1000)}.{nonce}".encode()
        sig = hmac.new(self._secret, payload, hashlib.sha256).digest()
        return f"{_b64(payload)}.{_b64(sig)}"

    def verify(self, token: str, room_id: str, now: float) -> SeatClaim:
        """The claim of a valid token for ``room_id``; :class:`ProtocolError` otherwise."""
        try:
            raw_payload, raw_sig = token.split(".")
            payload, sig = _unb64(raw_payload), _unb64(raw_sig)
            good = hmac.compare_digest(
                hmac.new(self._secret, payload, hashlib.sha256).digest(), sig
            )
            t_room, t_player, t_exp, nonce = payload.decode().split(".")
            expires = int(t_exp) / 1000
        except (ValueError, UnicodeDecodeError):
            raise ProtocolError(ErrorCode.BAD_TOKEN, "the seat token is malformed") from None
        if not good:
            raise ProtocolError(ErrorCode.BAD_TOKEN, "the seat token's signature is wrong")
        if t_room != room_id:
            raise ProtocolError(ErrorCode.WRONG_ROOM, "the seat token is for another room")
        if now > expires:
            raise ProtocolError(ErrorCode.TOKEN_EXPIRED, "the seat token has expired")
        return SeatClaim(t_room, t_player, nonce)
