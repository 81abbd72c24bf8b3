"""How much of the event log a ``kill -9`` loses, at 32 and at 128 players.

A ``fairwalk serve`` process logs every pose (``FAIRWALK_POSE_LOG_HZ`` above the pose
rate) while P players in rooms of four stream poses at 20 Hz. After a few seconds the
server gets SIGKILL; the SQLite file is then opened directly and the newest committed
event compared with the moment of the kill (one machine, one clock). Each size runs
three times. Run: .venv/bin/python bench/bench_durability.py
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import sqlite3
import sys
import time
from pathlib import Path
from typing import Any

import websockets

from clients.http import call

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_server import fairwalk_serve

RATE = 20.0
STREAM_S = 4.0
RUNS = 3


async def stream(seat: dict[str, Any], phase: float, stop: asyncio.Event) -> int:
    """Walk a slow 0.5 m circle in the middle of a 5 m room until stopped."""
    sent = 0
    try:
        async with websockets.connect(seat["ws_url"], open_timeout=20) as ws:
            hello = {"type": "hello", "protocol": 1, "seat_token": seat["seat_token"]}
            await ws.send(json.dumps(hello))
            while json.loads(await ws.recv())["type"] != "welcome":
                pass
            reader = asyncio.create_task(_drain(ws))
            seq, t0 = 0, time.monotonic()
            while not stop.is_set():
                a = phase + (time.monotonic() - t0)  # 0.5 m/s on a 0.5 m radius
                pose = {"x": 2.5 + 0.5 * math.cos(a), "y": 2.5 + 0.5 * math.sin(a)}
                pose["heading"] = math.remainder(a + math.pi / 2, 2 * math.pi)
                seq += 1
                msg = {"type": "pose", "seq": seq, "t": 0, "physical": pose, "virtual": pose}
                await ws.send(json.dumps(msg))
                sent += 1
                await asyncio.sleep(1.0 / RATE)
            reader.cancel()
    except (websockets.ConnectionClosed, OSError):
        pass  # the server was killed under us: that is the point
    return sent


async def _drain(ws: Any) -> None:
    async for _ in ws:
        pass


async def one_run(players: int) -> dict[str, float]:
    with fairwalk_serve(FAIRWALK_POSE_LOG_HZ="1000") as (base, proc, data):
        square = {"boundary": [[0, 0], [5, 0], [5, 5], [0, 5]]}
        space = call("POST", f"{base}/v1/spaces", square)
        seats = []
        for r in range(players // 4):
            room = call("POST", f"{base}/v1/rooms", {"max_players": 4})["id"]
            for i in range(4):
                body = {"name": f"p{r}-{i}", "space_id": space["id"]}
                seats.append(call("POST", f"{base}/v1/rooms/{room}/seats", body))
        stop = asyncio.Event()
        tasks = [
            asyncio.create_task(stream(s, 2 * math.pi * i / len(seats), stop))
            for i, s in enumerate(seats)
        ]
        await asyncio.sleep(STREAM_S)
        killed_at = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        stop.set()
        sent = sum(await asyncio.gather(*tasks))
        with sqlite3.connect(data / "fairwalk.sqlite3") as conn:
            newest, count = conn.execute(
                "SELECT MAX(t), COUNT(*) FROM events WHERE kind = 'pose'"
            ).fetchone()
    return {"lost_ms": 1e3 * (killed_at - newest), "events": count, "poses_sent": sent}


async def main() -> None:
    for players in (32, 128):
        runs = [await one_run(players) for _ in range(RUNS)]
        lost = [r["lost_ms"] for r in runs]
        events = [int(r["events"]) for r in runs]
        print(
            f"{players:>3} players: kill -9 lost the last {', '.join(f'{x:.0f}' for x in lost)}"
            f" ms of events (max {max(lost):.0f} ms); {', '.join(map(str, events))} pose "
            f"events committed in {STREAM_S:g} s"
        )


if __name__ == "__main__":
    asyncio.run(main())
