"""Nobody gets in uninvited: API keys with roles, the WebSocket Origin check, quotas, and
a service that will not serve the network open unless told to."""

from __future__ import annotations

import asyncio
import json
import logging
from http.client import HTTPConnection
from pathlib import Path

import pytest
import websockets

from fairwalk.cli import main
from server.shell.app import create_app
from server.shell.deps import KeyConfigError
from server.shell.settings import Settings
from tests.live_server import live_server
from tests.wsclient import Player, ahttp, connect, http, new_room, new_space, run, seat

SERVER_KEY = "s" * 24
READ_KEY = "r" * 24
AS_SERVER = {"Authorization": f"Bearer {SERVER_KEY}"}
AS_READER = {"X-API-Key": READ_KEY}


def test_keys_and_roles_guard_every_route(tmp_path: Path) -> None:
    keys = (f"server:{SERVER_KEY}", f"read:{READ_KEY}")
    with live_server(tmp_path, api_keys=keys) as server:
        base = server.http

        async def scenario() -> None:
            status, body = await ahttp("POST", f"{base}/v1/rooms", {})
            assert status == 401 and "API key" in body["detail"]
            bad = {"Authorization": "Bearer " + "x" * 24}
            assert (await ahttp("POST", f"{base}/v1/rooms", {}, bad))[0] == 401
            status, body = await ahttp("POST", f"{base}/v1/rooms", {}, AS_READER)
            assert status == 403 and "server key" in body["detail"]
            space = await new_space(base, 3, 3, headers=AS_SERVER)
            room = await new_room(base, AS_SERVER)
            assert (await ahttp("GET", f"{base}/v1/rooms"))[0] == 401
            status, rooms = await ahttp("GET", f"{base}/v1/rooms", headers=AS_READER)
            assert status == 200 and [r["id"] for r in rooms] == [room]
            seat_body = {"name": "a", "space_id": space}
            url = f"{base}/v1/rooms/{room}/seats"
            assert (await ahttp("POST", url, seat_body))[0] == 401
            assert (await ahttp("POST", url, seat_body, AS_READER))[0] == 403
            s = await seat(base, room, space, "a", AS_SERVER)
            p = await Player.join(s["ws_url"], seat_token=s["seat_token"])  # no key: the token
            await p.send(type="ping", t=0.0)
            await p.expect("pong")
            events = f"{base}/v1/rooms/{room}/events"
            assert (await ahttp("GET", events))[0] == 401
            assert (await ahttp("GET", events, headers=AS_READER))[0] == 200
            watch = f"ws://127.0.0.1:{server.port}/v1/rooms/{room}/spectate"
            with pytest.raises(websockets.InvalidStatus):
                await connect(watch)
            spectator = await connect(f"{watch}?key={READ_KEY}")
            assert '"snapshot"' in str(await asyncio.wait_for(spectator.recv(), 2))
            assert (await ahttp("DELETE", f"{base}/v1/rooms/{room}", headers=AS_READER))[0] == 403
            assert (await ahttp("DELETE", f"{base}/v1/rooms/{room}", headers=AS_SERVER))[0] == 204

        run(scenario, 20)


def test_a_bad_key_entry_stops_the_service_before_it_starts(tmp_path: Path) -> None:
    with pytest.raises(KeyConfigError, match="server:<key>"):
        create_app(Settings.from_env({}, data_dir=tmp_path, api_keys=("admin:short",)))


def test_websockets_from_other_origins_are_refused(tmp_path: Path) -> None:
    with live_server(tmp_path, cors_origins=("https://game.example",)) as server:

        async def scenario() -> None:
            room = await new_room(server.http)
            url = f"ws://127.0.0.1:{server.port}/v1/rooms/{room}/spectate"
            # The last is no URL at all (urlsplit raises on it): refused, not a 500.
            for origin in ("https://evil.example", "http://127.0.0.1:1", "http://["):
                with pytest.raises(websockets.InvalidStatus) as refused:
                    await websockets.connect(url, origin=origin, open_timeout=5)  # type: ignore[arg-type]
                assert refused.value.response.status_code == 403
            for origin in ("https://game.example", f"http://127.0.0.1:{server.port}"):
                ws = await websockets.connect(url, origin=origin, open_timeout=5)  # type: ignore[arg-type]
                await ws.close()
            ws = await connect(url)  # headsets and bots send no Origin
            await ws.close()

        run(scenario, 20)


def test_quotas_on_rooms_and_spectators(tmp_path: Path) -> None:
    keys = (f"server:{SERVER_KEY}",)
    with live_server(tmp_path, api_keys=keys, max_rooms_per_key=2, max_spectators=1) as server:
        base = server.http

        async def scenario() -> None:
            room = await new_room(base, AS_SERVER)
            await new_room(base, AS_SERVER)
            status, body = await ahttp("POST", f"{base}/v1/rooms", {}, AS_SERVER)
            assert status == 429 and "quota 2" in body["detail"]
            url = f"ws://127.0.0.1:{server.port}/v1/rooms/{room}/spectate?key={SERVER_KEY}"
            first = await connect(url)
            await asyncio.wait_for(first.recv(), 2)
            second = await connect(url)
            assert '"spectators_full"' in str(await asyncio.wait_for(second.recv(), 2))
            with pytest.raises(websockets.ConnectionClosed):
                await asyncio.wait_for(second.recv(), 2)
            await first.close()
            await asyncio.sleep(0.2)
            third = await connect(url)
            assert '"snapshot"' in str(await asyncio.wait_for(third.recv(), 2))

        run(scenario, 20)


