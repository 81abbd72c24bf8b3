"""uvicorn's sans-I/O WebSocket protocol, guarded against a peer that sends but never reads.

uvicorn (0.58) answers every ping at once, whatever is already waiting to be sent, and
closes a socket gracefully, which waits for its output to drain. A client that floods
pings and never reads therefore grew the server by megabytes a second, and held them for
as long as it kept the connection open: the keepalive's close, the hello timeout's refusal
and the close after a session all waited on a peer that would never read. Two guards:

- a ping that arrives while the output is above its high-water mark gets no pong
  (RFC 6455, 5.5.3, lets a pong answer only the latest of several pings);
- a transport closed while it still has output to send gives up after ``ABORT_AFTER``
  seconds and drops the connection (when the service closes a socket, uvicorn first waits
  its own ``close_timeout``, 10 s, for the peer's reply: 15 s in all).

The app's own frames wait for the output to drain (uvicorn's ``send``), so only the
protocol's pongs could grow it unbounded. But the kernel's own send buffer grows by itself
to megabytes (Linux tunes it up to ``tcp_wmem``'s 4 MiB): a player who reads slowly took
minutes of world snapshots into it, read them a minute late, and the service never saw a
full queue to call them a slow consumer. A socket's send buffer is set to
``SEND_BUFFER`` instead (Linux doubles it for its own bookkeeping), a second or more of
what a room sends even to a far-away player, so the backlog comes back up to the service.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from typing import Any, cast

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

ABORT_AFTER = 5.0  # seconds a closing socket may take to deliver what it still has to send
SEND_BUFFER = 64 * 1024  # bytes of SO_SNDBUF


class _Transport:
    """A transport whose ``close`` turns into ``abort`` when the output does not drain."""

    def __init__(self, transport: asyncio.Transport, loop: asyncio.AbstractEventLoop) -> None:
        self._transport = transport
        self._loop = loop
        self.abort_timer: asyncio.TimerHandle | None = None
        # The calls of every frame, bound once rather than looked up on each.
        self.write = transport.write
        self.is_closing = transport.is_closing
        self.get_write_buffer_size = transport.get_write_buffer_size
        self.pause_reading = transport.pause_reading  # after each message the app takes
        self.resume_reading = transport.resume_reading

    def close(self) -> None:
        self._transport.close()
        if self.abort_timer is None and self._transport.get_write_buffer_size():
            self.abort_timer = self._loop.call_later(ABORT_AFTER, self._transport.abort)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


class GuardedWebSocketProtocol(WebSocketsSansIOProtocol):
    """``ws="websockets-sansio"`` with the two guards of this module."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # uvloop's transports are not asyncio.Transport subclasses, but have its methods.
        guarded = _Transport(cast(asyncio.Transport, transport), self.loop)
        sock = transport.get_extra_info("socket")
        if sock is not None and sock.family in (socket.AF_INET, socket.AF_INET6):
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
        super().connection_made(cast(asyncio.Transport, guarded))

    def connection_lost(self, exc: Exception | None) -> None:
        timer = getattr(self.transport, "abort_timer", None)
        if timer is not None:
            timer.cancel()
        super().connection_lost(exc)

    def handle_ping(self) -> None:
        # What the ping's bytes produced: its pong, and the reply to a close that came in
        # the same read, which goes out whatever the backlog.
        output = self.conn.data_to_send()
        if self.writable.is_set() or self.conn.close_rcvd is not None:
            self.transport.write(b"".join(output))
        # else the peer is not reading what it already has: no pong (RFC 6455, 5.5.3)
