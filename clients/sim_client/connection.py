"""A bot's connection and clock: the I/O shell around the protocol logic of
:class:`clients.sim_client.bot.Bot`, which does no I/O of its own.

Each connection is websockets' sans-I/O client protocol on a plain asyncio transport (any
event loop's, uvloop's too), and each pose one timer callback on the loop: a load test's
hundreds of bots then cost their process a fifth less per pose than three asyncio tasks
a bot, a sleep per pose and websockets' asyncio ``send`` did (bench/bench_load.py prints
the bots' share). Bots of a load test start at their own offsets within a period, so their
poses arrive spread out, as headsets' do, not in bursts that would charge the server a
queue the headsets never make.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
import ssl
import time
from collections.abc import Callable, Coroutine, Sequence
from typing import Any, Protocol, cast

import orjson
from websockets.client import ClientProtocol
from websockets.exceptions import InvalidHandshake, InvalidURI
from websockets.frames import Frame, Opcode
from websockets.http11 import Response
from websockets.protocol import State
from websockets.uri import parse_uri

from clients.errors import ClientError, JoinRefusedError
from clients.sim_client.stats import BotStats

OPEN_TIMEOUT = 5.0  # s for the handshake and the welcome
CLOSE_TIMEOUT = 2.0  # s the server has to close the connection after ours or its close
MAX_MESSAGE = 1 << 20  # bytes, as websockets' own default
PING_EVERY = 1.0  # s between the protocol's pings, which the service answers at once
# A connection that has said nothing for this long (no pong to a ping a second) is dead,
# as websockets' own keepalive (20 s ping interval and timeout) would find it.
SILENT_FOR = 20.0  # s
# A pose is not written while this much is still unsent: the bot waits for its socket, as
# ``await send`` waited, rather than counting poses the kernel never took.
WRITE_BACKLOG = 64 * 1024  # bytes

# What joining or rejoining can meet: counted as a failed bot, not raised out of a run.
JOIN_FAILURES = (OSError, ClientError, TimeoutError, InvalidHandshake, InvalidURI)


class Headset(Protocol):
    """The protocol logic this shell drives (:class:`clients.sim_client.bot.Bot`'s)."""

    rate: float
    record: bool
    frames: list[str]
    reconnect_tries: int
    stats: BotStats

    @property
    def ws_url(self) -> str: ...
    @property
    def stopping(self) -> bool: ...
    @property
    def reconnect_credentials(self) -> dict[str, str]: ...
    def hello_frame(self, credentials: dict[str, str]) -> bytes: ...
    def welcomed(self, msg: dict[str, Any]) -> None: ...
    def on_frame(self, raw: str | bytes) -> None: ...
    def tick(self, dt: float, now: float) -> list[bytes]: ...
    def ping_frame(self, now: float) -> bytes: ...
    def bye_frame(self) -> bytes: ...
    async def reserve_seat(self) -> dict[str, Any]: ...
    async def room_gone(self) -> bool: ...


class _Link(asyncio.Protocol):
    """One bot's WebSocket: the handshake, ``hello`` and ``welcome``, then frames both ways."""

    def __init__(self, bot: Headset, url: str, credentials: dict[str, str]) -> None:
        loop = asyncio.get_running_loop()
        self.bot = bot
        self.ws = ClientProtocol(parse_uri(url), max_size=MAX_MESSAGE)
        self.credentials = credentials
        self.welcome: asyncio.Future[None] = loop.create_future()
        self.lost: asyncio.Future[None] = loop.create_future()
        self.transport: asyncio.Transport | None = None
        self._welcomed = False
        self._parts: list[bytes] = []
        self._text = True
        self._closing_timer = False
        self.heard_at = time.monotonic()  # when the service last said anything
        # Read, so that a failed join nobody awaits any more never warns (a cancelled
        # connect can fail it after the caller has gone).
        self.welcome.add_done_callback(lambda f: f.cancelled() or f.exception())

    # -- asyncio's side ------------------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # A stream transport (uvloop's is one without deriving from asyncio's class).
        self.transport = cast(asyncio.Transport, transport)
        self.ws.send_request(self.ws.connect())
        self._flush()

    def data_received(self, data: bytes) -> None:
        self.heard_at = time.monotonic()
        self.ws.receive_data(data)
        try:
            self._events()
        except Exception as exc:  # a frame the bot could not take: counted, then dropped
            self.bot.stats.errors[f"client_{type(exc).__name__}"] += 1
            self.abort()
            return
        self._flush()

    def eof_received(self) -> bool | None:
        self.ws.receive_eof()
        self._events()
        self._flush()
        # asyncio closes the transport, which waits for unsent bytes: a peer that has
        # stopped reading would hold it (and the run) open for ever.
        self._drop_later()
        return None

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.welcome.done():
            self.welcome.set_exception(ConnectionError("closed before the welcome"))
        if not self.lost.done():
            self.lost.set_result(None)

    # -- the bot's side ------------------------------------------------------------------

    @property
    def open(self) -> bool:
        """Frames can be sent: welcomed, and no close begun by either side."""
        transport = self.transport
        return (
            self._welcomed
            and self.ws.state is State.OPEN
            and transport is not None
            and not transport.is_closing()
        )

    @property
    def backlog(self) -> int:
        """Bytes written and not yet taken by the socket."""
        return self.transport.get_write_buffer_size() if self.transport is not None else 0

    def send(self, frames: Sequence[bytes]) -> bool:
        """Text frames, written at once; False (nothing sent) once the connection is not
        :attr:`open`."""
        if not self.open:
            return False
        for frame in frames:
            self.ws.send_text(frame)
        self._flush()
        return True

    def close(self) -> None:
        """A normal close, then the TCP connection (the server's, or dropped after a while
        whatever state it is in)."""
        with contextlib.suppress(Exception):  # already closing or closed: nothing to say
            self.ws.send_close(1000)
        self._flush()
        self._drop_later()

    def abort(self) -> None:
        if self.transport is not None:
            self.transport.abort()

    # -- between the two -----------------------------------------------------------------

    def _flush(self) -> None:
        transport = self.transport
        if transport is None or transport.is_closing():
            return  # not connected yet, or gone: nothing can be written
        for chunk in self.ws.data_to_send():
            if chunk:
                transport.write(chunk)
            elif transport.can_write_eof():  # the protocol's end of the stream
                transport.write_eof()
        if self.ws.close_expected():
            self._drop_later()

    def _drop_later(self) -> None:
        """The server closes the TCP connection after the close handshake; if it has not
        within :data:`CLOSE_TIMEOUT`, it is dropped (not closed, which would wait for a
        stalled peer to read). Once per connection; harmless once it has closed."""
        if self.transport is not None and not self._closing_timer:
            self._closing_timer = True
            asyncio.get_running_loop().call_later(CLOSE_TIMEOUT, self.transport.abort)

    def _events(self) -> None:
        for event in self.ws.events_received():
            if isinstance(event, Response):
                if self.ws.handshake_exc is not None:
                    self._refused(self.ws.handshake_exc)
                else:
                    self.ws.send_text(self.bot.hello_frame(self.credentials))
            elif isinstance(event, Frame):
                self._frame(event)

    def _frame(self, frame: Frame) -> None:
        # Control frames (ping, pong, close) the protocol answers itself.
        if frame.opcode in (Opcode.TEXT, Opcode.BINARY):
            self._text = frame.opcode is Opcode.TEXT
            self._parts = [bytes(frame.data)]
        elif frame.opcode is Opcode.CONT:
            self._parts.append(bytes(frame.data))
        else:
            return
        if not frame.fin:
            return
        data = self._parts[0] if len(self._parts) == 1 else b"".join(self._parts)
        self._parts = []
        raw: str | bytes = data.decode() if self._text and self.bot.record else data
        if self._welcomed:
            self.bot.on_frame(raw)
            return
        if self.bot.record:
            self.bot.frames.append(str(raw))
        msg = orjson.loads(raw)
        if msg.get("type") == "welcome":
            self._welcomed = True
            self.bot.welcomed(msg)
            self.welcome.set_result(None)
        elif msg.get("type") == "error":
            self._refused(JoinRefusedError(msg["code"], msg["message"]))

    def _refused(self, exc: Exception) -> None:
        if not self.welcome.done():
            self.welcome.set_exception(exc)
        self.close()


class Player:
    """A bot's run: joined, then ticking on the loop's timer until its deadline, and
    reconnected with its token after a drop (backing off, and asking the service whether
    the room is gone)."""

    def __init__(self, bot: Headset) -> None:
        self.bot = bot
        self.deadline = math.inf
        self.period = 1.0 / bot.rate
        self.link: _Link | None = None
        self.next_tick = self.last = self.next_ping = 0.0
        self.timer: asyncio.TimerHandle | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        # Set once the run is to end (its deadline, or stop()): a connection that closes
        # after it is the end, not a drop, whatever the clock says (uvloop's timers run a
        # millisecond early); a reconnect under way gives up at once.
        self.finished = False
        self._over: asyncio.Event | None = None

    async def join(self) -> None:
        seat = await self.bot.reserve_seat()
        await self._connect({"seat_token": seat["seat_token"]})

    async def play(self, duration: float, offset: float = 0.0) -> None:
        """Play ``duration`` seconds from now, the first pose ``offset`` seconds in."""
        bot = self.bot
        self.loop = asyncio.get_running_loop()
        self.finished, self._over = False, asyncio.Event()
        now = time.monotonic()
        self.deadline = now + duration
        self.next_tick = self.last = now + offset
        # The first ping a second in: the first second of a load test is its joins (seats,
        # handshakes, rooms starting), whose latency is not the poses' that the pings time.
        self.next_ping = self.next_tick + PING_EVERY
        ended = _call_at(self.deadline, self.finish)
        try:
            while self.link is not None:
                link = self.link
                if self.finished or bot.stopping:
                    self.finish()  # stopped before the run, or while it reconnected
                else:
                    self._schedule()
                await link.lost
                self._stop_ticking()
                if self.finished or bot.stopping:
                    return
                bot.stats.drops += 1
                if not await self._reconnect():
                    if not (self.finished or bot.stopping):  # stopping while away is no failure
                        bot.stats.failed = True
                    return
        finally:
            ended.cancel()
            self._stop_ticking()
            if self.link is not None:
                self.link.abort()  # cancelled, say: no connection left behind (else a no-op)

    def finish(self) -> None:
        """Bye, and a normal close (the run ends when the connection has closed)."""
        self.finished = True
        if self._over is not None:
            self._over.set()
        self._stop_ticking()
        if self.link is not None:
            self.link.send([self.bot.bye_frame()])
            self.link.close()

    def finish_soon(self) -> None:
        """:meth:`finish`, from any thread, on the loop the run plays on (if it plays)."""
        loop = self.loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile: run over
                loop.call_soon_threadsafe(self.finish)

    def abort(self) -> None:
        """Drop the connection without a word, as a crashed headset would."""
        if self.link is not None:
            self.link.abort()

    async def _connect(self, credentials: dict[str, str]) -> None:
        loop = asyncio.get_running_loop()
        url = parse_uri(self.bot.ws_url)
        link = _Link(self.bot, self.bot.ws_url, credentials)
        tls = _tls() if url.secure else None
        transport, _ = await asyncio.wait_for(
            loop.create_connection(lambda: link, url.host, url.port, ssl=tls), OPEN_TIMEOUT
        )
        try:
            await asyncio.wait_for(link.welcome, OPEN_TIMEOUT)
        except BaseException:
            transport.abort()
            raise
        self.link = link

    async def _reconnect(self) -> bool:
        delay = 0.1
        for _ in range(self.bot.reconnect_tries):
            if time.monotonic() >= self.deadline or self.finished or self.bot.stopping:
                return False
            if not await self._unless_over(asyncio.sleep(delay)):
                return False
            try:
                if not await self._unless_over(self._connect(self.bot.reconnect_credentials)):
                    return False
                self.bot.stats.reconnects += 1
                return True
            except JOIN_FAILURES:
                delay = min(5.0, delay * 2)
            if await self.bot.room_gone():
                return False
        return False

    async def _unless_over(self, step: Coroutine[Any, Any, None]) -> bool:
        """Run ``step`` unless the run ends first (its deadline, or stop()): then it is
        cancelled and this gives False. Its exceptions are raised."""
        over = self._over
        assert over is not None
        task = asyncio.ensure_future(step)
        ending = asyncio.ensure_future(over.wait())
        try:
            await asyncio.wait({task, ending}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            ending.cancel()
        if task.done():
            task.result()
            return True
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError, *JOIN_FAILURES):
            await task
        return False

    def _schedule(self) -> None:
        now = time.monotonic()
        if self.next_tick < now:  # back from a reconnect: the clock starts again
            self.next_tick = self.last = now
        self.timer = _call_at(self.next_tick, self._tick)

    def _stop_ticking(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None

    def _tick(self) -> None:
        link = self.link
        now = time.monotonic()
        if link is None or self.finished or now >= self.deadline or not link.open:
            return  # the run or the connection is ending: the run's loop takes it on
        if now - link.heard_at > SILENT_FOR:
            link.abort()  # a dead peer: dropped, and reconnected
            return
        self.next_tick += self.period
        if link.backlog > WRITE_BACKLOG:
            # The socket has not taken the last frames: this pose waits (the walker with
            # it), as ``await send`` would have; the next tick's dt covers the time.
            self.timer = _call_at(self.next_tick, self._tick)
            return
        dt, self.last = min(now - self.last, 0.25), now
        try:
            frames = self.bot.tick(dt, now)
        except Exception as exc:  # counted, and played on after a reconnect
            self.bot.stats.errors[f"client_{type(exc).__name__}"] += 1
            link.abort()
            return
        if now >= self.next_ping:
            frames.append(self.bot.ping_frame(now))
            self.next_ping += PING_EVERY * math.ceil((now - self.next_ping) / PING_EVERY + 1e-9)
        link.send(frames)
        # A fixed rate: a late tick is followed at once by the next.
        self.timer = _call_at(self.next_tick, self._tick)


def _call_at(when: float, callback: Callable[[], None]) -> asyncio.TimerHandle:
    """``callback`` at ``time.monotonic()`` = ``when``, on the running loop's own clock
    (asyncio's is that one; uvloop's is libuv's, a millisecond one)."""
    loop = asyncio.get_running_loop()
    return loop.call_at(loop.time() + (when - time.monotonic()), callback)


@functools.cache
def _tls() -> ssl.SSLContext:
    """One client context for every ``wss://`` connection: loading the CA bundle took
    tens of milliseconds of the loop each time."""
    return ssl.create_default_context()
