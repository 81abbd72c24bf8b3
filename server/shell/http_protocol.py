"""uvicorn's httptools protocol, with the two limits on a request's head that it lacks.

httptools keeps every header line it is sent, with no limit, and uvicorn waits for a
request's head for as long as it keeps trickling in. One connection sending header lines
without end took the server to 900 MB; a few hundred sending a byte every two seconds held
as many sockets for ever, until new players could not connect. So:

- a request line and headers over ``MAX_HEAD_BYTES`` get ``431`` and the connection closes
  (nginx allows 32 KiB by default; a browser's head is a few hundred bytes);
- a request's head must be complete ``HEAD_TIMEOUT`` seconds after the connection opens,
  or after the previous response on it, or the connection closes.
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEAD_BYTES = 32 * 1024
HEAD_TIMEOUT = 10.0  # seconds


class _HeadTooLargeError(Exception):
    pass


class GuardedHttpProtocol(HttpToolsProtocol):
    """``http="httptools"`` with a size and a time limit on each request's head."""

    head_bytes = 0
    head_too_large = False
    head_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._await_head()

    def connection_lost(self, exc: Exception | None) -> None:
        self._head_done()
        super().connection_lost(exc)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self.head_bytes = 0

    def on_url(self, url: bytes) -> None:
        self._count(len(url))
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count(len(name) + len(value) + 4)  # ": " and CRLF
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._head_done()
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # The next request on this connection, unless one is under way already (pipelined:
        # its head came in before this response went out).
        if not self.transport.is_closing() and self.cycle.response_complete:
            self._await_head()

    def send_400_response(self, msg: str) -> None:
        # httptools reports an error raised in a callback as a parse error, which uvicorn
        # answers with 400: the head that was too large gets its own status.
        if not self.head_too_large:
            super().send_400_response(msg)
            return
        body = f"the request's head is over {MAX_HEAD_BYTES} bytes".encode()
        self.transport.write(
            b"HTTP/1.1 431 Request Header Fields Too Large\r\n"
            b"content-type: text/plain; charset=utf-8\r\n"
            b"content-length: " + str(len(body)).encode() + b"\r\nconnection: close\r\n\r\n" + body
        )
        self.transport.close()

    def _count(self, n: int) -> None:
        self.head_bytes += n
        if self.head_bytes > MAX_HEAD_BYTES:
            self.head_too_large = True
            raise _HeadTooLargeError

    def _await_head(self) -> None:
        self._head_done()
        self.head_timer = self.loop.call_later(HEAD_TIMEOUT, self._head_late)

    def _head_done(self) -> None:
        if self.head_timer is not None:
            self.head_timer.cancel()
            self.head_timer = None

    def _head_late(self) -> None:
        self.head_timer = None
        if not self.transport.is_closing():
            self.transport.close()
