"""Bots on their sans-I/O connections (clients.sim_client.connection), as a load test runs
them (``run_fleet``: many on one loop, on asyncio's loop and on uvloop's): against a real
uvicorn they walk through resets, keep their rate and their ping, see each other in the
world, a bot whose connection drops comes back on its token, and a refused one counts as
failed."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import threading
import time
from collections.abc import Awaitable, Callable, Coroutine
from pathlib import Path
from typing import Any, TypeVar

import orjson
import pytest
import uvloop
from websockets.frames import Frame, Opcode
from websockets.http11 import Request
from websockets.server import ServerProtocol

from clients.sim_client.bot import Bot
from clients.sim_client.connection import CLOSE_TIMEOUT, WRITE_BACKLOG, Player
from clients.sim_client.load import run_fleet
from tests.live_server import live_server
from tests.wsclient import new_room, new_space

ROOMS = [(2.2, 2.2), (5.0, 5.0), (4.0, 3.0)]  # the small room makes resets happen
RATE, DURATION = 60.0, 6.0
T = TypeVar("T")


def run_on(loop: str, main: Coroutine[Any, Any, T]) -> T:
    """On asyncio's own loop, or on uvloop's, which ``fairwalk bots`` runs the fleet on."""
    if loop == "asyncio":
        return asyncio.run(main)
    with asyncio.Runner(loop_factory=uvloop.new_event_loop) as runner:
        return runner.run(main)


@pytest.mark.parametrize("loop", ["asyncio", "uvloop"])
def test_a_fleet_plays_fairly_keeps_its_rate_and_survives_a_drop(tmp_path: Path, loop: str) -> None:
    with live_server(tmp_path, reset_timeout=8.0) as server:

        async def scenario() -> list[Bot]:
            spaces = [await new_space(server.http, w, d) for w, d in ROOMS]
            room = await new_room(server.http, max_players=3)
            bots = [Bot(server.http, room, sp, name=f"bot{i}", rate=RATE, seed=i)
                    for i, sp in enumerate(spaces)]  # fmt: skip

            async def drop_mid_reset() -> None:
                await asyncio.sleep(1.0)
                while not all(b.reset is not None for b in bots):
                    await asyncio.sleep(0.005)
                await bots[1].kill_connection()

            saboteur = asyncio.create_task(drop_mid_reset())
            await asyncio.wait_for(run_fleet(bots, DURATION), 40)
            await asyncio.wait_for(saboteur, 1)
            return bots

        bots = run_on(loop, scenario())

    # (What every bot sees of the room, its walls and the schema, test_closed_loop checks
    # on Bot.run, which this shell runs too.) No errors, a ping a second, each answered.
    for b in bots:
        assert not b.stats.failed and sum(b.stats.errors.values()) == 0, b.stats.errors
        assert len(b.stats.rtts) >= DURATION - 2
    # The two bots that never dropped sent at their rate (a tenth lost to a busy machine at
    # most); the one that dropped lost its reconnect's back-off.
    for b in (bots[0], bots[2]):
        assert b.stats.poses_sent >= 0.9 * RATE * DURATION, b.stats.poses_sent
        assert b.stats.drops == 0 and b.stats.reconnects == 0
    assert bots[1].stats.drops == 1 and bots[1].stats.reconnects == 1
    ids_all = {b.player_id for b in bots}
    for b in bots:
        assert b.stats.peers_seen == ids_all - {b.player_id}
    # Resets happened, and every player got every one (the dropped one on its return).
    ids = [set(b.stats.reset_received) for b in bots]
    assert len(ids[0]) >= 2 and ids[0] == ids[1] == ids[2]
    for b in bots:
        assert b.stats.resumes >= len(ids[0]) - 1


def test_a_bot_refused_at_the_door_is_counted_failed(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> list[Bot]:
            space = await new_space(server.http, 5.0, 5.0)
            room = await new_room(server.http, max_players=1)
            bots = [Bot(server.http, room, space, name=f"b{i}", rate=RATE) for i in range(2)]
            await asyncio.wait_for(run_fleet(bots, 1.0), 20)
            return bots

        bots = run_on("uvloop", scenario())
    # One seat: one bot played, the other was refused its seat and played nothing.
    assert sorted(b.stats.failed for b in bots) == [False, True]
    played = next(b for b in bots if not b.stats.failed)
    assert played.stats.poses_sent > 0 and played.stats.connects == 1
    assert next(b for b in bots if b.stats.failed).stats.poses_sent == 0


# -- against a scripted server: the connection's own edge cases ----------------------------

WELCOME = {
    "type": "welcome", "reconnect_token": "tok", "target_mode": "client",
    "space": {"boundary": [[0, 0], [5, 0], [5, 5], [0, 5]]}, "params": {"buffer": 0.3},
}  # fmt: skip


class ScriptedBot(Bot):
    """A bot whose seat needs no HTTP API: it goes straight to ``url``."""

    def __init__(self, url: str, **options: Any) -> None:
        super().__init__("http://127.0.0.1:1", "rm_x", "sp_x", **options)
        self._url = url

    async def reserve_seat(self) -> dict[str, Any]:
        self._ws_url = self._url
        return {"seat_token": "seat"}

    async def room_gone(self) -> bool:
        return False


class Peer:
    """The server's end of one connection: websockets' sans-I/O server on asyncio streams."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer, self.ws = reader, writer, ServerProtocol()

    def flush(self) -> None:
        for chunk in self.ws.data_to_send():
            if chunk:
                self.writer.write(chunk)
            elif self.writer.can_write_eof():
                self.writer.write_eof()

    async def welcome(self) -> None:
        """Accept the handshake, read the hello, answer with a welcome."""
        while True:
            self.ws.receive_data(await self.reader.read(65536))
            for event in self.ws.events_received():
                if isinstance(event, Request):
                    self.ws.send_response(self.ws.accept(event))
                elif isinstance(event, Frame) and event.opcode is Opcode.TEXT:
                    self.flush()
                    self.ws.send_text(orjson.dumps(WELCOME))
                    self.flush()
                    return
            self.flush()

    async def drain(self) -> None:
        """Read (answering pings and the close) until the bot's side ends."""
        while data := await self.reader.read(65536):
            self.ws.receive_data(data)
            self.ws.events_received()
            self.flush()
        self.writer.close()