def test_serve_refuses_an_open_network_address_unless_insecure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("FAIRWALK_API_KEYS", raising=False)
    # serve configures the fairwalk logger (a handler on this test's captured stderr):
    # undone afterwards, or the later tests of this worker log into a closed stream.
    logger = logging.getLogger("fairwalk")
    for attr in ("handlers", "propagate", "level"):
        value = getattr(logger, attr)
        monkeypatch.setattr(logger, attr, list(value) if attr == "handlers" else value)
    code = main(["serve", "--host", "0.0.0.0", "--port", "1", "--data-dir", str(tmp_path)])
    assert code == 2
    assert "--insecure" in capsys.readouterr().err


def test_open_mode_on_loopback_needs_no_keys(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        status, _ = http("POST", f"{server.http}/v1/rooms", {})
        assert status == 201


def test_keys_in_urls_only_open_websockets_and_metrics_need_a_key(tmp_path: Path) -> None:
    with live_server(tmp_path, api_keys=(f"read:{READ_KEY}",)) as server:
        base = server.http
        assert http("GET", f"{base}/v1/rooms?key={READ_KEY}")[0] == 401
        assert http("GET", f"{base}/v1/rooms", headers=AS_READER)[0] == 200
        assert http("GET", f"{base}/metrics")[0] == 401
        assert http("GET", f"{base}/metrics", headers=AS_READER)[0] == 200
        assert http("GET", f"{base}/healthz")[0] == 200  # liveness probes carry no key


def test_open_mode_answers_only_loopback_host_names(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        assert http("GET", f"{server.http}/healthz")[0] == 200
        assert http("HEAD", f"{server.http}/healthz")[0] == 200  # load balancers' checks
        rebound = {"Host": "attacker.example"}  # a page that rebinds its name to 127.0.0.1
        assert http("GET", f"{server.http}/v1/rooms", headers=rebound)[0] == 400


def test_the_spectator_cap_holds_when_they_come_at_once(tmp_path: Path) -> None:
    with live_server(tmp_path, max_spectators=1) as server:

        async def scenario() -> None:
            room = await new_room(server.http)
            url = f"ws://127.0.0.1:{server.port}/v1/rooms/{room}/spectate"
            sockets = await asyncio.gather(*(connect(url) for _ in range(6)))
            firsts = await asyncio.gather(*(asyncio.wait_for(ws.recv(), 2) for ws in sockets))
            watching = [f for f in firsts if '"snapshot"' in str(f)]
            assert len(watching) == 1

        run(scenario, 20)


def test_every_http_error_is_a_problem_document_with_a_code(tmp_path: Path) -> None:
    keys = (f"server:{SERVER_KEY}", f"read:{READ_KEY}")
    with live_server(tmp_path, api_keys=keys, max_rooms_per_key=1) as server:
        base = server.http
        cases = [
            ("GET", "/v1/rooms", None, {}, 401, "unauthorized"),
            ("POST", "/v1/rooms", {}, AS_READER, 403, "forbidden"),
            ("GET", "/v1/rooms/rm_none", None, AS_READER, 404, "not_found"),
            ("POST", "/v1/rooms", {"max_players": 0}, AS_SERVER, 422, "invalid_request"),
            ("POST", "/v1/rooms", {}, AS_SERVER, 201, None),
            ("POST", "/v1/rooms", {}, AS_SERVER, 429, "quota_exceeded"),
        ]
        for method, path, body, headers, status, code in cases:
            got, problem = http(method, base + path, body, headers)
            assert got == status, (path, problem)
            if code is not None:
                assert problem["code"] == code and problem["status"] == status
                assert problem["title"] and isinstance(problem["detail"], str)
                assert problem["type"].endswith(code)


def test_a_body_over_the_limit_is_a_problem_a_browser_of_an_allowed_origin_can_read(
    tmp_path: Path,
) -> None:
    with live_server(tmp_path, cors_origins=("https://game.example",)) as server:
        conn = HTTPConnection("127.0.0.1", server.port, timeout=5)
        try:
            conn.putrequest("POST", "/v1/spaces")
            conn.putheader("Content-Type", "application/json")
            conn.putheader("Origin", "https://game.example")
            conn.putheader("Content-Length", str(60_000_000))  # announced, never sent
            conn.endheaders()
            resp = conn.getresponse()
            body = json.loads(resp.read())
        finally:
            conn.close()
    assert resp.status == 413 and body["code"] == "body_too_large"
    assert resp.getheader("content-type") == "application/problem+json"
    assert resp.getheader("access-control-allow-origin") == "https://game.example"
