"""The shared world's relay: pose in to peers out, and the bytes it costs.

One ``fairwalk serve`` process; R rooms of 6 players each send poses at 90 Hz (with a head
and two hands) for D seconds, walking slow circles. For every pose and every other player
of its room, the latency is from the moment the pose was sent to the first ``world``
snapshot that shows it (or a later one) arriving at that player; all clients run in this
process, on one clock. Rooms relay at ``sync_hz`` 30 (the default; a tick is 33.3 ms). The
baseline is the same load with ``sync_hz`` 1 (the relay almost off): pose throughput and
ping p99 of both runs say what the relay costs the service.

Run: .venv/bin/python bench/bench_world.py [--rooms 4] [--seconds 8]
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

RATE = 90.0
PLAYERS = 6
HANDS = [
    {"side": "left", "position": [-0.2, 1.2, -0.3], "orientation": [0.0, 0.0, 0.0, 1.0]},
    {"side": "right", "position": [0.2, 1.2, -0.3], "orientation": [0.0, 0.0, 0.0, 1.0]},
]


class Client:
    def __init__(self, ws: Any, player_id: str, sent: dict[str, dict[int, float]]) -> None:
        self.ws = ws
        self.player_id = player_id
        self.sent = sent  # every client's send times, by player and seq
        self.seen: dict[str, int] = {}
        self.latencies: list[float] = []
        self.bytes_in = 0
        self.bytes_out = 0
        self.pings: list[float] = []

    async def read(self) -> None:
        async for raw in self.ws:
            now = time.perf_counter()
            self.bytes_in += len(raw)
            msg = json.loads(raw)
            if msg["type"] == "world":
                for other in msg["players"]:
                    pid, seq = other["player_id"], other["seq"]
                    last = self.seen.get(pid, seq)
                    times = self.sent.get(pid, {})
                    self.latencies += [
                        now - times[k] for k in range(last + 1, seq + 1) if k in times
                    ]
                    self.seen[pid] = seq
            elif msg["type"] == "pong":
                self.pings.append(now - msg["t"])

    async def play(self, phase: float, seconds: float) -> int:
        mine = self.sent.setdefault(self.player_id, {})
        seq, t0 = 0, time.perf_counter()
        next_tick = t0
        while (now := time.perf_counter()) - t0 < seconds:
            a = phase + 0.8 * (now - t0)
            h = math.remainder(a, 2 * math.pi)  # radians within a turn, as the server takes
            pose = {"x": 2.5 + 0.5 * math.cos(a), "y": 2.5 + 0.5 * math.sin(a), "heading": h}
            head = {"position": [pose["x"], 1.7, -pose["y"]], "orientation": [0, 0, 0, 1]}
            seq += 1
            frame = json.dumps(
                {
                    "type": "pose",
                    "seq": seq,
                    "t": now,
                    "physical": pose,
                    "virtual": pose,
                    "head": head,
                    "hands": HANDS,
                }
            )
            mine[seq] = time.perf_counter()
            await self.ws.send(frame)
            self.bytes_out += len(frame)
            if seq % 18 == 0:  # five pings a second
                await self.ws.send(json.dumps({"type": "ping", "t": time.perf_counter()}))
            next_tick += 1.0 / RATE
            await asyncio.sleep(max(0.0, next_tick - time.perf_counter()))
        return seq


async def run(rooms: int, seconds: float, sync_hz: float) -> dict[str, Any]:
    with fairwalk_serve() as (base, _, _):
        return await _load(base, rooms, seconds, sync_hz)


async def _load(base: str, rooms: int, seconds: float, sync_hz: float) -> dict[str, Any]:
    square = {"boundary": [[0, 0], [5, 0], [5, 5], [0, 5]]}
    space = call("POST", f"{base}/v1/spaces", square)["id"]
    sent: dict[str, dict[int, float]] = {}
    clients = []
    for _ in range(rooms):
        body = {"max_players": PLAYERS, "sync_hz": sync_hz}
        room = call("POST", f"{base}/v1/rooms", body)["id"]
        for i in range(PLAYERS):
            seat = call(
                "POST", f"{base}/v1/rooms/{room}/seats", {"name": f"p{i}", "space_id": space}
            )
            ws = await websockets.connect(seat["ws_url"], open_timeout=10, max_queue=None)
            hello = {"type": "hello", "protocol": 1, "seat_token": seat["seat_token"]}
            await ws.send(json.dumps(hello))
            while json.loads(await ws.recv())["type"] != "welcome":
                pass
            clients.append(Client(ws, seat["player_id"], sent))
    readers = [asyncio.create_task(c.read()) for c in clients]
    n = len(clients)
    poses = await asyncio.gather(
        *(c.play(2 * math.pi * i / n, seconds) for i, c in enumerate(clients))
    )
    await asyncio.sleep(0.2)
    for r in readers:
        r.cancel()
    for c in clients:
        await c.ws.close()
    lat = np.array([x for c in clients for x in c.latencies]) * 1e3
    pings = np.array([x for c in clients for x in c.pings]) * 1e3
    return {
        "players": n,
        "poses_per_s": sum(poses) / seconds,
        "latency_p50": float(np.percentile(lat, 50)) if len(lat) else math.nan,
        "latency_p99": float(np.percentile(lat, 99)) if len(lat) else math.nan,
        "latency_n": len(lat),
        "ping_p99": float(np.percentile(pings, 99)),
        "in_per_player": sum(c.bytes_out for c in clients) / n / seconds,
        "out_per_player": sum(c.bytes_in for c in clients) / n / seconds,
    }


def report(name: str, r: dict[str, Any], sync_hz: float) -> None:
    print(
        f"{name}: {r['players']} players at {RATE:g} Hz, sync {sync_hz:g} Hz: "
        f"{r['poses_per_s']:,.0f} poses/s sent; pose to peers p50 {r['latency_p50']:.1f} ms, "
        f"p99 {r['latency_p99']:.1f} ms ({r['latency_n']:,} deliveries); ping p99 "
        f"{r['ping_p99']:.1f} ms; per player {r['in_per_player'] / 1e3:.1f} kB/s in, "
        f"{r['out_per_player'] / 1e3:.1f} kB/s out"
    )


async def main(rooms: int, seconds: float) -> None:
    relay = await run(rooms, seconds, 30.0)
    report("relay   ", relay, 30.0)
    base = await run(rooms, seconds, 1.0)
    report("baseline", base, 1.0)
    print(
        f"relay/baseline: poses/s {relay['poses_per_s'] / base['poses_per_s']:.2f}, ping p99 "
        f"{relay['ping_p99'] / base['ping_p99']:.2f}; target pose to peers p99 <= "
        f"{1e3 / 30 + 5:.1f} ms (one tick + 5 ms)"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--rooms", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    asyncio.run(main(args.rooms, args.seconds))
