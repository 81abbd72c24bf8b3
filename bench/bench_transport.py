"""What uvicorn's WebSocket costs the server per pose at 90 Hz, before any room logic: the
floor under bench_load.py's figures (a benchmark, not a test).

A bare uvicorn sink (bench/echo_server.py --sink: the service's WebSocket settings, each
frame's JSON parsed, nothing answered) on core 0; N connections from this process on core
1, each sending a bot's pose at 90 Hz. The same N bots then play against ``fairwalk
serve`` (bench_load.py's rooms of 4 in 5 m squares, its world at 30 Hz). Each line gives
the server's CPU per frame it received over the middle of the run (the sink's clients
count what they sent, the service counts on its /metrics; one core of bots falls behind at
a few hundred players, and the line says what share of their frames arrived), per
player-second at 90 Hz, and the players one whole core would hold at that cost.
Run: .venv/bin/python bench/bench_transport.py [--players 64 128 256]
"""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import orjson
import websockets

from clients.http import request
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
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return proc
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"{cmd[0]} did not start")


def cpu_share(
    pid: int, start_after: float, seconds: float, out: list[float], count: Callable[[], float]
) -> None:
    """Appends the process's share of a core and ``count``'s rate over the window."""
    time.sleep(start_after)
    c0, n0, t0 = cpu_seconds(pid), count(), time.monotonic()
    time.sleep(seconds)
    c1, n1, t1 = cpu_seconds(pid), count(), time.monotonic()
    out += [(c1 - c0) / (t1 - t0), (n1 - n0) / (t1 - t0)]


def messages_in(base: str) -> Callable[[], float]:
    """The service's own count of frames received (its /metrics)."""

    def count() -> float:
        _, text = request("GET", f"{base}/metrics")
        return sum(
            float(line.split()[-1])
            for line in str(text).splitlines()
            if line.startswith("fairwalk_messages_in_total")
        )

    return count


SENT = [0]  # poses the sink's clients sent


async def stream(port: int, players: int) -> None:
    async def one(stop: float) -> None:
        async with websockets.connect(f"ws://127.0.0.1:{port}/", compression=None) as ws:
            tick = time.monotonic()
            while time.monotonic() < stop:
                await ws.send(POSE, text=True)
                SENT[0] += 1
                tick += 1.0 / RATE
                await asyncio.sleep(max(0.0, tick - time.monotonic()))

    stop = time.monotonic() + WARM + MEASURE + 0.5
    await asyncio.gather(*(one(stop) for _ in range(players)))


def report(name: str, players: int, share: float, rate: float) -> None:
    """The server's CPU per frame it received (the clients may not have kept up), and what
    that makes a player at 90 Hz."""
    per_frame = share / rate
    per_player = per_frame * RATE
    print(
        f"{name:15s} {players:4d} players at {RATE:g} Hz ({rate / (players * RATE):4.0%} of "
        f"their frames arrived): server {share:4.0%} of a core, {per_frame * 1e6:5.1f} us a "
        f"frame, {per_player * 1e3:5.2f} ms CPU per player-second "
        f"({1 / per_player:4,.0f} players a core)",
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
        meter = threading.Thread(
            target=cpu_share, args=(sink.pid, WARM, MEASURE, share, lambda: float(SENT[0]))
        )
        meter.start()
        asyncio.run(stream(port, players))
        meter.join()
        sink.terminate()
        sink.wait(10)
        report("uvicorn sink", players, *share)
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
            count = messages_in(plan.server)
            meter = threading.Thread(
                target=cpu_share, args=(server.pid, WARM, MEASURE, share, count)
            )
            meter.start()
            s = run_load(plan, live=False)
            meter.join()
            server.terminate()
            server.wait(30)
        report("fairwalk serve", players, *share)
        if s["failed"] or s["dropped"]:
            print(f"  ({s['failed']} bots failed to join, {s['dropped']} were dropped)")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--players", type=int, nargs="+", default=[64, 128, 256])
    main(parser.parse_args().players)
