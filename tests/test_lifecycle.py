"""Rooms and players over their lives: empty rooms close, lists page and filter and see
their writes, a dropped player holds nobody, implausible poses and early or unturned
``reset_done`` are refused, and the small defects of the shell stay fixed."""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
import websockets

from rdw_core.params import ControllerParams
from server.errors import CloseCode, ErrorCode
from server.shell.connection import Connection
from server.shell.service import LiveRoom, Service
from server.shell.settings import Settings
from tests.live_server import LiveServer, live_server
from tests.wsclient import (
    Player,
    ahttp,
    connect,
    http,
    new_room,
    new_space,
    run,
    seat,
    walk_to_wall,
)


async def players(server: LiveServer, n: int, width: float = 3.0) -> tuple[str, list[Player]]:
    base = server.http
    space = await new_space(base, width, 3)
    room = await new_room(base, max_players=n)
    joined = []
    for i in range(n):
        s = await seat(base, room, space, f"p{i}")
        joined.append(await Player.join(s["ws_url"], seat_token=s["seat_token"]))
    return room, joined


def test_closed_rooms_logs_are_deleted_after_the_retention_and_live_ones_kept(
    tmp_path: Path,
) -> None:
    # 2e-5 days is 1.7 s: rounds run every 0.86 s.
    with live_server(tmp_path, log_retention_days=2e-5, decision_workers=1) as server:
        closed = http("POST", f"{server.http}/v1/rooms", {})[1]["id"]
        live = http("POST", f"{server.http}/v1/rooms", {})[1]["id"]
        assert http("DELETE", f"{server.http}/v1/rooms/{closed}")[0] == 204
        assert http("GET", f"{server.http}/v1/rooms/{closed}/events")[0] == 200
        deadline = time.monotonic() + 30
        while http("GET", f"{server.http}/v1/rooms/{closed}/events")[0] != 404:
            assert time.monotonic() < deadline, "the closed room's log was kept"
            time.sleep(0.2)
        assert http("GET", f"{server.http}/v1/rooms/{closed}")[0] == 404
        assert http("GET", f"{server.http}/v1/rooms/{live}/events")[0] == 200


def test_a_long_log_is_exported_whole_and_in_order_page_by_page(tmp_path: Path) -> None:
    from server.shell import routes_rooms

    with live_server(tmp_path) as server:
        room = http("POST", f"{server.http}/v1/rooms", {})[1]["id"]
        # Two and a half pages of poses after the room's own first events.
        n = int(2.5 * routes_rooms.EXPORT_PAGE)
        rows = [(room, 1000 + i, 1.0 + i, "pose", "pl_x", {"i": i}) for i in range(n)]
        server.service.store.append_events(rows)
        lines = http("GET", f"{server.http}/v1/rooms/{room}/events")[1].splitlines()
        seqs = [json.loads(line)["seq"] for line in lines]
        assert seqs == sorted(set(seqs)) and seqs[-n:] == list(range(1000, 1000 + n))
        assert json.loads(lines[0])["kind"] == "room_created"
        status, text = http("GET", f"{server.http}/v1/rooms/{room}/events?format=csv")
        table = text.splitlines()
        assert status == 200 and table[0] == "seq,t,kind,player_id,data"
        assert [int(r.split(",")[0]) for r in table[1:]] == seqs
        last = f'{999 + n},{n:.6f},pose,pl_x,"{{""i"":{n - 1}}}"'
        assert table[-1] == last, table[-1]


def test_an_empty_room_closes_after_its_time_to_live(tmp_path: Path) -> None:
    with live_server(tmp_path, empty_room_ttl=0.3) as server:
        room = http("POST", f"{server.http}/v1/rooms", {})[1]["id"]
        deadline = time.monotonic() + 5
        while http("GET", f"{server.http}/v1/rooms/{room}")[1]["state"] != "closed":
            assert time.monotonic() < deadline, "the empty room stayed open"
            time.sleep(0.1)
        events = http("GET", f"{server.http}/v1/rooms/{room}/events")[1]
        closed = [json.loads(e) for e in events.splitlines() if '"room_closed"' in e]
        assert closed[0]["data"]["reason"] == "empty"