async def scripted(
    handler: Callable[[Peer], Awaitable[None]], rcvbuf: int = 0
) -> tuple[asyncio.Server, str]:
    sock = socket.socket()
    if rcvbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    server = await asyncio.start_server(lambda r, w: handler(Peer(r, w)), sock=sock)
    return server, f"ws://127.0.0.1:{sock.getsockname()[1]}/ws"


async def plain(peer: Peer) -> None:
    await peer.welcome()
    await peer.drain()


def callback_errors() -> list[dict[str, Any]]:
    """The running loop's unhandled callback errors, collected from now on."""
    seen: list[dict[str, Any]] = []
    asyncio.get_running_loop().set_exception_handler(lambda _, context: seen.append(context))
    return seen


@pytest.mark.parametrize("loop", ["asyncio", "uvloop"])
def test_a_run_ends_when_stopped_from_another_thread_or_before_it_began(loop: str) -> None:
    async def scenario() -> tuple[float, float, list[Bot]]:
        errors = callback_errors()
        server, url = await scripted(plain)
        bot, idle = ScriptedBot(url, rate=60.0), ScriptedBot(url, rate=60.0)
        t0 = time.monotonic()
        stopper = threading.Timer(0.5, bot.stop)  # a test thread, as the browser test's
        stopper.start()
        await asyncio.wait_for(bot.run(10.0), 5)
        stopped = time.monotonic() - t0
        idle.stop()
        t0 = time.monotonic()
        await asyncio.wait_for(idle.run(10.0), 5)
        before = time.monotonic() - t0
        server.close()
        assert errors == []
        return stopped, before, [bot, idle]

    stopped, before, (bot, idle) = run_on(loop, scenario())
    assert stopped < 2.0 and before < 1.0
    assert bot.stats.poses_sent > 0 and idle.stats.poses_sent == 0
    assert not bot.stats.failed and bot.stats.drops == 0 and idle.stats.drops == 0


@pytest.mark.parametrize("loop", ["asyncio", "uvloop"])
def test_a_close_from_the_server_mid_run_is_one_drop_then_a_reconnect(loop: str) -> None:
    connections = 0

    async def closes_the_first(peer: Peer) -> None:
        nonlocal connections
        connections += 1
        await peer.welcome()
        if connections == 1:
            # The room's close frame, and the TCP connection closed a while later: the
            # bot's ticks in between must neither raise nor send.
            await asyncio.sleep(0.4)
            peer.ws.send_close(1001, "going away")
            peer.flush()
            await asyncio.sleep(0.3)
            peer.writer.close()
            return
        await peer.drain()

    async def scenario() -> Bot:
        errors = callback_errors()
        server, url = await scripted(closes_the_first)
        bot = ScriptedBot(url, rate=60.0)
        await asyncio.wait_for(bot.run(2.0), 10)
        server.close()
        assert errors == []
        return bot

    bot = run_on(loop, scenario())
    assert bot.stats.drops == 1 and bot.stats.reconnects == 1 and not bot.stats.failed
    assert sum(bot.stats.errors.values()) == 0


