"""A request's head has a size and a time limit (server/shell/http_protocol.py), on a real
uvicorn; ordinary and pipelined requests are served as before."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from server.shell import http_protocol
from tests.live_server import live_server


def _connect(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=5)


def _read_until_closed(sock: socket.socket, limit: float = 5.0) -> bytes:
    got, deadline = b"", time.monotonic() + limit
    sock.settimeout(limit)
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except ConnectionResetError:
            break
        if not chunk:
            break
        got += chunk
    return got


def _trickled_until_closed(sock: socket.socket, byte: bytes, limit: float = 5.0) -> float:
    """Send ``byte`` about every tenth of a second until the server hangs up; the seconds
    that took (``inf`` if it had not within ``limit``)."""
    t0 = time.monotonic()
    sock.settimeout(0.1)
    while time.monotonic() - t0 < limit:
        try:
            sock.sendall(byte)
            if sock.recv(1) == b"":
                return time.monotonic() - t0
        except TimeoutError:
            continue
        except OSError:
            return time.monotonic() - t0
    return float("inf")


def test_a_head_without_end_gets_431_and_the_connection_closes(tmp_path: Path) -> None:
    with live_server(tmp_path) as server, _connect(server.port) as sock:
        sock.sendall(f"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n".encode())
        line = b"X-Filler: " + b"a" * 1000 + b"\r\n"
        with pytest.raises(OSError):  # the server hangs up while we are still sending
            for _ in range(10_000):  # 10 MB, were it all taken
                sock.sendall(line)
        reply = _read_until_closed(sock)
        assert reply.startswith(b"HTTP/1.1 431"), reply[:200]
        assert b"over 32768 bytes" in reply


def test_one_endless_header_value_gets_431_too(tmp_path: Path) -> None:
    # httptools hands a header over only once its line ends: counted as it arrives.
    with live_server(tmp_path) as server, _connect(server.port) as sock:
        head = f"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-A: "
        sock.sendall(head.encode())
        with pytest.raises(OSError):
            for _ in range(10_000):
                sock.sendall(b"a" * 1000)  # no line end, ever
        reply = _read_until_closed(sock)
        assert reply.startswith(b"HTTP/1.1 431"), reply[:200]


def test_a_body_that_trickles_in_is_cut_off(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(http_protocol, "BODY_TIMEOUT", 0.5)
    with live_server(tmp_path) as server, _connect(server.port) as sock:
        sock.sendall(
            f"POST /v1/rooms HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
            "Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{".encode()
        )
        assert _trickled_until_closed(sock, b" ") < 2.0


def test_a_head_that_trickles_in_is_cut_off(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(http_protocol, "HEAD_TIMEOUT", 0.5)
    with live_server(tmp_path) as server, _connect(server.port) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\n")
        assert _trickled_until_closed(sock, b"X") < 2.0


def test_pipelined_and_keep_alive_requests_are_served(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(http_protocol, "HEAD_TIMEOUT", 0.5)
    with live_server(tmp_path) as server, _connect(server.port) as sock:
        request = f"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n".encode()
        sock.sendall(request * 2)  # pipelined: both heads in one packet
        got = b""
        sock.settimeout(5)
        while got.count(b"HTTP/1.1 200") < 2:
            chunk = sock.recv(65536)
            assert chunk, got
            got += chunk
        time.sleep(0.3)  # within the head timeout of the last response: a third request
        sock.sendall(request)
        assert sock.recv(65536).startswith(b"HTTP/1.1 200")
