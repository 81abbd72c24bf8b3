"""How fast a cluster notices a dead process (a benchmark, not a test).

Starts Debian's redis-server and two ``fairwalk serve`` processes (A, B) on loopback, a
room on B with a bot walking in it (seated through A), then kills B with SIGKILL and times
(1) until A's ``GET /v1/cluster`` reports the room interrupted and (2) until the bot, its
reconnects failing, has been told by A that the room is gone. Three rounds.
Run: .venv/bin/python bench/bench_cluster.py
"""

from __future__ import annotations

import asyncio
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path

from clients.http import request
from clients.sim_client.bot import Bot

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_server import fairwalk_serve, free_port

ROUNDS = 3


def start_redis(data: str) -> tuple[str, subprocess.Popen[bytes]]:
    server = shutil.which("redis-server")
    if server is None:
        raise SystemExit("redis-server is missing (make test installs Debian's package)")
    port = free_port()
    cmd = [server, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--dir", data]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    time.sleep(0.3)
    return f"redis://127.0.0.1:{port}/0", proc


async def one_round(a: str, b: str, b_proc: subprocess.Popen[bytes]) -> tuple[float, float]:
    status, room = request("POST", b + "/v1/rooms?here=true", {"max_players": 1})
    assert status == 201, room
    rid = room["id"]
    status, space = request(
        "POST", a + "/v1/spaces", {"name": "3 m", "boundary": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    )
    assert status == 201, space
    bot = Bot(a, rid, space["id"], rate=30, seed=1)
    await bot.join()
    playing = asyncio.create_task(bot.run(60.0))
    await asyncio.sleep(1.0)
    b_proc.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    while True:
        _, view = await asyncio.to_thread(request, "GET", a + "/v1/cluster")
        if {"room_id": rid, "node_id": "node-b", "state": "interrupted"} in view["rooms"]:
            marked = time.monotonic() - killed
            break
        await asyncio.sleep(0.05)
    await asyncio.wait_for(playing, 30)
    assert bot.stats.room_gone_at is not None, "the bot was not told"
    return marked, bot.stats.room_gone_at - killed


def main() -> None:
    print("kill -9 of the process holding a room: seconds until ...")
    print("round  A reports it interrupted  its player is told")
    for r in range(ROUNDS):
        with ExitStack() as stack, tempfile.TemporaryDirectory() as data:
            url, redis_proc = start_redis(data)
            stack.callback(redis_proc.terminate)
            env = {"FAIRWALK_REDIS_URL": url, "FAIRWALK_DECISION_WORKERS": "1"}
            a, _, _ = stack.enter_context(fairwalk_serve(**env, FAIRWALK_NODE_ID="node-a"))
            b, b_proc, _ = stack.enter_context(fairwalk_serve(**env, FAIRWALK_NODE_ID="node-b"))
            marked, told = asyncio.run(one_round(a, b, b_proc))
            print(f"{r + 1:5d}  {marked:24.2f}  {told:17.2f}")


if __name__ == "__main__":
    main()
