"""uvicorn's httptools protocol, with the limits on a request's head and body it lacks.

httptools keeps every header it is sent, with no limit (a header's value grows until its
line ends), and uvicorn waits for a request's head, and then its body, for as long as they
keep trickling in. One connection sending header lines without end took the server to
900 MB; a few hundred sending a byte every two seconds held as many sockets for ever, until
new players could not connect. So:

- a request's head over ``MAX_HEAD_BYTES`` gets ``431`` and the connection closes (nginx
  allows 32 KiB by default; a browser's head is a few hundred bytes). The bytes are counted
  as they arrive, so one endless header value is caught as well as many headers;
- the head must be complete ``HEAD_TIMEOUT`` seconds after the connection opens, or after
  the previous response on it, and the body ``BODY_TIMEOUT`` seconds after the head, or the
  connection closes. (The body's size has its own limit, ``max_body``, in the app.)
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEAD_BYTES = 32 * 1024
HEAD_TIMEOUT = 10.0  # seconds
BODY_TIMEOUT = 30.0  # seconds: the 2 MiB body limit at 70 kB/s


class _HeadTooLargeError(Exception):
    pass


class GuardedHttpProtocol(HttpToolsProtocol):
    """``http="httptools"`` with a size and a time limit on each request's head, and a
    time limit on its body."""

    head_bytes = 0  # of the head under way, as parsed
    head_received = 0  # of the head under way, as received (a header not yet ended too)
    in_head = True
    head_too_large = False
    timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._await_head()

    def connection_lost(self, exc: Exception | None) -> None:
        self._stop_timer()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        # httptools hands a header over only once its line ends: until then its value grows
        # inside the parser, unseen by on_header. What arrived while the head is still
        # under way counts, whole chunks at a time (at most one chunk past the limit).
        if self.in_head and not self.transport.is_closing():
            self.head_received += len(data)
            if self.head_received > MAX_HEAD_BYTES:
                self.head_too_large = True
                self.send_400_response("")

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
        self.in_head, self.head_received = False, 0
        self._stop_timer()
        upgrading = self.parser.should_upgrade()
        super().on_headers_complete()
        if not upgrading:  # an upgrade hands this transport to the WebSocket protocol
            self.timer = self.loop.call_later(BODY_TIMEOUT, self._late)

    def on_message_complete(self) -> None:
        self._stop_timer()  # the body is in
        super().on_message_complete()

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
        self.in_head, self.head_received = True, 0
        self._stop_timer()
        self.timer = self.loop.call_later(HEAD_TIMEOUT, self._late)

    def _stop_timer(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None

    def _late(self) -> None:
        self.timer = None
        if not self.transport.is_closing():
            self.transport.close()
