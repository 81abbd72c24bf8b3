"""Find the knee: the most players at 90 Hz one server process holds with ping p99 under
20 ms and no dropped connection (a benchmark, not a test).

The server runs as its own process pinned to core 0; the bots run in this process pinned
to core 1. Each step runs rooms of 4 bots for 8 s. A step whose bots could not send 95 %
of the poses they owe is client-bound: this process, not the server, was the limit.
With ``--processes N`` the service is a cluster of N processes sharing a Redis started
here (``fairwalk serve --redis URL --workers N``), rooms placed by the service on the
least-loaded process, and nothing is pinned: on this 2-core machine the server processes
and the bots share both cores, so the script also prints the servers' CPU per player at
90 Hz and the number of players that CPU would allow on two whole cores.
Run: .venv/bin/python bench/bench_load.py [--per-room 4] [--sync-hz 30] [--processes 2]
[--repeat 3] (the shared world's relay: compare ``--per-room 6`` at ``--sync-hz 30`` and at
1; ``--repeat`` runs each step that many times and lets the median run's ping decide it,
since one run's p99 moves a step or two on a busy machine).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from clients.sim_client.load import LoadPlan, run_load

ROOT = Path(__file__).resolve().parent.parent
RATE = 90.0
DURATION = 8.0
PER_ROOM = 4
STEPS = (8, 16, 32, 48, 64, 96, 128, 160, 200)


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def family_cpu_seconds(pid: int) -> float:
    """:func:`cpu_seconds` of a process and of its direct children (the processes that
    ``fairwalk serve --workers N`` starts)."""
    total = cpu_seconds(pid)
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        kids = []
    return total + sum(cpu_seconds(int(k)) for k in kids)


def free_ports(n: int) -> int:
    """The first of ``n`` free loopback ports in a row."""
    while True:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            first = int(probe.getsockname()[1])
        try:
            for k in range(1, n):
                with socket.socket() as s:
                    s.bind(("127.0.0.1", first + k))
            return first
        except OSError:
            continue


def _step(
    plan: LoadPlan, players: int, server_pid: int, processes: int
) -> tuple[float, bool, bool]:
    """One run of a step, printed: (ping p99 ms, no drop or failure, the bots at rate)."""
    c0, s0, t0 = time.process_time(), family_cpu_seconds(server_pid), time.monotonic()
    s = run_load(plan, live=False)
    wall = time.monotonic() - t0
    client_cpu = (time.process_time() - c0) / wall
    server_cpu = (family_cpu_seconds(server_pid) - s0) / wall
    per_player = server_cpu / players  # cores per player at 90 Hz
    sent = s["poses_sent"] / (players * RATE * DURATION)
    clean = s["dropped"] == 0 and s["failed"] == 0
    ok = s["ping_ms"]["p99"] < 20.0 and clean
    bound = "client-bound" if sent < 0.95 else "at rate"
    print(
        f"{players:4d} players: {s['poses_per_s']:8,.0f} poses/s"
        f" ({sent:5.1%} of owed, {bound})"
        f"  ping p99 {s['ping_ms']['p99']:6.2f} ms  dropped {s['dropped']}"
        f"  resets {s['resets']}  skew p99 {s['reset_skew_ms']['p99']:.2f} ms"
        f"  cpu server {server_cpu:4.0%} bots {client_cpu:4.0%}"
        f"  server {per_player * 1e3:.2f} ms CPU per player-second"
        f" ({processes / per_player:,.0f} players on {processes} whole cores)"
        f"  {'ok' if ok else 'over'}",
        flush=True,
    )
    return float(s["ping_ms"]["p99"]), clean, sent >= 0.95


def main(
    per_room: int, sync_hz: float, processes: int = 1, pin: bool = True, repeat: int = 1
) -> None:
    can_pin = hasattr(os, "sched_setaffinity") and (os.cpu_count() or 1) > 1
    pinned = pin and processes == 1 and can_pin
    if pinned:
        os.sched_setaffinity(0, {1})
    port = free_ports(processes)
    with tempfile.TemporaryDirectory() as data:
        env = {**os.environ, "FAIRWALK_DATA_DIR": data}
        cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port)]
        redis = None
        if processes > 1:
            redis_port = free_ports(1)
            redis = subprocess.Popen(
                ["redis-server", "--port", str(redis_port), "--bind", "127.0.0.1", "--save", "",
                 "--dir", data],
                stdout=subprocess.DEVNULL,
            )  # fmt: skip
            time.sleep(0.3)
            cmd += ["--redis", f"redis://127.0.0.1:{redis_port}/0", "--workers", str(processes)]
        server = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
        if pinned:
            os.sched_setaffinity(server.pid, {0})
        try:
            for p in range(port, port + processes):
                for _ in range(100):
                    try:
                        socket.create_connection(("127.0.0.1", p), timeout=0.2).close()
                        break
                    except OSError:
                        time.sleep(0.1)
            time.sleep(1.5 if processes > 1 else 0.0)  # every process's first heartbeat
            knee = 0
            for step in STEPS:
                players = max(1, step // per_room) * per_room
                plan = LoadPlan(
                    server=f"http://127.0.0.1:{port}",
                    rooms=max(1, players // per_room),
                    players=per_room,
                    sync_hz=sync_hz,
                    rate=RATE,
                    duration=DURATION,
                )
                runs = [_step(plan, players, server.pid, processes) for _ in range(repeat)]
                p99s = sorted(p99 for p99, _, _ in runs)
                # The median run's ping decides the step; any drop or lag fails it.
                ok = p99s[len(p99s) // 2] < 20.0 and all(clean for _, clean, _ in runs)
                if repeat > 1:
                    print(f"      median ping p99 {p99s[len(p99s) // 2]:.2f} ms: "
                          f"{'ok' if ok else 'over'}", flush=True)  # fmt: skip
                if not ok or not all(at_rate for _, _, at_rate in runs):
                    break
                knee = players
            print(
                f"knee: {knee} players at {RATE:g} Hz ({per_room} a room, world at "
                f"{sync_hz:g} Hz, {processes} server process(es)) held with ping p99 < 20 ms "
                "and no drops"
            )
        finally:
            server.terminate()
            server.wait(30)
            if redis is not None:
                redis.terminate()
                redis.wait(10)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--per-room", type=int, default=PER_ROOM)
    parser.add_argument("--sync-hz", type=float, default=30.0)
    parser.add_argument("--processes", type=int, default=1, help="server processes (Redis)")
    parser.add_argument(
        "--no-pin", action="store_true", help="one process unpinned too (as with --processes)"
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="runs of each step; the median ping decides it"
    )
    args = parser.parse_args()
    main(args.per_room, args.sync_hz, args.processes, pin=not args.no_pin, repeat=args.repeat)
