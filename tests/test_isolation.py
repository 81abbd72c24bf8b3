"""No room or request stalls another: decisions in worker processes under a deadline,
table builds in a bounded pool under a cost budget, cheap checks first."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from http.client import HTTPConnection
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from server.shell.service import Service
from tests.live_server import live_server
from tests.wsclient import (
    Player,
    ahttp,
    http,
    new_room,
    new_space,
    raw_http,
    run,
    seat,
    walk_to_wall,
)


async def one_player(base: str, width: float = 3.0) -> tuple[str, Player]:
    space = await new_space(base, width, 3)
    room = await new_room(base, max_players=1)
    s = await seat(base, room, space, "solo")
    return room, await Player.join(s["ws_url"], seat_token=s["seat_token"])


def test_resets_go_out_within_the_deadline_while_every_worker_is_busy(tmp_path: Path) -> None:
    """Both decision workers run another room's expensive decisions: the reset still goes
    out, with the safe heading, within the deadline, and the log and metrics say so."""
    deadline = 0.2
    with live_server(tmp_path, decision_workers=2, decision_deadline=deadline) as server:

        async def scenario() -> None:
            room, p = await one_player(server.http)
            svc = server.service
            loop = asyncio.get_running_loop()
            for _ in range(2):  # stand-ins for a large room's decisions, 5 s each
                asyncio.run_coroutine_threadsafe(svc.decisions.run(time.sleep, 5.0), loop)
            await asyncio.sleep(0.3)
            t0 = time.monotonic()
            await walk_to_wall(p)
            reset = await p.expect("reset", timeout=2)
            waited = time.monotonic() - t0
            assert waited < 3.0 + deadline  # the walk itself takes up to 3 s
            assert isinstance(reset["heading"], float)
            await p.finish_reset(reset)
            assert (await p.expect("resume"))["reset_id"] == reset["reset_id"]
            _, text = await ahttp("GET", f"{server.http}/metrics")
            assert "fairwalk_fallback_resets_total 1" in text
            _, events = await ahttp("GET", f"{server.http}/v1/rooms/{room}/events")
            kinds = [json.loads(line)["kind"] for line in events.splitlines()]
            assert kinds.index("reset_fallback") < kinds.index("reset") < kinds.index("resume")

        run(scenario, 30)


def test_a_busy_room_does_not_delay_another_rooms_reset(tmp_path: Path) -> None:
    """One worker is held by another room's long decision; this room's reset is decided
    by the other worker, well inside the deadline, with no fallback."""
    with live_server(tmp_path, decision_workers=2, decision_deadline=1.0) as server:

        async def scenario() -> None:
            _, p = await one_player(server.http)
            svc = server.service
            loop = asyncio.get_running_loop()
            asyncio.run_coroutine_threadsafe(svc.decisions.run(time.sleep, 5.0), loop)
            await asyncio.sleep(0.3)
            await walk_to_wall(p)
            await p.expect("reset", timeout=2)
            assert svc.metrics.value("fairwalk_fallback_resets_total") == 0
            assert svc.metrics.value("fairwalk_decision_seconds_count", kind="reset") == 1
            assert svc.metrics.value("fairwalk_decision_seconds_sum", kind="reset") < 1.0

        run(scenario, 30)


def test_layouts_are_refused_cheapest_check_first(tmp_path: Path) -> None:
    with live_server(tmp_path, max_build_cost=1e5, max_body=1_000_000) as server:
        base = server.http
        square = [[0, 0], [5, 0], [5, 5], [0, 5]]
        status, body = http("POST", f"{base}/v1/spaces", {"boundary": square})
        assert status == 422 and "budget" in body["detail"] and "5.78e+05" in body["detail"]
        # 20,000 obstacles are refused on their count, before any geometry.
        tiny = [[[1, 1], [1.01, 1], [1.01, 1.01]]] * 20_000
        status, body = http("POST", f"{base}/v1/spaces", {"boundary": square, "obstacles": tiny})
        # Refused on the count itself (a timing bound here only measured the machine's load).
        assert status == 422 and "obstacles" in body["detail"] and "1000" in body["detail"], body
        status, body = announce_body(server.port, "/v1/spaces", 60_000_000)
        assert status == 413, body
        # The body limit's answer is a problem like every other error, naming the limit.
        problem = json.loads(body)
        assert problem["code"] == "body_too_large" and "1000000 bytes" in problem["detail"]
        # A body nested past what the JSON parser recurses into is named as such.
        deep = '{"boundary": ' + "[" * 5000 + "]" * 5000 + "}"
        status, body = raw_post(server.port, "/v1/spaces", deep.encode())
        assert status == 400 and "could not be read as JSON" in body["detail"], body
        assert "recursion" in body["detail"]
        # Coordinates are numbers, not what converts to one.
        for point in (["4", "0"], [4, True]):
            status, body = http(
                "POST", f"{base}/v1/spaces", {"boundary": [[0, 0], point, [4, 4], [0, 4]]}
            )
            assert status == 422 and "boundary" in body["detail"], body
        status, body = http("POST", f"{base}/v1/spaces", {"boundary": square, "name": "n" * 300})
        assert status == 422 and "name" in body["detail"]
        xr = {"bounds_geometry": [{"x": 0, "z": 0}, {"x": 1, "z": 0}, {"x": 1, "z": 1}]}
        status, body = http("POST", f"{base}/v1/spaces", {**xr, "name": {"a": 1}})
        assert status == 422 and "name" in body["detail"]
        status, body = http("POST", f"{base}/v1/spaces/validate", {"boundary": square})
        assert status == 200 and body["valid"] is False and "budget" in body["error"]


def test_room_params_are_typed_and_bounded(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        base = server.http
        for params, field in [
            ({"orientations": 2.5}, "orientations"),
            ({"orientations": 1500}, "orientations"),
            ({"k": 0}, "k"),
            ({"nonsense": 1}, "nonsense"),
        ]:
            status, body = http("POST", f"{base}/v1/rooms", {"params": params})
            assert status == 422 and f"params.{field}" in body["detail"], (params, body)
        raw = b'{"params": {"orientations": Infinity}}'
        status, body = raw_http("POST", f"{base}/v1/rooms", raw)
        assert status == 422 and "orientations" in body["detail"]
        status, body = raw_http("POST", f"{base}/v1/rooms", b'{"method": "bottleneck",}')
        assert status == 422 and "the body is not JSON" in body["detail"], body
        assert "at character 24" in body["detail"], body
        sid = run_sync_space(base)
        status, room = http("POST", f"{base}/v1/rooms", {})
        raw = json.dumps({"name": "a", "space_id": sid, "speed": float("nan")}).encode()
        status, body = raw_http("POST", f"{base}/v1/rooms/{room['id']}/seats", raw)
        assert status == 422 and "speed" in body["detail"]


def announce_body(port: int, path: str, length: int) -> tuple[int, Any]:
    """Announce a body of ``length`` bytes and send none: the answer comes from the headers."""
    conn = HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        conn.putrequest("POST", path)
        conn.putheader("Content-Type", "application/json")
        conn.putheader("Content-Length", str(length))
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status, resp.read().decode()
    finally:
        conn.close()


def raw_post(port: int, path: str, data: bytes) -> tuple[int, Any]:
    """POST ``data`` as it is, as JSON (no client-side encoding to refuse it first)."""
    conn = HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        conn.request("POST", path, data, {"Content-Type": "application/json"})
        resp = conn.getresponse()
        return resp.status, json.loads(resp.read())
    finally:
        conn.close()


def run_sync_space(base: str) -> str:
    status, body = http("POST", f"{base}/v1/spaces", {"boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]})
    assert status == 201
    return str(body["id"])


def test_builds_are_bounded_and_stopped_at_shutdown(tmp_path: Path) -> None:
    """One build at a time: another while it runs is a 503 with Retry-After, reads are
    not held up, and shutdown stops the running build (its upload gets a 503) at once."""
    ring = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    big = {"boundary": np.c_[15 * np.cos(ring), 15 * np.sin(ring)].tolist()}  # ~10 s to build
    other = {"boundary": [[0, 0], [4, 0], [4, 4], [0, 4]]}
    server_cm = live_server(tmp_path, build_workers=1, max_pending_builds=1)
    server = server_cm.__enter__()
    first: list[tuple[int, Any]] = []
    upload = threading.Thread(
        target=lambda: first.append(http("POST", f"{server.http}/v1/spaces", big))
    )
    try:
        upload.start()
        time.sleep(0.5)
        status, body = http("POST", f"{server.http}/v1/spaces", other)
        assert status == 503 and "busy" in body["detail"]
        t0 = time.perf_counter()
        status, _ = http("GET", f"{server.http}/v1/spaces")
        assert status == 200 and time.perf_counter() - t0 < 2.0  # not behind the build
    finally:
        t0 = time.perf_counter()
        server_cm.__exit__(None, None, None)
        stopped_in = time.perf_counter() - t0
        upload.join(timeout=10)
    assert stopped_in < 2.0
    assert first[0][0] == 503 and "shutting down" in first[0][1]["detail"]


def test_a_decision_worker_that_dies_is_replaced(tmp_path: Path) -> None:
    import os
    import signal

    # One worker, killed: only its replacement can decide (the fallback would hide it).
    with live_server(tmp_path, decision_workers=1, decision_deadline=3.0) as server:

        async def scenario() -> None:
            _, p = await one_player(server.http)
            svc = server.service
            loop = asyncio.get_running_loop()
            pid = await asyncio.wrap_future(
                asyncio.run_coroutine_threadsafe(svc.decisions.run(os.getpid), loop)
            )
            os.kill(pid, signal.SIGKILL)
            await asyncio.sleep(0.5)
            await walk_to_wall(p)
            reset = await p.expect("reset", timeout=5)
            assert svc.metrics.value("fairwalk_fallback_resets_total") == 0
            assert svc.metrics.value("fairwalk_decision_seconds_count", kind="reset") == 1
            await p.finish_reset(reset)
            await p.expect("resume")

        run(scenario, 30)


def test_a_flood_of_segment_starts_runs_only_the_decisions_still_wanted(tmp_path: Path) -> None:
    """Alternating targets and poses start a new walk segment each time; superseded
    segments' decisions are skipped, so the room's lane stays free for its resets."""
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            _, p = await one_player(server.http, width=8.0)
            starts = 0
            await p.pose(1.0, 1.5, 0.0, 0.0, 0.0)
            for i in range(100):
                await p.send(type="target", x=50.0, y=float(i % 2))
                await asyncio.sleep(0.01)
                x = 1.0 + 0.01 * (i + 1)
                await p.pose(x, 1.5, 0.0, x - 1.0, 0.0)
                starts += 1
            await asyncio.sleep(1.0)
            ran = server.service.metrics.value("fairwalk_decision_seconds_count", kind="segment")
            assert 0 < ran < starts / 2, (ran, starts)

        run(scenario, 30)


def test_a_build_past_its_timeout_is_a_503_not_a_500(tmp_path: Path) -> None:
    ring = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    big = {"boundary": np.c_[15 * np.cos(ring), 15 * np.sin(ring)].tolist()}
    with live_server(tmp_path, build_timeout=0.5) as server:
        status, body = http("POST", f"{server.http}/v1/spaces", big)
        assert status == 503 and "0.5 s" in body["detail"]
        status, _ = http("POST", f"{server.http}/v1/spaces", {"boundary": [[0, 0], [3, 0], [3, 3]]})
        assert status == 201  # the builder goes on


def test_a_unity_play_area_is_not_mirrored_and_a_webxr_one_is(tmp_path: Path) -> None:
    """The same floor points read in Unity's frame ((x, z) as it is) and WebXR's ((x, -z))."""
    points = [
        {"x": -1.0, "z": 0.0},
        {"x": 2.0, "z": 0.0},
        {"x": 2.0, "z": 3.0},
        {"x": -1.0, "z": 1.0},
    ]
    with live_server(tmp_path) as server:
        base = server.http
        unity = http("POST", f"{base}/v1/spaces", {"frame": "unity", "bounds_geometry": points})[1]
        webxr = http("POST", f"{base}/v1/spaces", {"bounds_geometry": points})[1]
        got_u = http("GET", f"{base}/v1/spaces/{unity['id']}")[1]["boundary"]
        got_w = http("GET", f"{base}/v1/spaces/{webxr['id']}")[1]["boundary"]
        assert {tuple(p) for p in got_u} == {(p["x"], p["z"]) for p in points}
        assert {tuple(p) for p in got_w} == {(p["x"], -p["z"]) for p in points}
        status, body = http(
            "POST", f"{base}/v1/spaces", {"frame": "unreal", "bounds_geometry": points}
        )
        assert status == 422 and "frame" in body["detail"]


def test_a_space_being_seated_is_in_use_and_a_table_too_big_is_refused(tmp_path: Path) -> None:
    # A space deleted while a seat's table was still being made left that seat on a space
    # that no longer existed (the seat went through: 201, and the space was 404).
    with live_server(tmp_path, build_workers=1, max_table_mb=1.0) as server:

        async def scenario() -> None:
            base = server.http
            space = await new_space(base, 3, 3)  # its own table is built here
            room = await new_room(base, max_players=1, params={"orientations": 40})
            # The one builder taken: the seat's table (40 headings) waits behind it.
            busy = asyncio.ensure_future(server.service.builds.run(time.sleep, 1.5))
            await asyncio.sleep(0.2)
            seating = asyncio.ensure_future(
                ahttp("POST", f"{base}/v1/rooms/{room}/seats", {"name": "x", "space_id": space})
            )
            await asyncio.sleep(0.3)
            status, body = await ahttp("DELETE", f"{base}/v1/spaces/{space}")
            assert status == 409 and body["code"] == "space_in_use", body
            status, body = await seating
            assert status == 201, body
            await busy
            # A table's memory has a budget too (cells x headings), named in the refusal.
            big = await new_room(base, max_players=1, params={"delta": 0.1, "orientations": 120})
            seat_body = {"name": "y", "space_id": await new_space(base, 6, 6)}  # 2.6 MB
            status, body = await ahttp("POST", f"{base}/v1/rooms/{big}/seats", seat_body)
            assert status == 422 and body["code"] == "build_too_costly", body
            assert "MB" in body["detail"] and "the limit is 1 MB" in body["detail"], body

        run(scenario, 30)


def test_tables_for_a_rooms_own_parameters_go_when_no_room_uses_them(tmp_path: Path) -> None:
    # A client seating one space under ever new parameters (each buffer value a new
    # table) grew the store by a table each time, for good: 513 MB in 48 seats.
    import sqlite3

    def stored() -> int:
        with sqlite3.connect(tmp_path / "fairwalk.sqlite3") as conn:
            return int(conn.execute("SELECT COUNT(*) FROM tables").fetchone()[0])

    with live_server(tmp_path) as server:

        async def scenario() -> None:
            base = server.http
            space = await new_space(base, 4, 4)
            rooms = [await new_room(base, params={"buffer": b}) for b in (0.35, 0.36)]
            for room in rooms:
                await seat(base, room, space, "x")
            assert stored() == 2 and len(server.service.tables) == 3  # and the space's own
            assert (await ahttp("DELETE", f"{base}/v1/rooms/{rooms[0]}"))[0] == 204
            await asyncio.sleep(0.3)  # the store's next commit
            assert stored() == 1 and len(server.service.tables) == 2
            assert (await ahttp("DELETE", f"{base}/v1/rooms/{rooms[1]}"))[0] == 204
            await asyncio.sleep(0.3)
            assert stored() == 0 and len(server.service.tables) == 1

        run(scenario, 30)


def test_stored_spaces_have_a_quota(tmp_path: Path) -> None:
    square = {"boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    with live_server(tmp_path, max_spaces=2) as server:
        base = server.http
        first, _ = (http("POST", f"{base}/v1/spaces", square)[1] for _ in range(2))
        status, body = http("POST", f"{base}/v1/spaces", square)
        assert status == 429 and body["code"] == "quota_exceeded", body
        assert "max_spaces 2" in body["detail"]
        assert http("DELETE", f"{base}/v1/spaces/{first['id']}")[0] == 204
        assert http("POST", f"{base}/v1/spaces", square)[0] == 201  # room made again


def test_working_out_a_layouts_cost_does_not_hold_the_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 9,000-vertex outline took 4 s to cost (its core is a buffer of the whole floor),
    all of it on the event loop, every room waiting. The cost is made slow here, without
    holding the GIL, so that only where it runs decides whether the loop waits."""
    costed = Service.check_cost

    def slow_cost(self: Service, *args: Any) -> float:
        time.sleep(1.5)
        return costed(self, *args)

    monkeypatch.setattr(Service, "check_cost", slow_cost)
    square = {"boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    with live_server(tmp_path) as server:
        base = server.http
        answers: list[Any] = []
        for path in ("/v1/spaces/validate", "/v1/spaces"):
            costing = threading.Thread(
                target=lambda p=path: answers.append(http("POST", base + p, square)), daemon=True
            )
            costing.start()
            slowest = 0.0
            while costing.is_alive():
                t0 = time.monotonic()
                assert http("GET", f"{base}/healthz")[0] == 200
                slowest = max(slowest, time.monotonic() - t0)
                time.sleep(0.05)
            costing.join()
            assert slowest < 0.75, (path, slowest)  # on the loop, it held it the 1.5 s
        (_, checked), (status, _) = answers
        assert checked["valid"] is True and status == 201, answers


def test_uploads_at_once_cannot_pass_the_space_quota_together(tmp_path: Path) -> None:
    square = {"boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    with live_server(tmp_path, max_spaces=3) as server:
        base = server.http

        async def scenario() -> None:
            answers = await asyncio.gather(
                *(ahttp("POST", f"{base}/v1/spaces", square) for _ in range(20))
            )
            statuses = sorted(status for status, _ in answers)
            assert statuses == [201] * 3 + [429] * 17, statuses
            status, listed = await ahttp("GET", f"{base}/v1/spaces")
            assert status == 200 and len(listed) == 3

        run(scenario, 60)
