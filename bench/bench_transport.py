"""What uvicorn's WebSocket costs the server per pose at 90 Hz, before any room logic: the
floor under bench_load.py's figures (a benchmark, not a test).

A bare uvicorn sink (bench/echo_server.py --sink: the service's WebSocket settings, each
frame's JSON parsed, nothing answered) on core 0; N connections from this process on core
1, each sending a bot's pose at 90 Hz. The same N bots then play against ``fairwalk
serve`` (bench_load.py's rooms of 4 in 5 m squares, its world at 30 Hz). Both lines give
the server's CPU per player-second, measured over the middle of each run, and the players
one whole core would hold at that cost.
Run: .venv/bin/python bench/bench_transport.py [--players 64 128 256]
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import orjson
import websockets

from clients.sim_client.load import LoadPlan, run_load

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_load import cpu_seconds, free_ports

ROOT = Path(__file__).resolve().parent.parent
RATE = 90.0
POSE = orjson.dumps({
    "type": "pose", "seq": 1234, "t": 12345.678912,
    "physical": {"x": 1.2345678, "y": 2.3456789, "heading": -1.2345678},
    "virtual": {"x": 11.2345678, "y": -22.3456789, "heading": 2.2345678},
})  # fmt: skip
WARM, MEASURE = 2.0, 4.0  # seconds: connections settle, then the CPU is read


def start(cmd: list[str], port: int, env: dict[str, str]) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(proc.pid, {0})
    for _ in range(100):
        try:
            import socket

            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return proc
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"{cmd[0]} did not start")


def cpu_share(pid: int, start_after: float, seconds: float, out: list[float]) -> None:
    time.sleep(start_after)
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    out.append((cpu_seconds(pid) - c0) / (time.monotonic() - t0))


async def stream(port: int, players: int) -> None:
    async def one(stop: float) -> None:
        async with websockets.connect(f"ws://127.0.0.1:{port}/", compression=None) as ws:
            tick = time.monotonic()
            while time.monotonic() < stop:
                await ws.send(POSE, text=True)
                tick += 1.0 / RATE
                await asyncio.sleep(max(0.0, tick - time.monotonic()))

    stop = time.monotonic() + WARM + MEASURE + 0.5
    await asyncio.gather(*(one(stop) for _ in range(players)))


def report(name: str, players: int, share: float) -> None:
    per_player = share / players
    print(
        f"{name:18s} {players:4d} players at {RATE:g} Hz: server {share:4.0%} of a core, "
        f"{per_player * 1e3:5.2f} ms CPU per player-second "
        f"({per_player / RATE * 1e6:5.1f} us a pose; {1 / per_player:4,.0f} players a core)",
        flush=True,
    )


def main(counts: list[int]) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {1})
    for players in counts:
        port = free_ports(1)
        sink = start(
            [sys.executable, str(ROOT / "bench" / "echo_server.py"), str(port), "--sink"],
            port, dict(os.environ),
        )  # fmt: skip
        share: list[float] = []
        meter = threading.Thread(target=cpu_share, args=(sink.pid, WARM, MEASURE, share))
        meter.start()
        asyncio.run(stream(port, players))
        meter.join()
        sink.terminate()
        sink.wait(10)
        report("uvicorn sink", players, share[0])
    for players in counts:
        port = free_ports(1)
        with tempfile.TemporaryDirectory() as data:
            env = {**os.environ, "FAIRWALK_DATA_DIR": data}
            server = start([sys.executable, "-m", "fairwalk", "serve", "--port", str(port)],
                           port, env)  # fmt: skip
            time.sleep(1.0)
            plan = LoadPlan(
                server=f"http://127.0.0.1:{port}", rooms=max(1, players // 4), players=4,
                rate=RATE, duration=WARM + MEASURE + 0.5,
            )  # fmt: skip
            share = []
            meter = threading.Thread(target=cpu_share, args=(server.pid, WARM, MEASURE, share))
            meter.start()
            s = run_load(plan, live=False)
            meter.join()
            server.terminate()
            server.wait(30)
        sent = s["poses_sent"] / (players * RATE * plan.duration)
        report("fairwalk serve", players, share[0])
        if sent < 0.95:
            print(f"  (bots sent {sent:.0%} of their poses: this process was the limit)")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--players", type=int, nargs="+", default=[64, 128, 256])
    main(parser.parse_args().players)
