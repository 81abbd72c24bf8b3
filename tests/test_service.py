"""The service over real sockets: uvicorn on an ephemeral loopback port, websockets client."""

from __future__ import annotations

import asyncio
import json
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import websockets

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable, table_key
from rdw_core.space import PhysicalSpace
from server.shell.service import Service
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


@pytest.fixture
def srv(tmp_path: Path) -> Iterator[LiveServer]:
    with live_server(tmp_path, reset_timeout=1.5, hello_timeout=0.5, seat_ttl=3.0) as s:
        yield s


async def join_three(srv: LiveServer) -> tuple[str, list[Player]]:
    base = srv.http
    spaces = [await new_space(base, 3, 3), await new_space(base, 5, 5), await new_space(base, 8, 4)]
    room = await new_room(base, method="bottleneck", max_players=3)
    players = []
    for i, sp in enumerate(spaces):
        s = await seat(base, room, sp, f"p{i}")
        players.append(await Player.join(s["ws_url"], seat_token=s["seat_token"]))
    return room, players


def test_a_wall_resets_every_player_and_all_resume(srv: LiveServer) -> None:
    async def scenario() -> None:
        room, (a, b, c) = await join_three(srv)
        await b.pose(2.5, 2.5, 0.0, 10, 10)
        await c.pose(4.0, 2.0, 1.0, -5, 3)
        await walk_to_wall(a)
        resets = [await p.expect("reset") for p in (a, b, c)]
        assert len({r["reset_id"] for r in resets}) == 1
        assert all(r["cause"]["player_id"] == a.welcome["player_id"] for r in resets)
        await asyncio.gather(*(p.finish_reset(r) for p, r in zip((a, b, c), resets, strict=True)))
        resumes = [await p.expect("resume") for p in (a, b, c)]
        assert {r["reset_id"] for r in resumes} == {resets[0]["reset_id"]}
        gains = [await p.expect("gains") for p in (a, b, c)]
        assert all(abs(g["curvature"]) <= 1 / 7.5 + 1e-9 for g in gains)
        status, events = await ahttp("GET", f"{srv.http}/v1/rooms/{room}/events")
        assert status == 200
        kinds = [json.loads(line)["kind"] for line in events.strip().splitlines()]
        for kind in ("join", "reset_triggered", "decision", "reset", "reset_done", "resume"):
            assert kind in kinds, kind
        firsts = [kinds.index(k) for k in ("join", "reset_triggered", "reset", "resume")]
        assert firsts == sorted(firsts)
        assert kinds.count("decision") == 3 and kinds.count("reset_done") == 3
        assert kinds.index("resume") > max(i for i, k in enumerate(kinds) if k == "reset_done")
        _, snap = await ahttp("GET", f"{srv.http}/v1/rooms/{room}")
        assert snap["common_resets"] == 1
        assert snap["players"][0]["resets_triggered"] == 1
        _, csv_text = await ahttp("GET", f"{srv.http}/v1/rooms/{room}/events?format=csv")
        assert csv_text.splitlines()[0] == "seq,t,kind,player_id,data"
        for p in (a, b, c):
            await p.close()

    run(scenario, 30)


@pytest.mark.parametrize(
    ("frame", "code"),
    [
        ("{not json", "bad_json"),
        ('{"type": "teleport"}', "unknown_type"),
        ('{"type": "pose", "seq": 1}', "invalid_message"),
        ('{"type": "ping", "t": NaN}', "bad_json"),
        ('{"type": "ping", "t": 1e999}', "bad_json"),
        ('{"type": "target", "x": 1e9, "y": 0}', "invalid_message"),
        ("[1, 2]", "invalid_message"),
        (b'{"type": "ping", "t": 0}', "binary_frame"),
    ],
)
def test_bad_frames_get_a_stable_error_and_the_room_goes_on(
    srv: LiveServer, frame: str | bytes, code: str
) -> None:
    async def scenario() -> None:
        _, (a, b, _c) = await join_three(srv)
        await a.send_raw(frame)
        err = await a.expect("error")
        assert err["code"] == code and err["message"]
        await a.send(type="ping", t=1.0)
        assert (await a.expect("pong"))["t"] == 1.0
        await b.send(type="ping", t=2.0)
        assert (await b.expect("pong"))["t"] == 2.0

    run(scenario, 20)


def test_pose_errors(srv: LiveServer) -> None:
    async def scenario() -> None:
        _, (a, _b, _c) = await join_three(srv)
        await a.pose(1.0, 1.0, 0.0, 0, 0)
        a.seq = 0
        await a.pose(1.0, 1.0, 0.0, 0, 0)
        assert (await a.expect("error"))["code"] == "seq_backwards"
        a.seq = 10
        await a.pose(50.0, 1.0, 0.0, 0, 0)
        assert (await a.expect("error"))["code"] == "pose_outside_space"
        await a.send(type="reset_done", reset_id=7)
        assert (await a.expect("error"))["code"] == "unknown_reset"

    run(scenario, 20)


