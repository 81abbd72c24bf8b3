"""Bots on their sans-I/O connections (clients.sim_client.connection), as a load test runs
them (``run_fleet``: many on one loop, on asyncio's loop and on uvloop's): against a real
uvicorn they walk through resets, keep their rate and their ping, see each other in the
world, a bot whose connection drops comes back on its token, and a refused one counts as
failed."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from pathlib import Path
from typing import Any, TypeVar

import pytest
import shapely
import uvloop

from clients.sim_client.bot import Bot
from clients.sim_client.load import run_fleet
from tests.live_server import live_server
from tests.test_schema import validate_server_frames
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
            bots = [Bot(server.http, room, sp, name=f"bot{i}", rate=RATE, seed=i, record=True)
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

    for bot in bots:
        st = bot.stats
        assert not st.failed
        assert sum(st.errors.values()) == 0, st.errors
        assert bot.space is not None
        room = bot.space.walkable
        assert [s for s in bot.samples if not room.covers(shapely.Point(s.px, s.py))] == []
        # Frozen in the world between a reset and its resume.
        by_reset: dict[int, set[tuple[float, float]]] = {}
        for s in bot.samples:
            if s.reset_id is not None:
                by_reset.setdefault(s.reset_id, set()).add((s.vx, s.vy))
        assert all(len(v) == 1 for v in by_reset.values())
        # A ping a second, each answered.
        assert len(st.rtts) >= DURATION - 2
    # The two bots that never dropped sent at their rate (a tenth lost to a busy machine at
    # most); the one that dropped lost its reconnect's back-off.
    for b in (bots[0], bots[2]):
        assert b.stats.poses_sent >= 0.9 * RATE * DURATION, b.stats.poses_sent
        assert b.stats.drops == 0 and b.stats.reconnects == 0
    assert bots[1].stats.drops == 1 and bots[1].stats.reconnects == 1
    # Every frame the server sent validates against the published schema.
    seen = set().union(*(validate_server_frames(b.frames) for b in bots))
    assert {"welcome", "world", "reset", "resume", "gains", "pong"} <= seen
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
