"""Seat tokens: HMAC-signed, bound to one room and one player, short-lived, single use.

A token is ``base64url(room_id.player_id.expires_ms.nonce).base64url(hmac_sha256)``. The
signature proves the server issued it; the room remembers redeemed nonces so a token works
once. Reconnect tokens are random secrets held by the room itself.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from server.protocol import ErrorCode, ProtocolError


def load_or_create_secret(data_dir: Path) -> bytes:
    """The signing secret kept in ``data_dir/secret.key``, generated on first start."""
    path = data_dir / "secret.key"
    if path.exists():
        secret = path.read_bytes()
        if len(secret) >= 32:
            return secret
    data_dir.mkdir(parents=True, exist_ok=True)
    secret = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(secret)
    return secret


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode()


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


@dataclass(frozen=True)
class SeatClaim:
    room_id: str
    player_id: str
    expires: float
    nonce: str


class SeatSigner:
    def __init__(self, secret: bytes) -> None:
        self._secret = secret

    def issue(self, room_id: str, player_id: str, expires: float) -> str:
        nonce = secrets.token_hex(8)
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
        return SeatClaim(t_room, t_player, expires, nonce)