def test_tokens_are_checked(srv: LiveServer, tmp_path: Path) -> None:
    async def refused(url: str, hello: dict[str, object]) -> tuple[str, int | None]:
        ws = await connect(url)
        await ws.send(json.dumps({"type": "hello", "protocol": 1, **hello}))
        err = json.loads(await asyncio.wait_for(ws.recv(), 5))
        with pytest.raises(websockets.ConnectionClosed):
            await asyncio.wait_for(ws.recv(), 5)
        return err["code"], ws.close_code

    async def scenario() -> None:
        base = srv.http
        sp = await new_space(base, 4, 4)
        room1, room2 = await new_room(base), await new_room(base)
        s1 = await seat(base, room1, sp, "a")
        url2 = s1["ws_url"].replace(room1, room2)
        assert await refused(url2, {"seat_token": s1["seat_token"]}) == ("wrong_room", 4003)
        assert await refused(s1["ws_url"], {"seat_token": "x.y"}) == ("bad_token", 4003)
        forged = s1["seat_token"][:-3] + ("AAA" if not s1["seat_token"].endswith("AAA") else "BBB")
        assert (await refused(s1["ws_url"], {"seat_token": forged}))[0] == "bad_token"
        p = await Player.join(s1["ws_url"], seat_token=s1["seat_token"])
        assert await refused(s1["ws_url"], {"seat_token": s1["seat_token"]}) == (
            "token_reused",
            4003,
        )
        assert await refused(s1["ws_url"], {"reconnect_token": "nope"}) == ("bad_token", 4003)
        assert await refused(s1["ws_url"], {"seat_token": s1["seat_token"], "protocol": 9}) == (
            "unsupported_protocol",
            4002,
        )
        # No hello at all: the server gives up after hello_timeout.
        ws = await connect(s1["ws_url"])
        err = json.loads(await asyncio.wait_for(ws.recv(), 5))
        assert err["code"] == "hello_timeout"
        with pytest.raises(websockets.ConnectionClosed):
            await asyncio.wait_for(ws.recv(), 5)
        assert ws.close_code == 4004
        await p.close()

    run(scenario, 30)


def test_frame_limit_and_rate_limit(tmp_path: Path) -> None:
    async def scenario(server: LiveServer) -> None:
        _, (a, b, c) = await join_three(server)
        for _ in range(60):
            await b.send(type="ping", t=0.0)
        assert (await b.expect("error"))["code"] == "rate_limited"
        await a.send_raw(json.dumps({"type": "ping", "t": 0, "pad": "x" * 20_000}))
        assert (await a.expect("error"))["code"] == "frame_too_large"
        with pytest.raises(websockets.ConnectionClosed):
            await a.expect("never")
        assert a.ws.close_code == 1009
        # The limit is in bytes: 5,000 four-byte characters are 20,000 bytes, though only
        # 5,000 characters once decoded.
        await c.send_raw(
            json.dumps({"type": "ping", "t": 0, "pad": "\U0001f600" * 5_000}, ensure_ascii=False)
        )
        assert (await c.expect("error"))["code"] == "frame_too_large"
        # And it holds for the hello too.
        rid, space = await new_room(server.http), await new_space(server.http, 5, 5)
        s = await seat(server.http, rid, space, "big")
        big = await connect(s["ws_url"])
        await big.send(
            json.dumps(
                {
                    "type": "hello",
                    "protocol": 1,
                    "seat_token": s["seat_token"],
                    "pad": "\U0001f600" * 5_000,
                },
                ensure_ascii=False,
            )
        )
        assert json.loads(await asyncio.wait_for(big.recv(), 5))["code"] == "frame_too_large"
        await big.close()

    with live_server(tmp_path, max_messages_per_second=10.0) as server:
        run(lambda: scenario(server), 20)


def test_drop_during_reset_does_not_block_resume_and_reconnect_restores(srv: LiveServer) -> None:
    async def scenario() -> None:
        _, (a, b, c) = await join_three(srv)
        await walk_to_wall(a)
        reset = await a.expect("reset")
        rid = reset["reset_id"]
        reset_c = await c.expect("reset")
        token = b.welcome["reconnect_token"]
        await b.ws.close()
        await asyncio.gather(a.finish_reset(reset), c.finish_reset(reset_c))
        resume = await a.expect("resume", timeout=5)
        assert resume["missing"] == [b.welcome["player_id"]]
        back = await Player.join(srv_ws(a), reconnect_token=token)
        assert back.welcome["player_id"] == b.welcome["player_id"]
        missed = await back.expect("resume")
        assert missed["missed"] is True and missed["reset_id"] == rid
        joined = await a.expect("player_joined")
        assert joined["player_id"] == b.welcome["player_id"]

    def srv_ws(p: Player) -> str:
        return f"ws://127.0.0.1:{srv.port}/v1/rooms/{p.welcome['room_id']}/ws"

    run(scenario, 30)