def test_a_server_that_stops_reading_does_not_hang_the_run() -> None:
    async def scenario() -> tuple[Bot, float]:
        over = asyncio.Event()

        async def never_reads(peer: Peer) -> None:
            await peer.welcome()
            await over.wait()  # stalled, or half-open: never reads, never closes
            peer.writer.close()

        server, url = await scripted(never_reads, rcvbuf=4096)
        bot = ScriptedBot(url, rate=60.0)
        t0 = time.monotonic()
        await asyncio.wait_for(bot.run(1.0), 15)
        took = time.monotonic() - t0
        over.set()
        await asyncio.sleep(0.05)
        server.close()
        return bot, took

    bot, took = run_on("uvloop", scenario())
    # The close handshake gets no answer: the connection is dropped after its timeout.
    assert took < 1.0 + CLOSE_TIMEOUT + 2.0
    assert bot.stats.poses_sent > 0 and bot.stats.drops == 0


def test_a_pose_waits_while_the_socket_has_not_taken_the_last_ones() -> None:
    class Backlogged:
        """A link whose socket has taken nothing for a while."""

        def __init__(self) -> None:
            self.open = True
            self.backlog = WRITE_BACKLOG + 1
            self.heard_at = math.inf
            self.sent: list[bytes] = []

        def send(self, frames: list[bytes]) -> bool:
            self.sent += frames
            return True

    async def scenario() -> tuple[Bot, Backlogged]:
        bot = ScriptedBot("ws://127.0.0.1:1/ws", rate=100.0)
        bot.target_mode = "server"
        player, link = Player(bot), Backlogged()
        player.link = link  # type: ignore[assignment]
        player.deadline = time.monotonic() + 10
        player.next_tick = player.last = player.next_ping = time.monotonic()
        # Each tick called by hand, its own next one cancelled: a timer left behind fires
        # while asyncio.run shuts down, once a loaded machine has let its time come.
        for _ in range(2):
            player._tick()
            player._stop_ticking()
        waited = (len(link.sent), bot.stats.poses_sent)
        link.backlog = 0
        player._tick()
        player._stop_ticking()
        assert waited == (0, 0)
        return bot, link

    bot, link = asyncio.run(scenario())
    assert bot.stats.poses_sent == 1 and len(link.sent) == 2  # a pose and a ping


def test_a_run_that_ends_on_time_is_never_counted_a_drop_on_uvloop() -> None:
    # uvloop's timers run on a millisecond clock, up to a millisecond early: a run's end
    # must not be read off the clock again once its close handshake is done.
    async def scenario() -> list[Bot]:
        server, url = await scripted(plain)
        bots: list[Bot] = [ScriptedBot(url, rate=60.0) for _ in range(60)]
        await asyncio.wait_for(asyncio.gather(*(b.run(0.3) for b in bots)), 20)
        server.close()
        return bots

    bots = run_on("uvloop", scenario())
    assert [b.stats.drops for b in bots] == [0] * 60
    assert not any(b.stats.failed for b in bots)


@pytest.mark.parametrize("stop_at", [None, 0.8])
def test_a_reconnect_under_way_gives_up_at_the_deadline_or_a_stop(stop_at: float | None) -> None:
    async def scenario() -> tuple[Bot, float, int]:
        connections = 0
        over = asyncio.Event()

        async def drops_then_never_answers(peer: Peer) -> None:
            nonlocal connections
            connections += 1
            if connections == 1:
                await peer.welcome()
                await asyncio.sleep(0.5)
                peer.writer.transport.abort()  # a drop half a second in
                return
            await over.wait()  # accepts TCP, never answers the handshake
            peer.writer.close()

        server, url = await scripted(drops_then_never_answers)
        bot = ScriptedBot(url, rate=60.0)
        if stop_at is not None:
            threading.Timer(stop_at, bot.stop).start()
        t0 = time.monotonic()
        await asyncio.wait_for(bot.run(1.0 if stop_at is None else 30.0), 20)
        took = time.monotonic() - t0
        over.set()
        await asyncio.sleep(0.1)
        server.close()
        return bot, took, connections

    bot, took, connections = run_on("uvloop", scenario())
    # The deadline at 1 s, or the stop at 0.8 s, ends the run, not the connect's timeout.
    assert took < 1.5, took
    assert bot.stats.drops == 1 and not bot.stats.failed and connections == 2


def test_a_cancelled_run_leaves_no_connection_behind() -> None:
    async def scenario() -> tuple[Player, bool]:
        server, url = await scripted(plain)
        bot = ScriptedBot(url, rate=60.0)
        await bot.join()
        player = bot._player
        assert player is not None and player.link is not None
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(bot.run(30.0), 0.5)  # a caller that gives up
        transport = player.link.transport
        gone = transport is None or transport.is_closing()
        await asyncio.sleep(0.1)
        server.close()
        return player, gone

    player, gone = run_on("uvloop", scenario())
    assert gone and player.timer is None
