"""Poses per second one service process takes, and ping p99 under that load.

Both servers run as one uvicorn process each, pinned to core 0 where the OS allows; the
load runs here (pinned to core 1): P players stream poses as fast as the server takes them
for D seconds while one more player pings every 20 ms. The baseline is a bare uvicorn
WebSocket echo server (bench/echo_server.py) with the same WebSocket settings; it echoes
every frame, which the load drains. Run: .venv/bin/python bench/bench_server.py
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import websockets

from clients.http import call

ROOT = Path(__file__).resolve().parent.parent
PLAYERS = 8
DURATION = 5.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pin(pid: int, core: int) -> None:
    if hasattr(os, "sched_setaffinity") and os.cpu_count() and os.cpu_count() > 1:  # type: ignore[operator]
        os.sched_setaffinity(pid, {core})


@contextlib.contextmanager
def fairwalk_serve(
    **env_extra: str,
) -> Iterator[tuple[str, subprocess.Popen[bytes], Path]]:
    """``fairwalk serve`` on a free port with a fresh data folder: (base URL, process,
    data folder); stopped afterwards unless the caller ended it already."""
    port = free_port()
    with tempfile.TemporaryDirectory() as data:
        env = {**os.environ, "PYTHONPATH": str(ROOT), **env_extra}
        cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port), "--data-dir", data]
        proc = start(cmd, port, env)
        try:
            yield f"http://127.0.0.1:{port}", proc, Path(data)
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=20)


def start(cmd: list[str], port: int, env: dict[str, str]) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    pin(proc.pid, 0)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return proc
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"{cmd} did not start")


def post(url: str, body: dict[str, Any]) -> Any:
    return call("POST", url, body)


def pose(seq: int) -> str:
    x = 2.5 + 0.3 * np.sin(seq * 0.01)
    return json.dumps(
        {
            "type": "pose",
            "seq": seq,
            "t": seq / 90,
            "physical": {"x": x, "y": 2.5, "heading": 1.0},
            "virtual": {"x": x, "y": 0.0, "heading": 1.0},
        }
    )


async def load(
    urls: list[str], hellos: Sequence[str | None], ping_url: str, ping_hello: str | None
) -> tuple[float, list[float]]:
    stop = time.monotonic() + DURATION
    sent = [0] * len(urls)

    async def drain(ws: Any) -> None:
        try:
            async for _ in ws:
                pass
        except websockets.ConnectionClosed:
            pass

    async def streamer(i: int) -> float:
        async with websockets.connect(urls[i], compression=None, max_queue=None) as ws:
            hello = hellos[i]
            if hello is not None:
                await ws.send(hello)
                await ws.recv()
            reader = asyncio.create_task(drain(ws))
            seq = 0
            while time.monotonic() < stop:
                for _ in range(20):
                    seq += 1
                    await ws.send(pose(seq))
                sent[i] = seq
                await asyncio.sleep(0)  # let the pinger and the keepalive run
            reader.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await reader
            # One ping after the last pose: its pong means every pose was taken.
            await ws.send(json.dumps({"type": "ping", "t": 0}))
            async with asyncio.timeout(30):
                while True:
                    msg = json.loads(await ws.recv())
                    if msg.get("type") in ("pong", "ping"):
                        return time.monotonic()

    async def pinger() -> list[float]:
        rtts = []
        async with websockets.connect(ping_url, compression=None) as ws:
            if ping_hello:
                await ws.send(ping_hello)
                await ws.recv()
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                await ws.send(json.dumps({"type": "ping", "t": t0}))
                while True:
                    msg = json.loads(await ws.recv())
                    if msg.get("type") in ("pong", "ping"):
                        break
                rtts.append(time.perf_counter() - t0)
                await asyncio.sleep(0.02)
        return rtts

    t0 = time.monotonic()
    rtts_task = asyncio.ensure_future(pinger())
    ends = await asyncio.gather(*(streamer(i) for i in range(len(urls))))
    rtts = await rtts_task
    end = max(ends)
    return sum(sent) / (end - t0), rtts


def bench_echo() -> tuple[float, list[float]]:
    port = free_port()
    proc = start([sys.executable, "bench/echo_server.py", str(port)], port, dict(os.environ))
    try:
        url = f"ws://127.0.0.1:{port}/"
        return asyncio.run(load([url] * PLAYERS, [None] * PLAYERS, url, None))
    finally:
        proc.terminate()
        proc.wait(10)


def bench_fairwalk() -> tuple[float, list[float]]:
    port = free_port()
    with tempfile.TemporaryDirectory() as data:
        env = {
            **os.environ,
            "FAIRWALK_DATA_DIR": data,
            "FAIRWALK_MAX_MESSAGES_PER_SECOND": "1e9",
            "FAIRWALK_OUTGOING_QUEUE": "100000",
        }
        proc = start([sys.executable, "-m", "fairwalk", "serve", "--port", str(port)], port, env)
        try:
            base = f"http://127.0.0.1:{port}"
            space = post(
                f"{base}/v1/spaces", {"name": "5 m", "boundary": [[0, 0], [5, 0], [5, 5], [0, 5]]}
            )
            urls, hellos = [], []
            rooms = [post(f"{base}/v1/rooms", {"max_players": 5})["id"] for _ in range(2)]
            for i in range(PLAYERS + 1):
                seat = post(
                    f"{base}/v1/rooms/{rooms[i % 2]}/seats",
                    {"name": f"b{i}", "space_id": space["id"]},
                )
                urls.append(seat["ws_url"])
                hellos.append(
                    json.dumps({"type": "hello", "protocol": 1, "seat_token": seat["seat_token"]})
                )
            return asyncio.run(load(urls[:-1], hellos[:-1], urls[-1], hellos[-1]))
        finally:
            proc.terminate()
            proc.wait(10)


def main() -> None:
    pin(0, 1)
    rows = []
    for name, fn in (("uvicorn echo (baseline)", bench_echo), ("fairwalk serve", bench_fairwalk)):
        rate, rtts = fn()
        p50, p99 = np.percentile(rtts, [50, 99]) * 1e3
        rows.append((name, rate, p50, p99))
        print(
            f"{name:<24} {rate:10,.0f} poses/s   ping p50 {p50:6.2f} ms  p99 {p99:6.2f} ms"
            f"  ({len(rtts)} pings, {PLAYERS} streaming players, {DURATION:g} s)"
        )
    base, ours = rows[0], rows[1]
    throughput, p99 = ours[1] / base[1], ours[3] / base[3]
    print(f"ratio fairwalk / echo: throughput {throughput:.2f}, ping p99 {p99:.2f}")


if __name__ == "__main__":
    main()
