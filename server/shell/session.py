"""A player's and a spectator's WebSocket: the pump between a socket and its room.

The opening (hello, tokens) is decided by the pure :mod:`server.room.handshake`; this
module only receives frames, applies the limits that need a clock, and feeds the room.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from typing import Any

import orjson
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState

from server.errors import CloseCode, ErrorCode, ProtocolError
from server.room.effects import Close
from server.room.handshake import close_code, open_session
from server.room.messages import Error, encode
from server.room.protocol import parse_client_message
from server.shell.connection import Connection
from server.shell.service import LiveRoom, Service

log = logging.getLogger("fairwalk")


class RateLimiter:
    """Token bucket: ``rate`` messages a second with a burst of two seconds' worth.

    ``strikes`` counts messages over the limit in the current run of them; a calm second
    forgives them, so only a client that keeps flooding is closed.
    """

    FORGIVE_AFTER = 1.0

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = 2 * rate
        self.last = time.monotonic()
        self.strikes = 0
        self.last_strike = -math.inf

    def allow(self, now: float) -> bool:
        self.tokens = min(2 * self.rate, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1:
            self.tokens -= 1
            if now - self.last_strike >= self.FORGIVE_AFTER:
                self.strikes = 0
            return True
        self.strikes += 1
        self.last_strike = now
        return False


async def spectate(
    service: Service, websocket: WebSocket, room_id: str, interval: float = 0.1
) -> None:
    """A read-only stream of room snapshots, ten a second, until the client leaves."""
    live = service.rooms.get(room_id)
    if live is None and service.cluster is not None:
        code, message, close = await _not_here(service, room_id, "spectate")
        if code is not ErrorCode.ROOM_CLOSED:  # held, or last held, by another process
            await websocket.accept()
            await _refuse(websocket, code, message, close)
            return
    if live is not None and live.spectators >= service.settings.max_spectators:
        await websocket.accept()
        await _refuse(
            websocket,
            ErrorCode.SPECTATORS_FULL,
            f"the room already has {service.settings.max_spectators} spectators",
            CloseCode.POLICY,
        )
        return
    if live is not None:
        live.spectators += 1  # counted before the first await, so the cap holds
    try:
        await websocket.accept()
    except BaseException:
        if live is not None:
            live.spectators -= 1
        raise
    # Frames from a spectator mean nothing, but must be read: unread, they stall the
    # socket's keepalive and the spectator is dropped as dead.
    reader = asyncio.create_task(_discard_frames(websocket))
    try:
        await _stream_snapshots(service, websocket, room_id, interval, reader)
    finally:
        reader.cancel()
        if live is not None:
            live.spectators -= 1


async def _stream_snapshots(
    service: Service,
    websocket: WebSocket,
    room_id: str,
    interval: float,
    reader: asyncio.Task[None],
) -> None:
    try:
        while not reader.done():
            live = service.rooms.get(room_id)
            if live is None:
                await websocket.send_text(encode_json({"type": "closed", "room_id": room_id}))
                await websocket.close(CloseCode.ROOM_CLOSED)
                return
            snapshot = live.room.snapshot()
            snapshot["type"] = "snapshot"
            snapshot["server_time"] = service.now()
            # A spectator that stops reading only stalls its own task, never a room.
            await asyncio.wait_for(websocket.send_text(encode_json(snapshot)), 5.0)
            await asyncio.sleep(interval)
    except (WebSocketDisconnect, RuntimeError, TimeoutError, OSError):
        return
    except TypeError:  # a snapshot that would not encode: end this stream, not the room
        log.exception("room %s: snapshot not encodable", room_id)
        with contextlib.suppress(Exception):
            await websocket.close(CloseCode.INTERNAL_ERROR)


async def _discard_frames(websocket: WebSocket) -> None:
    with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
        while await _receive_frame(websocket) is not None:
            pass


async def player_session(service: Service, websocket: WebSocket, room_id: str) -> None:
    await websocket.accept()
    live = service.rooms.get(room_id)
    if live is None:
        await _refuse(websocket, *await _not_here(service, room_id))
        return
    try:
        raw = await asyncio.wait_for(_receive_frame(websocket), service.settings.hello_timeout)
    except TimeoutError:
        await _refuse(
            websocket,
            ErrorCode.HELLO_TIMEOUT,
            f"no hello within {service.settings.hello_timeout:g} s",
            CloseCode.HELLO_TIMEOUT,
        )
        return
    except WebSocketDisconnect:
        return
    if raw is None:
        return
    if frame_size(raw) > service.settings.max_frame:
        await _refuse(
            websocket,
            ErrorCode.FRAME_TOO_LARGE,
            f"frames are limited to {service.settings.max_frame} bytes",
            CloseCode.TOO_BIG,
        )
        return
    try:
        player_id, effects = open_session(live.room, raw, service.signer, service.now())
    except ProtocolError as exc:
        await _refuse(websocket, exc.code, exc.message, close_code(exc))
        return
    old = live.conns.get(player_id)
    conn = Connection(websocket, player_id, service.settings.outgoing_queue)
    service.dispatch(live, [e for e in effects if isinstance(e, Close)])
    if old is not None and old is not conn:
        old.close(CloseCode.REPLACED)
    live.conns[player_id] = conn
    service.dispatch(live, [e for e in effects if not isinstance(e, Close)])
    try:
        await _pump(service, live, conn)
    finally:
        if live.conns.get(player_id) is conn:
            del live.conns[player_id]
            service.dispatch(live, live.room.disconnect(player_id, service.now()))
        conn.close(CloseCode.NORMAL)
        # Let queued frames (an error, say) and the close frame go out before the
        # handler returns and the server drops the socket.
        await conn.wait_closed()


async def _pump(service: Service, live: LiveRoom, conn: Connection) -> None:
    limiter = RateLimiter(service.settings.max_messages_per_second)
    ws = conn.websocket
    taken = 0
    while not conn.closed:
        taken += 1
        if taken % 8 == 0:
            # A receive with frames already buffered does not yield; without this, one
            # busy player would hold the loop while everyone else's pings wait.
            await asyncio.sleep(0)
        try:
            raw = await _receive_frame(ws)
        except WebSocketDisconnect:
            return
        if raw is None:
            return
        service.metrics.messages_in.inc()
        if frame_size(raw) > service.settings.max_frame:
            service.send_error(
                conn,
                ErrorCode.FRAME_TOO_LARGE,
                f"frames are limited to {service.settings.max_frame} bytes",
                live,
            )
            conn.close(CloseCode.TOO_BIG)
            return
        if not limiter.allow(time.monotonic()):
            if limiter.strikes == 1 or limiter.strikes % 50 == 0:
                service.send_error(
                    conn,
                    ErrorCode.RATE_LIMITED,
                    f"over {service.settings.max_messages_per_second:g} messages/s",
                    live,
                )
            if limiter.strikes > 200:
                conn.close(CloseCode.RATE_LIMITED)
                return
            continue
        try:
            message = parse_client_message(raw)
        except ProtocolError as exc:
            service.send_error(conn, exc.code, exc.message, live)
            continue
        if live.room.closed:
            return
        try:
            effects = live.room.handle(conn.player_id, message, service.now())
        except Exception:  # a bug in one message must not take the room down
            log.exception("room %s failed on a message", live.room.room_id)
            service.send_error(
                conn, ErrorCode.INVALID_MESSAGE, "the server could not apply that message", live
            )
            continue
        service.dispatch(live, effects)


def frame_size(raw: str | bytes) -> int:
    """A frame's size in bytes, as the limit is stated (a text frame arrives decoded: one
    character of it may have been four bytes)."""
    if isinstance(raw, bytes) or raw.isascii():
        return len(raw)
    return len(raw.encode())


async def _receive_frame(ws: WebSocket) -> str | bytes | None:
    message = await ws.receive()
    if message["type"] == "websocket.disconnect":
        return None
    text = message.get("text")
    if text is not None:
        return str(text)
    data = message.get("bytes")
    return bytes(data) if data is not None else b""


async def _not_here(
    service: Service, room_id: str, socket: str = "ws"
) -> tuple[ErrorCode, str, int]:
    """Why a socket (``ws`` or ``spectate``) for a room this process does not hold is
    refused: in a cluster, the room's process is gone (4011), or another holds it (4012,
    that process's URL for the same socket in the message); else the room is closed
    (4010)."""
    if service.cluster is not None:
        with contextlib.suppress(Exception):  # Redis away: say what this process knows
            node_id, node = await service.cluster.owner(room_id)
            if node_id is not None and node_id != service.cluster.node_id:
                if node is None:
                    return (
                        ErrorCode.ROOM_INTERRUPTED,
                        f"room {room_id} was on process {node_id}, which is gone",
                        CloseCode.ROOM_INTERRUPTED,
                    )
                return (
                    ErrorCode.ROOM_ELSEWHERE,
                    f"room {room_id} is on process {node_id}: "
                    f"{node.ws_url}/v1/rooms/{room_id}/{socket}",
                    CloseCode.ROOM_ELSEWHERE,
                )
    return ErrorCode.ROOM_CLOSED, "no live room with that id", CloseCode.ROOM_CLOSED


async def _refuse(ws: WebSocket, code: ErrorCode, message: str, close: int) -> None:
    with contextlib.suppress(Exception):
        if ws.application_state is WebSocketState.CONNECTED:
            await ws.send_text(encode(Error(code=code, message=message)))
            await ws.close(close)


def encode_json(data: dict[str, Any]) -> str:
    return orjson.dumps(data).decode()
