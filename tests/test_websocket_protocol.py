"""A peer that floods pings and never reads costs the server a bounded buffer, for a bounded
time (server/shell/websocket_protocol.py), on a real uvicorn."""

from __future__ import annotations

import asyncio
import base64
import concurrent.futures
import contextlib
import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from server.shell import websocket_protocol
from server.shell.websocket_protocol import GuardedWebSocketProtocol
from tests.live_server import LiveServer, live_server
from tests.wsclient import Player, connect, http, new_room, new_space, run, seat


def _ws_protocols(server: LiveServer) -> list[GuardedWebSocketProtocol]:
    state = server.server.server_state
    return [p for p in list(state.connections) if isinstance(p, GuardedWebSocketProtocol)]


def _on_loop(protocol: GuardedWebSocketProtocol, fn: Callable[[], Any]) -> Any:
    """``fn()`` run on the server's event loop, which owns the transport."""
    done: concurrent.futures.Future[Any] = concurrent.futures.Future()
    protocol.loop.call_soon_threadsafe(lambda: done.set_result(fn()))
    return done.result(timeout=5)


def _ping(payload: bytes) -> bytes:
    # A client frame is masked; a zero mask sends the payload as it is.
    return bytes([0x89, 0x80 | len(payload)]) + b"\0\0\0\0" + payload


def _open_unread_socket(port: int, path: str) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)  # the 101 alone: nothing after it is ever read
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def _flood(sock: socket.socket, seconds: float) -> None:
    pings = _ping(b"x" * 125) * 500
    sock.settimeout(0.2)
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        # The server may stop reading for a moment, or drop us.
        with contextlib.suppress(TimeoutError, OSError):
            sock.sendall(pings)


def test_a_ping_flood_that_is_never_read_is_bounded_and_dropped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(websocket_protocol, "ABORT_AFTER", 0.5)
    with live_server(tmp_path, ping_interval=0.5, ping_timeout=1.0, hello_timeout=30) as server:
        _, room = http("POST", f"{server.http}/v1/rooms", {})
        sock = _open_unread_socket(server.port, f"/v1/rooms/{room['id']}/ws")
        try:
            flood = threading.Thread(target=_flood, args=(sock, 1.5), daemon=True)
            flood.start()
            time.sleep(1.0)
            (protocol,) = _ws_protocols(server)
            backlog = _on_loop(protocol, protocol.transport.get_write_buffer_size)
            # Unguarded, every ping's pong waits in the buffer: 12 MB within a second here.
            # Guarded, the high-water mark and the pongs of the reads before the transport
            # said so (275 KB once, in a loaded run).
            assert backlog <= 1024 * 1024, backlog
            flood.join(timeout=5)
            # Still connected, still not reading: dropped after the keepalive's timeout
            # (0.5 + 1.0 s) and the abort (0.5 s), rather than held open for ever.
            deadline = time.monotonic() + 8
            while _ws_protocols(server) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not _ws_protocols(server), "the unread socket is still held"
        finally:
            sock.close()


def test_a_reading_client_still_gets_its_pongs(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        _, room = http("POST", f"{server.http}/v1/rooms", {})

        async def scenario() -> None:
            ws = await connect(f"ws://127.0.0.1:{server.port}/v1/rooms/{room['id']}/ws")
            for _ in range(3):
                latency = await (await ws.ping())
                assert latency < 2.0
            await ws.close()

        run(scenario, 15)


def _text_frame(text: str) -> bytes:
    payload = text.encode()
    assert len(payload) < 2**16
    length = (
        bytes([0x80 | len(payload)])
        if len(payload) < 126
        else bytes([0xFE]) + len(payload).to_bytes(2, "big")
    )
    return bytes([0x81]) + length + b"\0\0\0\0" + payload  # masked with zeros


def test_a_player_who_stops_reading_is_found_slow_while_the_room_goes_on(
    tmp_path: Path,
) -> None:
    """The kernel's send buffer, left to tune itself, took megabytes of a room's frames
    for a player who did not read them, and the service never saw them queue up."""
    settings = {"outgoing_queue": 8, "ping_interval": 60.0, "ping_timeout": 60.0}
    with live_server(tmp_path, **settings) as server:
        base = server.http

        async def scenario() -> None:
            space = await new_space(base, 4, 4)
            room = await new_room(base)
            quiet = await seat(base, room, space, "quiet")
            sock = _open_unread_socket(server.port, f"/v1/rooms/{room}/ws")
            try:
                hello = '{"type":"hello","protocol":1,"seat_token":"%s"}'
                sock.sendall(_text_frame(hello % quiet["seat_token"]))
                loud = await seat(base, room, space, "loud")
                sender = await Player.join(loud["ws_url"], seat_token=loud["seat_token"])
                metrics = server.service.metrics
                t0 = time.monotonic()
                while metrics.value("fairwalk_slow_consumers_total") < 1:
                    assert time.monotonic() - t0 < 30, "never found slow"
                    # 20 events a second of 900 bytes, the event limit, to the quiet one.
                    await sender.send(
                        type="event", name="pad", data={"x": "a" * 900}, to=quiet["player_id"]
                    )
                    await asyncio.sleep(0.05)
                await sender.send(type="event", name="still", data={})  # the room goes on
            finally:
                sock.close()

        run(scenario, 50)
