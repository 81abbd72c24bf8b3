"""Bots close the loop against a real server: what players rely on, checked end to end."""

from __future__ import annotations

import asyncio
from pathlib import Path

import shapely

from clients.sim_client.bot import Bot
from tests.live_server import live_server
from tests.test_schema import validate_server_frames
from tests.wsclient import new_room, new_space

ROOMS = [(2.2, 2.2), (5.0, 5.0), (4.0, 3.0)]  # the small room makes resets happen


def test_bots_in_three_rooms_play_fairly_and_survive_a_drop(tmp_path: Path) -> None:
    with live_server(tmp_path, reset_timeout=8.0) as server:

        async def scenario() -> list[Bot]:
            spaces = [await new_space(server.http, w, d) for w, d in ROOMS]
            room = await new_room(server.http, max_players=3)
            bots = [Bot(server.http, room, sp, name=f"bot{i}", rate=60, seed=i, record=True)
                    for i, sp in enumerate(spaces)]  # fmt: skip
            for b in bots:
                await b.join()
            # The second reset comes 5.3-5.8 s in on an idle machine: 9.5 s leave it room on a
            # loaded one (a clean clone's suite once saw only the first in 7 s).
            runs = [asyncio.create_task(b.run(9.5)) for b in bots]

            async def drop_mid_reset() -> None:
                await asyncio.sleep(2.0)
                while not all(b.reset is not None for b in bots):
                    await asyncio.sleep(0.005)
                await bots[1].kill_connection()

            saboteur = asyncio.create_task(drop_mid_reset())
            await asyncio.wait_for(asyncio.gather(*runs), 40)
            await asyncio.wait_for(saboteur, 1)
            return bots

        bots = asyncio.run(scenario())

    for bot in bots:
        st = bot.stats
        assert not st.failed
        assert sum(st.errors.values()) == 0, st.errors
        # The physical walk never leaves the room.
        assert bot.space is not None
        room = bot.space.walkable
        outside = [s for s in bot.samples if not room.covers(shapely.Point(s.px, s.py))]
        assert outside == []
        # Between a reset and its resume the virtual position does not move.
        by_reset: dict[int, set[tuple[float, float]]] = {}
        for s in bot.samples:
            if s.reset_id is not None:
                by_reset.setdefault(s.reset_id, set()).add((s.vx, s.vy))
        assert all(len(v) == 1 for v in by_reset.values())
        assert st.segments == sorted(set(st.segments))
    # Every frame the server sent validates against the published schema.
    seen = set().union(*(validate_server_frames(b.frames) for b in bots))
    assert {"welcome", "world", "reset", "resume", "gains", "pong"} <= seen
    # The shared world: each bot saw the two others, never itself.
    ids_all = {b.player_id for b in bots}
    for b in bots:
        assert b.stats.worlds > 0
        assert b.stats.peers_seen == ids_all - {b.player_id}
    # Resets happened; every player of the room got every reset and its resume.
    ids = [set(b.stats.reset_received) for b in bots]
    assert len(ids[0]) >= 2
    assert ids[0] == ids[1] == ids[2]
    for b in bots:
        assert b.stats.resumes >= len(ids[0]) - 1
    # The dropped bot came back with its reconnect token; the others kept playing.
    assert bots[1].stats.drops == 1 and bots[1].stats.reconnects == 1
    assert all(b.stats.drops == 0 for b in (bots[0], bots[2]))


def test_bots_in_a_fairwalk_room_turn_under_planned_rotation_gains(tmp_path: Path) -> None:
    with live_server(tmp_path, reset_timeout=8.0) as server:

        async def scenario() -> list[Bot]:
            spaces = [await new_space(server.http, w, d) for w, d in ((2.5, 2.5), (4.0, 4.0))]
            room = await new_room(server.http, max_players=2, method="fairwalk")
            bots = [Bot(server.http, room, sp, name=f"bot{i}", rate=60, seed=i, record=True)
                    for i, sp in enumerate(spaces)]  # fmt: skip
            for b in bots:
                await b.join()
            await asyncio.wait_for(asyncio.gather(*(b.run(6.0) for b in bots)), 30)
            return bots

        bots = asyncio.run(scenario())

    gains = [g for b in bots for g in b.stats.rotation_gains]
    planned = [g for g in gains if g != 1.0]
    assert planned, gains  # turns toward new targets got a rotation gain
    assert all(0.8 - 1e-9 <= g <= 1.49 + 1e-9 for g in gains)
    for bot in bots:
        assert not bot.stats.failed and sum(bot.stats.errors.values()) == 0, bot.stats.errors
        assert bot.space is not None
        room = bot.space.walkable
        assert all(room.covers(shapely.Point(s.px, s.py)) for s in bot.samples)
    assert "gains" in set().union(*(validate_server_frames(b.frames) for b in bots))