def test_rooms_are_listed_at_once_paged_and_filtered(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        base = server.http
        ids = []
        for _ in range(3):
            rid = http("POST", f"{base}/v1/rooms", {})[1]["id"]
            # Read-after-write: listed as soon as the 201 is back.
            assert rid in [r["id"] for r in http("GET", f"{base}/v1/rooms")[1]]
            ids.append(rid)
        assert http("DELETE", f"{base}/v1/rooms/{ids[0]}")[0] == 204
        page = [r["id"] for r in http("GET", f"{base}/v1/rooms?limit=2")[1]]
        rest = [r["id"] for r in http("GET", f"{base}/v1/rooms?limit=2&offset=2")[1]]
        assert page + rest == ids
        live = [r["id"] for r in http("GET", f"{base}/v1/rooms?state=live")[1]]
        assert live == ids[1:]
        assert [r["id"] for r in http("GET", f"{base}/v1/rooms?state=closed")[1]] == ids[:1]
        newest = [r["id"] for r in http("GET", f"{base}/v1/rooms?order=newest&limit=2")[1]]
        assert newest == ids[:0:-1]  # the dashboard's list: the newest, however many there were
        assert http("GET", f"{base}/v1/rooms?limit=0")[0] == 422
        assert http("GET", f"{base}/v1/rooms?state=gone")[0] == 422
        assert http("GET", f"{base}/v1/rooms?order=random")[0] == 422


def test_a_player_who_drops_mid_reset_holds_nobody(tmp_path: Path) -> None:
    with live_server(tmp_path, reset_timeout=10.0) as server:

        async def scenario() -> None:
            _, (a, b) = await players(server, 2)
            await b.pose(1.5, 1.0, 0.0, 0.0, 0.0)
            await walk_to_wall(a)
            reset = await a.expect("reset")
            await b.expect("reset")
            await b.close()
            t0 = time.monotonic()
            await a.finish_reset(reset)
            resume = await a.expect("resume")
            assert time.monotonic() - t0 < 2.0  # not the 10 s time-out
            assert resume["missing"] == [b.welcome["player_id"]]

        run(scenario, 30)


def test_teleports_and_spins_are_refused_and_not_counted(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            room, (a,) = await players(server, 1, width=8.0)
            await a.pose(1.0, 1.0, 0.0, 0.0, 0.0)
            await asyncio.sleep(0.1)
            await a.pose(7.0, 2.5, 0.0, 500.0, 0.0)  # 6 m in 0.1 s, 500 m virtual
            err = await a.expect("error")
            assert err["code"] == "implausible_pose" and "3 m/s" in err["message"]
            await asyncio.sleep(0.1)
            await a.pose(1.05, 1.0, 0.0, 0.05, 0.0)  # a real step is accepted
            for i in range(1, 6):  # spinning half a turn every 0.1 s
                await asyncio.sleep(0.1)
                await a.pose(1.05, 1.0, math.remainder(3.0 * i, 2 * math.pi), 0.05, 0.0)
            assert (await a.expect("error"))["code"] == "implausible_pose"
            await a.send(type="ping", t=0.0)
            await a.expect("pong")
            snap = (await ahttp("GET", f"{server.http}/v1/rooms/{room}"))[1]
            assert snap["players"][0]["virtual_distance"] < 0.1

        run(scenario, 20)


def test_tracking_that_recentres_is_taken_after_a_second(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            room, (a,) = await players(server, 1, width=8.0)
            await a.pose(1.0, 1.0, 0.0, 0.0, 0.0)
            for _ in range(14):  # the headset now says (6, 2) for 1.4 s
                await asyncio.sleep(0.1)
                await a.pose(6.0, 2.0, 0.0, 0.0, 0.0)
            snap = (await ahttp("GET", f"{server.http}/v1/rooms/{room}"))[1]
            assert snap["players"][0]["physical"][:2] == [6.0, 2.0]
            await a.poll()
            errors = [m for m in a.received if m["type"] == "error"]
            assert len(errors) == 1  # told once, not fourteen times

        run(scenario, 20)


def test_reset_done_only_for_a_sent_reset_and_only_when_facing(tmp_path: Path) -> None:
    # Decisions held back by a busy pool: the reset is open but not yet sent.
    with live_server(tmp_path, decision_workers=1, decision_deadline=5.0) as server:

        async def scenario() -> None:
            _, (a,) = await players(server, 1)
            loop = asyncio.get_running_loop()
            asyncio.run_coroutine_threadsafe(server.service.decisions.run(time.sleep, 3.0), loop)
            await asyncio.sleep(0.2)
            for i in range(26):  # to x = 2.75, past the reset line at 2.6, and stop
                await a.pose(1.5 + 0.05 * i, 1.5, 0.0, 0.05 * i, 0.0)
                await asyncio.sleep(0.05)
            await a.send(type="reset_done", reset_id=1)
            err = await a.expect("error")
            assert err["code"] == "reset_not_sent", err
            reset = await a.expect("reset", timeout=3)
            x, y, h, vx, vy = a.last_pose
            away = reset["heading"] + 2.0
            for i in range(1, 6):
                await asyncio.sleep(0.05)
                await a.pose(x, y, h + (away - h) * i / 5, vx, vy)
            await a.send(type="reset_done", reset_id=reset["reset_id"])
            err = await a.expect("error")
            assert err["code"] == "not_facing" and "deg away" in err["message"]
            await a.finish_reset(reset)
            await a.expect("resume")

        run(scenario, 30)


def test_a_spectator_that_sends_a_frame_is_not_dropped(tmp_path: Path) -> None:
    with live_server(tmp_path, ping_interval=0.3, ping_timeout=0.3) as server:

        async def scenario() -> None:
            room = await new_room(server.http)
            ws = await connect(f"ws://127.0.0.1:{server.port}/v1/rooms/{room}/spectate")
            await ws.send('{"type": "hello"}')
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.5:  # five keepalive rounds
                assert '"snapshot"' in str(await asyncio.wait_for(ws.recv(), 2))

        run(scenario, 20)


def test_a_socket_opened_before_its_room_was_deleted_gets_no_welcome(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            base = server.http
            space = await new_space(base, 3, 3)
            room = await new_room(base)
            s = await seat(base, room, space, "late")
            ws = await connect(s["ws_url"])
            assert (await ahttp("DELETE", f"{base}/v1/rooms/{room}"))[0] == 204
            await ws.send(
                json.dumps({"type": "hello", "protocol": 1, "seat_token": s["seat_token"]})
            )
            err = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert err["type"] == "error" and err["code"] == "room_closed"
            with pytest.raises(websockets.ConnectionClosed):
                await asyncio.wait_for(ws.recv(), 5)
            assert ws.close_code == CloseCode.ROOM_CLOSED

        run(scenario, 20)


@pytest.mark.parametrize("field", ["reconnect_token", "seat_token"])
def test_non_ascii_tokens_are_refused_cleanly(tmp_path: Path, field: str) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            base = server.http
            space = await new_space(base, 3, 3)
            room = await new_room(base)
            s = await seat(base, room, space, "a")
            ws = await connect(s["ws_url"])
            await ws.send(json.dumps({"type": "hello", "protocol": 1, field: "jeton-é-☃"}))
            err = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert err["code"] == "bad_token"
            with pytest.raises(websockets.ConnectionClosed):
                await asyncio.wait_for(ws.recv(), 5)
            assert ws.close_code == CloseCode.AUTH_FAILED

        run(scenario, 20)


def test_bursts_under_the_limit_are_forgiven(tmp_path: Path) -> None:
    with live_server(tmp_path, max_messages_per_second=20.0) as server:

        async def scenario() -> None:
            _, (a,) = await players(server, 1)
            # Three bursts of 120 at 20/s: about 270 messages over the limit in all, past
            # the 200 that close a flooding client, but each burst is forgiven.
            for _ in range(3):
                for _ in range(120):
                    await a.send(type="ping", t=0.0)
                await asyncio.sleep(1.3)
            await a.send(type="ping", t=9.0)
            while (await a.expect("pong"))["t"] != 9.0:
                pass
            # A client that keeps flooding is still closed.
            for _ in range(400):
                await a.send(type="ping", t=0.0)
            with pytest.raises(websockets.ConnectionClosed):
                await a.expect("never", timeout=5)
            assert a.ws.close_code == CloseCode.RATE_LIMITED

        run(scenario, 30)


class _StuckSocket:
    """A client that never reads: every send waits forever."""

    async def send_text(self, text: str) -> None:
        await asyncio.Event().wait()

    async def close(self, code: int = 1000) -> None:
        return None


def test_an_error_reply_to_a_full_queue_drops_the_reader(tmp_path: Path) -> None:
    async def scenario() -> None:
        service = Service(Settings.from_env({}, data_dir=tmp_path))
        try:
            live = LiveRoom(await room_of(service))
            conn = Connection(_StuckSocket(), "pl_x", maxsize=2)  # type: ignore[arg-type]
            live.conns["pl_x"] = conn
            for _ in range(4):
                service.send_error(conn, ErrorCode.INVALID_MESSAGE, "bad frame", live)
            assert conn.closed and service.metrics.value("fairwalk_slow_consumers_total") == 1
            assert "pl_x" not in live.conns
        finally:
            await service.stop()

    asyncio.run(asyncio.wait_for(scenario(), 20))


async def room_of(service: Service) -> Any:
    live = await service.create_room(
        owner=None,
        method="none",
        max_players=1,
        target_mode="client",
        params=ControllerParams(),
        config={},
    )
    return live.room


def test_a_huge_offset_is_a_422_not_a_500(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        assert http("GET", f"{server.http}/v1/rooms?offset={10**30}")[0] == 422