def test_http_api_validates_and_guards(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        base = server.http
        status, body = http(
            "POST", f"{base}/v1/spaces", {"boundary": [[0, 0], [2, 2], [2, 0], [0, 2]]}
        )
        assert status == 422 and "self-intersecting" in body["detail"]
        status, body = http(
            "POST",
            f"{base}/v1/spaces",
            {
                "name": "webxr",
                "bounds_geometry": [
                    {"x": -2, "z": -1.5},
                    {"x": 2, "z": -1.5},
                    {"x": 2, "z": 1.5},
                    {"x": -2, "z": 1.5},
                ],
            },
        )
        assert status == 201 and body["area"] == pytest.approx(12.0)
        sid = body["id"]
        assert body["table"]["cells"] > 0
        status, got = http("GET", f"{base}/v1/spaces/{sid}")
        assert status == 200 and len(got["boundary"]) == 4
        assert isinstance(got["created"], float) and got["created"] > 1.7e9  # as in the list
        assert http("GET", f"{base}/v1/spaces/sp_missing")[0] == 404
        status, room = http("POST", f"{base}/v1/rooms", {"method": "magic"})
        assert status == 422 and "magic" in room["detail"]
        status, room = http("POST", f"{base}/v1/rooms", {"params": {"k": 0}})
        assert status == 422 and "params.k" in room["detail"] and "0" in room["detail"]
        status, room = http("POST", f"{base}/v1/rooms", {"max_players": 1})
        rid = room["id"]
        assert (
            http("POST", f"{base}/v1/rooms/{rid}/seats", {"name": "a", "space_id": sid})[0] == 201
        )
        forged = {"name": "eve\n2026-01-01 ERROR forged", "space_id": sid}
        status, body = http("POST", f"{base}/v1/rooms/{rid}/seats", forged)
        assert status == 422 and "name" in body["detail"] and "line breaks" in body["detail"]
        status, body = http("POST", f"{base}/v1/rooms/{rid}/seats", {"name": "b", "space_id": sid})
        assert status == 409 and "full" in body["detail"]
        assert http("DELETE", f"{base}/v1/spaces/{sid}")[0] == 409
        assert http("DELETE", f"{base}/v1/rooms/{rid}")[0] == 204
        assert http("DELETE", f"{base}/v1/spaces/{sid}")[0] == 204
        status, text = http("GET", f"{base}/metrics")
        assert status == 200 and "fairwalk_rooms 0" in text and "fairwalk_decision_seconds" in text
        assert http("GET", f"{base}/healthz")[1]["status"] == "ok"
        assert http("GET", f"{base}/docs")[0] == 200


def test_restart_keeps_spaces_and_logs_and_says_rooms_were_interrupted(tmp_path: Path) -> None:
    server = LiveServer(Settings.from_env({}, data_dir=tmp_path))
    server.start()
    ids: dict[str, str] = {}

    async def first_run() -> None:
        ids["space"] = await new_space(server.http, 4, 4, "kept")
        ids["room"] = await new_room(server.http)
        s = await seat(server.http, ids["room"], ids["space"], "a")
        p = await Player.join(s["ws_url"], seat_token=s["seat_token"])
        await p.pose(2.0, 2.0, 0.0, 0.0, 0.0)
        await p.send(type="ping", t=0.0)
        await p.expect("pong")
        await asyncio.to_thread(server.stop)  # graceful: clients hear 1001
        with pytest.raises(websockets.ConnectionClosed):
            await p.expect("never", timeout=10)
        assert p.ws.close_code == 1001

    try:
        run(first_run, 30)
    finally:
        server.stop()
    with live_server(tmp_path) as again:
        spaces = http("GET", f"{again.http}/v1/spaces")[1]
        assert [s["id"] for s in spaces] == [ids["space"]]
        kept = http("GET", f"{again.http}/v1/spaces/{ids['space']}")[1]
        assert len(kept["skeleton"]["positions"]) == spaces[0]["table"]["cells"] > 0
        assert http("GET", f"{again.http}/v1/rooms/{ids['room']}")[1]["state"] == "interrupted"
        events = http("GET", f"{again.http}/v1/rooms/{ids['room']}/events")[1]
        kinds = [json.loads(line)["kind"] for line in events.strip().splitlines()]
        assert "join" in kinds and "pose" in kinds and "shutdown" in kinds


def test_cors_is_configurable(tmp_path: Path) -> None:
    import urllib.request

    with live_server(tmp_path, cors_origins=("https://game.example",)) as server:
        req = urllib.request.Request(
            f"{server.http}/v1/spaces",
            method="OPTIONS",
            headers={"Origin": "https://game.example", "Access-Control-Request-Method": "POST"},
        )
        with urllib.request.urlopen(req, timeout=5) as r:
            assert r.headers["access-control-allow-origin"] == "https://game.example"


def test_a_table_stored_in_an_older_format_is_built_again(tmp_path: Path) -> None:
    async def scenario() -> None:
        service = Service(Settings.from_env({}, data_dir=tmp_path))
        await service.start()
        try:
            params = ControllerParams()
            space = PhysicalSpace.rectangle(3, 3)
            key = table_key(space, params)
            old = b"FWSK\x01\x00" + bytes(40)  # a version-1 header
            service.store.put_space("sp_old", "", space.to_dict(), old, key, {}, 0.0).result(5)
            table = await service.table_for("sp_old", params)
            assert table.key == key
            # Built and loaded tables come with the per-pose checks' grid: the middle of
            # the room is clear (the build happened in a thread, not at the first pose).
            assert table.space.clearance(params.buffer).clear_at(1.5, 1.5)
            np.testing.assert_array_equal(table.t_max, SkeletonTable.build(space, params).t_max)
            service.tables.clear()  # the rebuilt table was stored: it loads without a build
            again = await service.table_for("sp_old", params)
            assert service.metrics.value("fairwalk_table_build_seconds_count") == 1
            assert again.space.clearance(params.buffer).clear_at(1.5, 1.5)
            np.testing.assert_array_equal(again.t_max, table.t_max)
        finally:
            await service.stop()

    run(scenario, 30)


def test_metrics_parse_as_prometheus_text_and_time_the_resets(srv: LiveServer) -> None:
    from prometheus_client.parser import text_string_to_metric_families

    async def scenario() -> None:
        _, (a, b, c) = await join_three(srv)
        await walk_to_wall(a)
        resets = [await p.expect("reset") for p in (a, b, c)]
        await asyncio.gather(*(p.finish_reset(r) for p, r in zip((a, b, c), resets, strict=True)))
        await a.expect("resume")
        # Counted before the scrape: world snapshots go on arriving while it runs.
        read = sum(m["type"] != "error" for p in (a, b, c) for m in p.received)
        _, text = await ahttp("GET", f"{srv.http}/metrics")
        families = {f.name: f for f in text_string_to_metric_families(text)}
        samples = {s.name: s.value for f in families.values() for s in f.samples if not s.labels}
        assert samples["fairwalk_rooms"] == 1 and samples["fairwalk_connections"] == 3
        assert samples["fairwalk_reset_duration_seconds_count"] == 1
        assert 0.3 < samples["fairwalk_reset_duration_seconds_sum"] < 5.0
        assert "fairwalk_event_loop_lag_seconds" in families
        assert families["fairwalk_decision_seconds"].type == "histogram"
        # The per-message counters (plain ints read when scraped): every pose is counted,
        # and every frame the players had read was counted as it was sent (errors have
        # their own counter).
        assert families["fairwalk_messages_in"].type == "counter"
        assert samples["fairwalk_messages_in_total"] >= sum(p.seq for p in (a, b, c)) > 0
        assert samples["fairwalk_messages_out_total"] >= read > 0

    run(scenario, 30)


def test_a_heading_in_degrees_is_refused_by_name(srv: LiveServer) -> None:
    async def scenario() -> None:
        _, (a, _b, _c) = await join_three(srv)
        await a.pose(1.0, 1.0, 270.0, 0.0, 0.0)
        err = await a.expect("error")
        assert err["code"] == "invalid_message" and "radians" in err["message"]

    run(scenario, 20)


def test_pages_carry_a_content_policy_and_nothing_can_frame_them(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        base = server.http
        for path in ("/", "/play", "/spaces/new"):
            reply = urllib.request.urlopen(base + path, timeout=10)
            policy = reply.headers["content-security-policy"]
            assert "script-src 'self'" in policy and "frame-ancestors 'none'" in policy, path
            assert reply.headers["x-frame-options"] == "DENY", path
        for path in ("/v1/rooms", "/client/fairwalk.js", "/healthz"):
            reply = urllib.request.urlopen(base + path, timeout=10)
            assert reply.headers["x-content-type-options"] == "nosniff", path
            assert "content-security-policy" not in reply.headers, path  # the API's own answers
        assert http("GET", f"{base}/client/fairwalk.d.ts")[0] == 200
        # The library's folder holds more than the library (npm's modules, the tests).
        for path in ("package.json", "hostile.test.mjs", "node_modules"):
            assert http("GET", f"{base}/client/{path}")[0] == 404, path
