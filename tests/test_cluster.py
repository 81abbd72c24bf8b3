"""Two real ``fairwalk serve`` processes and a real Redis on loopback: the cluster's directory."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import websockets

from clients.http import request
from clients.sim_client.bot import Bot
from tests.wsclient import new_space

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, proc: subprocess.Popen[bytes], what: str) -> None:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{what} exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"{what} did not open port {port}")


@pytest.fixture
def redis_url(tmp_path: Path) -> Iterator[str]:
    server = shutil.which("redis-server")
    assert server, "redis-server is missing: make test installs it (Debian's package)"
    port = free_port()
    proc = subprocess.Popen(
        [server, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly",
         "no", "--dir", str(tmp_path)],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_for_port(port, proc, "redis-server")
        yield f"redis://127.0.0.1:{port}/0"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


class Node:
    """One ``fairwalk serve`` process of the cluster."""

    def __init__(self, redis_url: str, data: Path, name: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {
            **os.environ,
            "PYTHONPATH": str(ROOT),
            "FAIRWALK_REDIS_URL": redis_url,
            "FAIRWALK_NODE_ID": name,
            "FAIRWALK_DECISION_WORKERS": "1",
        }
        cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(self.port),
               "--data-dir", str(data), "--log-level", "warning"]  # fmt: skip
        self.name = name
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env)

    def wait_ready(self) -> None:
        wait_for_port(self.port, self.proc, f"node {self.name}")

    def get(self, path: str) -> tuple[int, Any]:
        return request("GET", self.url + path)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=20)


@pytest.fixture
def nodes(redis_url: str, tmp_path: Path) -> Iterator[tuple[Node, Node]]:
    # Both start at once: each spends a second or two importing before it listens.
    a = Node(redis_url, tmp_path / "a", "node-a")
    b = Node(redis_url, tmp_path / "b", "node-b")
    try:
        a.wait_ready()
        b.wait_ready()
        # Both in the directory before the test begins: on a loaded machine a process's
        # port can open a moment before the other sees its entry (and a process that died
        # at start, its port taken between free_port and its bind, is named here).
        deadline = time.monotonic() + 30
        while True:
            for node in (a, b):
                assert node.proc.poll() is None, f"{node.url}: exited {node.proc.returncode}"
            listed = {n["node_id"] for n in a.get("/v1/cluster")[1].get("nodes", [])}
            if listed == {"node-a", "node-b"}:
                break
            assert time.monotonic() < deadline, f"only {listed} in the directory after 10 s"
            time.sleep(0.1)
        yield a, b
    finally:
        b.stop()
        a.stop()


def refused(url: str) -> tuple[str, int]:
    """The error code and close code a player socket at ``url`` is refused with."""

    async def go() -> tuple[str, int]:
        async with websockets.connect(url, open_timeout=5) as ws:
            error = json.loads(await asyncio.wait_for(ws.recv(), 5))
            with contextlib.suppress(websockets.ConnectionClosed):
                await asyncio.wait_for(ws.recv(), 5)
            assert ws.close_code is not None
            return str(error["code"]), int(ws.close_code)

    return asyncio.run(go())


def test_a_room_on_one_process_is_found_through_the_other_and_reported_when_it_dies(
    nodes: tuple[Node, Node],
) -> None:
    a, b = nodes
    status, view = a.get("/v1/cluster")
    assert status == 200 and view["node_id"] == "node-a"
    assert {n["node_id"] for n in view["nodes"]} == {"node-a", "node-b"}
    # Rooms go to the least-loaded process: asked of A, a burst of six spreads over both
    # (an entry's own count lags by a heartbeat; the room hash does not).
    for _ in range(6):
        assert request("POST", a.url + "/v1/rooms", {"max_players": 1})[0] == 201
    _, burst = a.get("/v1/cluster")
    owners = [r["node_id"] for r in burst["rooms"]]
    assert len(owners) == 6 and owners.count("node-b") >= 2 and owners.count("node-a") >= 2
    first = next(r["room_id"] for r in burst["rooms"] if r["node_id"] == "node-a")
    # Either process lists every room of the cluster, oldest first, with its process.
    for node in (a, b):
        status, listed = node.get("/v1/rooms")
        assert status == 200 and len(listed) == 6
        assert {r["id"]: r["node_id"] for r in listed} == {
            r["room_id"]: r["node_id"] for r in burst["rooms"]
        }
        assert [r["created"] for r in listed] == sorted(r["created"] for r in listed)
    _, page = a.get("/v1/rooms?limit=2&offset=3")
    assert [r["id"] for r in page] == [r["id"] for r in listed[3:5]]
    # The room the bot plays in is made on B itself (``here``: no placement).
    status, room = request("POST", b.url + "/v1/rooms?here=true", {"max_players": 1})
    assert status == 201
    rid = room["id"]
    _, placed = a.get("/v1/cluster")
    assert {"room_id": rid, "node_id": "node-b", "state": "live"} in placed["rooms"]
    # A bot seated through A for the room on B: A sends it to B (307), whose ws_url the
    # bot connects to, and it walks through resets there.
    status, seen = a.get(f"/v1/rooms/{rid}")  # urllib follows the GET's 307
    assert status == 200 and seen["id"] == rid

    # A room on B deleted through A, and a log read through A, both sent on to B.
    on_b = next(r["room_id"] for r in burst["rooms"] if r["node_id"] == "node-b")
    assert request("DELETE", f"{a.url}/v1/rooms/{on_b}")[0] == 204
    assert b.get(f"/v1/rooms/{on_b}")[1]["state"] == "closed"
    status, log = a.get(f"/v1/rooms/{rid}/events")
    assert status == 200 and "room_created" in str(log)  # one line of JSON lines: parsed
    # A closed room is no longer in the room hash, but its log is still found on B.
    _, after_close = a.get("/v1/cluster")
    assert on_b not in {r["room_id"] for r in after_close["rooms"]}
    status, log = a.get(f"/v1/rooms/{on_b}/events")
    assert status == 200 and "room_created" in str(log)
    # A player socket opened on A for B's room is told where the room is (4012).
    ws_a = a.url.replace("http://", "ws://")
    assert refused(f"{ws_a}/v1/rooms/{rid}/ws") == ("room_elsewhere", 4012)
    assert refused(f"{ws_a}/v1/rooms/{rid}/spectate") == ("room_elsewhere", 4012)  # likewise
    killed: list[float] = []

    async def walk() -> Bot:
        space = await new_space(a.url, 2.2, 2.2)  # stored through A, read by B from Redis
        bot = Bot(a.url, rid, space, name="walker", rate=30, seed=1)
        await bot.join()
        playing = asyncio.create_task(bot.run(30.0))
        while bot.stats.resumes < 1:  # walk through a reset
            await asyncio.sleep(0.05)
        # B killed -9 mid-play: the bot's reconnects fail, and A tells it the room is gone.
        b.proc.send_signal(signal.SIGKILL)
        killed.append(time.monotonic())
        await asyncio.wait_for(playing, 25)
        return bot

    bot = asyncio.run(asyncio.wait_for(walk(), 40))
    # A reconnect through A now gets a clear close code: the room's process is gone.
    assert refused(f"{ws_a}/v1/rooms/{rid}/ws") == ("room_interrupted", 4011)
    assert refused(f"{ws_a}/v1/rooms/{rid}/spectate") == ("room_interrupted", 4011)
    # B's logs live in B's SQLite: with B gone, A says so rather than "no such room",
    # for the interrupted room and for the one closed before.
    for gone in (rid, on_b):
        status, problem = a.get(f"/v1/rooms/{gone}/events")
        assert status == 503 and problem["code"] == "log_unavailable"
        assert "node-b" in problem["detail"]
    assert bot._ws_url.startswith(f"ws://127.0.0.1:{b.port}/")
    assert bot.stats.resets >= 1 and bot.stats.resumes >= 1
    assert bot.stats.room_gone == "room_interrupted" and bot.stats.room_gone_at is not None
    assert bot.stats.room_gone_at - killed[0] < 5.0
    b.proc.wait(timeout=10)

    _, after = a.get("/v1/cluster")
    assert {n["node_id"] for n in after["nodes"]} == {"node-a"}  # B's entry expired
    assert {"room_id": rid, "node_id": "node-b", "state": "interrupted"} in after["rooms"]
    assert {"room_id": first, "node_id": "node-a", "state": "live"} in after["rooms"]
    assert a.get(f"/v1/rooms/{first}")[0] == 200  # rooms on A do not notice
    status, problem = a.get(f"/v1/rooms/{rid}")
    assert status == 503 and problem["code"] == "room_interrupted"
    assert "node-b" in problem["detail"]


def test_a_lone_service_says_it_is_not_clustered(tmp_path: Path) -> None:
    from tests.live_server import live_server

    with live_server(tmp_path) as server:
        status, problem = request("GET", server.http + "/v1/cluster")
    assert status == 404 and problem["code"] == "not_clustered"


def test_serve_workers_starts_one_cluster_of_processes_and_stops_them(
    redis_url: str, tmp_path: Path
) -> None:
    port = free_port()
    while True:  # two free ports in a row
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port + 1))
                break
            except OSError:
                port = free_port()
    cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port), "--data-dir",
           str(tmp_path), "--redis", redis_url, "--workers", "2",
           "--log-level", "warning"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT), "FAIRWALK_DECISION_WORKERS": "1"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    try:
        wait_for_port(port, proc, "fairwalk serve --workers 2")
        wait_for_port(port + 1, proc, "its second process")
        deadline = time.monotonic() + 30
        while True:
            status, view = request("GET", f"http://127.0.0.1:{port}/v1/cluster")
            ids = {n["node_id"] for n in view.get("nodes", [])} if status == 200 else set()
            if len(ids) == 2 or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        host = socket.gethostname()
        assert ids == {f"{host}-{port}-0", f"{host}-{port}-1"}
        urls = {n["http_url"] for n in view["nodes"]}
        assert f"http://127.0.0.1:{port + 1}" in urls
    finally:
        proc.kill()  # even killed outright, the parent takes its children with it
        proc.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port + 1), 0.5).close()
            time.sleep(0.2)
        except OSError:
            break
    # The second process went with the first.
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port + 1), 0.5):
        pass


def test_serve_names_a_redis_it_cannot_reach(tmp_path: Path) -> None:
    port = free_port()
    cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(free_port()), "--data-dir",
           str(tmp_path), "--redis", f"redis://127.0.0.1:{port}/0"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"cannot reach Redis at redis://127.0.0.1:{port}/0" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_redis_that_lost_its_keys_is_filled_again(
    nodes: tuple[Node, Node], redis_url: str
) -> None:
    import redis

    a, b = nodes
    square = {"name": "3 m", "boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    status, space = request("POST", a.url + "/v1/spaces", square)
    assert status == 201
    status, room = request("POST", b.url + "/v1/rooms?here=true", {"max_players": 1})
    assert status == 201
    status, closed = request("POST", b.url + "/v1/rooms?here=true", {"max_players": 1})
    assert status == 201 and request("DELETE", f"{b.url}/v1/rooms/{closed['id']}")[0] == 204
    client = redis.Redis.from_url(redis_url, decode_responses=True)
    client.flushall()  # as a restart without persistence would leave it
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        _, view = a.get("/v1/cluster")
        back = {n["node_id"] for n in view["nodes"]} == {"node-a", "node-b"}
        logs = client.hget("fairwalk:logs", closed["id"])
        if back and client.exists(f"fairwalk:space:{space['id']}") and view["rooms"] and logs:
            break
        time.sleep(0.1)
    assert {n["node_id"] for n in view["nodes"]} == {"node-a", "node-b"}
    assert {"room_id": room["id"], "node_id": "node-b", "state": "live"} in view["rooms"]
    assert client.exists(f"fairwalk:space:{space['id']}")  # B can seat with it again
    # Where the logs are is published again too, the closed room's included.
    assert client.hget("fairwalk:logs", closed["id"]) == "node-b"
    status, log = a.get(f"/v1/rooms/{closed['id']}/events")
    assert status == 200 and "room_created" in str(log)
    # The closed room's record too: A sends the request to B, which keeps it.
    status, record = a.get(f"/v1/rooms/{closed['id']}")
    assert status == 200 and record["state"] == "closed" and record["id"] == closed["id"]


def test_retention_forgets_where_the_deleted_logs_were(redis_url: str) -> None:
    from server.shell.cluster import LOGS, Cluster

    async def go() -> dict[str, str]:
        cluster = Cluster(
            redis_url, "node-x", "http://127.0.0.1:1", "ws://127.0.0.1:1", lambda: ([], 0)
        )
        try:
            await cluster.redis.hset(LOGS, mapping={"rm_a": "node-x", "rm_b": "node-x"})
            await cluster.redis.hset(LOGS, "rm_c", "node-y")
            await cluster.forget_logs(["rm_a", "rm_b"])
            left = await cluster.redis.hgetall(LOGS)
            return {str(k): str(v) for k, v in left.items()}
        finally:
            await cluster.stop()

    assert asyncio.run(go()) == {"rm_c": "node-y"}


def test_a_process_back_on_its_data_dir_clears_its_earlier_lifes_placements(
    redis_url: str,
) -> None:
    # A process killed with its rooms open, started again on the same data dir under a new
    # (random) node id: its store holds those rooms, now interrupted. Their placements
    # under the dead id would read as interrupted in the directory for good; its first
    # heartbeat drops them, and says its store now keeps their logs.
    from server.shell.cluster import LOGS, ROOMS, Cluster

    async def go() -> tuple[dict[str, str], dict[str, str]]:
        cluster = Cluster(
            redis_url, "node-new", "http://127.0.0.1:1", "ws://127.0.0.1:1",
            lambda: (["rm_open"], 1), logs=lambda: ["rm_old", "rm_open"],
        )  # fmt: skip
        try:
            await cluster.redis.hset(
                ROOMS, mapping={"rm_old": "node-dead", "rm_other": "node-b", "rm_x": "node-dead"}
            )
            await cluster.redis.hset(LOGS, mapping={"rm_old": "node-dead", "rm_x": "node-dead"})
            await cluster.start()
            placed = await cluster.redis.hgetall(ROOMS)
            logs = await cluster.redis.hgetall(LOGS)
            return {str(k): str(v) for k, v in placed.items()}, {
                str(k): str(v) for k, v in logs.items()
            }
        finally:
            await cluster.stop()

    placed, logs = asyncio.run(go())
    # Another process's rooms, and a dead process's that this store never held, stay.
    assert placed == {"rm_open": "node-new", "rm_other": "node-b", "rm_x": "node-dead"}
    assert logs == {"rm_old": "node-new", "rm_open": "node-new", "rm_x": "node-dead"}


def test_the_placements_of_a_process_gone_for_good_move_to_interrupted(redis_url: str) -> None:
    # A process killed and never started again cannot clear its placements. Once its entry
    # has been gone forget_after seconds, a live process's heartbeat moves them out of the
    # room hash to interrupted keys, which still answer for them.
    from server.shell.cluster import INTERRUPTED, ROOMS, Cluster

    now = [0.0]

    def cluster(node: str, local: list[str], logs: list[str]) -> Cluster:
        return Cluster(
            redis_url, node, "http://127.0.0.1:1", "ws://127.0.0.1:1",
            lambda: (local, len(local)), logs=lambda: logs, forget_after=30.0,
            clock=lambda: now[0],
        )  # fmt: skip

    async def interrupted(c: Cluster) -> dict[str, str]:
        keys = [k async for k in c.redis.scan_iter(match=INTERRUPTED + "*")]
        return {k.removeprefix(INTERRUPTED): str(await c.redis.get(k)) for k in keys}

    async def go() -> list[object]:
        a = cluster("node-a", ["rm_mine"], [])
        seen: list[object] = []
        try:
            r = a.redis
            await r.hset(
                ROOMS, mapping={"rm_dead": "node-dead", "rm_b": "node-b", "rm_old": "node-c"}
            )
            entry = {"node_id": "node-b", "http_url": "h", "ws_url": "w", "rooms": 1, "players": 0}
            await r.set("fairwalk:node:node-b", json.dumps(entry), px=60_000)  # alive, by hand
            await a.start()  # the first beat: the dead placements are fresh news
            seen.append(await r.hgetall(ROOMS))
            now[0] = 29.0
            await asyncio.to_thread(a._beat)
            seen.append(await r.hgetall(ROOMS))
            now[0] = 31.0
            await asyncio.to_thread(a._beat)
            seen.append(await r.hgetall(ROOMS))
            seen.append(await interrupted(a))
            seen.append(await a.owner("rm_dead"))
            seen.append({x["room_id"]: x["state"] for x in await a.rooms()})
            # node-c comes back under its old id, rm_old closed: it drops that interruption;
            # another process back on node-dead's data dir, under a new id, drops rm_dead's.
            c = cluster("node-c", [], [])
            await c.start()
            d = cluster("node-new", [], ["rm_dead"])
            await d.start()
            seen.append(await interrupted(a))
            await c.stop()
            await d.stop()
            await r.set(INTERRUPTED + "rm_gone", "node-x")
            await a.forget_logs(["rm_gone"])  # retention forgets the interruption too
            seen.append(await interrupted(a))
        finally:
            await a.stop()
        return seen

    first, before, after, moved, owner, states, back, forgotten = asyncio.run(go())
    placed = {"rm_mine": "node-a", "rm_b": "node-b"}
    dead = {"rm_dead": "node-dead", "rm_old": "node-c"}
    assert first == before == {**placed, **dead}
    assert after == placed
    assert moved == dead
    assert owner == ("node-dead", None)  # its process is gone: reported interrupted
    assert states == {"rm_mine": "live", "rm_b": "live", "rm_dead": "interrupted",
                      "rm_old": "interrupted"}  # fmt: skip
    assert back == {}
    assert forgotten == {}
