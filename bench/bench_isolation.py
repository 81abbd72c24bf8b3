"""Reset latency of a small room, alone and while a large room resets back to back.

One ``fairwalk serve`` process (default settings: two decision workers). The large room:
16 players walking straight in a 120-vertex room with a heavy controller (k = 32, 120
orientations), so some player is always at a wall and its decisions are the costliest the
room parameters allow. The small room: one player in a 2 m square, walking straight and
turning at each reset. Latency is from the server's ``reset_triggered`` event to the
``reset`` message arriving at the small room's player (one machine, one clock). The
baseline is the same small room with the large room idle.

Run: .venv/bin/python bench/bench_isolation.py [--resets 25]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import websockets

from clients.http import call

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_server import fairwalk_serve

RATE = 30.0  # poses a second
SPEED = 1.2  # m/s
TURN = 8.0  # rad/s when turning to a reset heading


class Walker:
    """A scripted headset: walks straight, turns to each reset heading, says done."""

    def __init__(self, ws: Any, x: float, y: float, heading: float) -> None:
        self.ws = ws
        self.pose = [x, y, heading]
        self.seq = 0
        self.reset: dict[str, Any] | None = None
        self.reported = False
        self.arrivals: dict[int, float] = {}  # reset_id -> wall time it arrived

    async def run(self, until: asyncio.Event) -> None:
        reader = asyncio.create_task(self._read())
        try:
            while not until.is_set():
                await self._step(1.0 / RATE)
                await asyncio.sleep(1.0 / RATE)
        finally:
            reader.cancel()

    async def _read(self) -> None:
        async for raw in self.ws:
            if isinstance(raw, str) and raw.startswith('{"type":"world"'):
                continue  # a scripted headset draws no avatars: measure the server, not us
            msg = json.loads(raw)
            if msg["type"] == "reset":
                self.arrivals[msg["reset_id"]] = time.time()
                self.reset, self.reported = msg, False
            elif msg["type"] == "resume":
                self.reset = None

    async def _step(self, dt: float) -> None:
        x, y, h = self.pose
        done = False
        if self.reset is not None:
            left = math.remainder(self.reset["heading"] - h, 2 * math.pi)
            h += max(-TURN * dt, min(TURN * dt, left))
            done = abs(left) < math.radians(2) and not self.reported
        else:
            x, y = x + SPEED * dt * math.cos(h), y + SPEED * dt * math.sin(h)
        h = math.remainder(h, 2 * math.pi)
        self.pose = [x, y, h]
        self.seq += 1
        pose = {"x": x, "y": y, "heading": h}
        await self.ws.send(
            json.dumps({"type": "pose", "seq": self.seq, "t": 0, "physical": pose, "virtual": pose})
        )
        if done and self.reset is not None:
            self.reported = True
            await self.ws.send(
                json.dumps({"type": "reset_done", "reset_id": self.reset["reset_id"]})
            )


async def join(base: str, room: str, space: str, x: float, y: float, h: float) -> Walker:
    body = {"name": "w", "space_id": space}
    url = f"{base}/v1/rooms/{room}/seats"
    seat = await asyncio.to_thread(lambda: call("POST", url, body, timeout=300))
    ws = await websockets.connect(seat["ws_url"], open_timeout=10)
    await ws.send(json.dumps({"type": "hello", "protocol": 1, "seat_token": seat["seat_token"]}))
    while json.loads(await ws.recv())["type"] != "welcome":
        pass
    return Walker(ws, x, y, h)


def flower(n: int = 120, r: float = 4.0) -> list[list[float]]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rr = r * (1 + 0.25 * np.sin(5 * t))
    points: list[list[float]] = np.c_[rr * np.cos(t), rr * np.sin(t)].tolist()
    return points


async def measure(base: str, small: Walker, room: str, resets: int) -> list[float]:
    """Walk the small room until ``resets`` resets arrived; latencies in ms."""
    stop = asyncio.Event()
    task = asyncio.create_task(small.run(stop))
    before = set(small.arrivals)
    while len(small.arrivals) < len(before) + resets:
        await asyncio.sleep(0.1)
    stop.set()
    await task
    events = await asyncio.to_thread(call, "GET", f"{base}/v1/rooms/{room}/events")
    triggered = {
        e["data"]["reset_id"]: e["t"]
        for e in map(json.loads, events.splitlines())
        if e["kind"] == "reset_triggered"
    }
    new = sorted(set(small.arrivals) - before)
    return [1e3 * (small.arrivals[r] - triggered[r]) for r in new]


async def main(resets: int) -> dict[str, Any]:
    with fairwalk_serve() as (base, _, _):
        return await _run(base, resets)


async def _run(base: str, resets: int) -> dict[str, Any]:
    square = call("POST", f"{base}/v1/spaces", {"boundary": [[0, 0], [2, 0], [2, 2], [0, 2]]})
    small_room = call("POST", f"{base}/v1/rooms", {"max_players": 1})["id"]
    small = await join(base, small_room, square["id"], 1.0, 1.0, 0.0)
    baseline = await measure(base, small, small_room, resets)

    big = call("POST", f"{base}/v1/spaces", {"name": "flower", "boundary": flower()})
    heavy = {"k": 32, "orientations": 120}
    big_room = call("POST", f"{base}/v1/rooms", {"max_players": 16, "params": heavy})["id"]
    t0 = time.perf_counter()
    walkers = [
        await join(base, big_room, big["id"], 1.2 * math.cos(a), 1.2 * math.sin(a), a)
        for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)
    ]
    seated_s = time.perf_counter() - t0  # the first seat builds the heavy table
    stop = asyncio.Event()
    load = [asyncio.create_task(w.run(stop)) for w in walkers]
    await asyncio.sleep(2.0)
    loaded = await measure(base, small, small_room, resets)
    stop.set()
    await asyncio.gather(*load)
    large_resets = len(walkers[0].arrivals)
    metrics = call("GET", f"{base}/metrics")

    def metric(name: str) -> float:
        return next(float(ln.split()[1]) for ln in metrics.splitlines() if ln.startswith(name))

    fallbacks = metric("fairwalk_fallback_resets_total")
    decide_s = metric('fairwalk_decision_seconds_sum{kind="reset"}')
    decisions = metric('fairwalk_decision_seconds_count{kind="reset"}')
    return {
        "baseline": baseline,
        "loaded": loaded,
        "large_room_resets": large_resets,
        "seat_16_s": seated_s,
        "fallbacks": fallbacks,
        "mean_decision_ms": 1e3 * decide_s / max(1.0, decisions),
    }


def report(result: dict[str, Any]) -> None:
    for name in ("baseline", "loaded"):
        ms = np.array(result[name])
        print(
            f"{name:>8}: {len(ms)} resets, p50 {np.percentile(ms, 50):.1f} ms, "
            f"p99 {np.percentile(ms, 99):.1f} ms, max {ms.max():.1f} ms"
        )
    b, lo = np.array(result["baseline"]), np.array(result["loaded"])
    print(
        f"loaded/baseline p99: {np.percentile(lo, 99) / np.percentile(b, 99):.2f}; the large "
        f"room reset {result['large_room_resets']} times meanwhile (fallbacks "
        f"{result['fallbacks']:.0f}; mean reset decision over both rooms "
        f"{result['mean_decision_ms']:.0f} ms); seating its 16 players (and building "
        f"their table) took {result['seat_16_s']:.1f} s"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--resets", type=int, default=25)
    report(asyncio.run(main(parser.parse_args().resets)))
