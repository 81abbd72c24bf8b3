"""``fairwalk bots``: R rooms of P bots against one server, bounded in count and time.

Loopback only: a load test is aimed at a server on this machine.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import multiprocessing
import sys
import time
import urllib.parse
from collections import Counter
from collections.abc import Coroutine, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from clients.errors import LoadPlanError
from clients.http import call
from clients.sim_client.bot import Bot

MAX_BOTS = 2000
MAX_DURATION = 3600.0
DEFAULT_LAYOUT = {"name": "5 m square", "boundary": [[0, 0], [5, 0], [5, 5], [0, 5]]}


@dataclass(frozen=True)
class LoadPlan:
    server: str
    rooms: int
    players: int
    rate: float = 90.0
    duration: float = 30.0
    spaces: tuple[str, ...] = ()
    method: str = "bottleneck"
    procs: int = 1
    seed: int = 0
    sync_hz: float = 30.0  # the rooms' world snapshots a second


def check_loopback(server: str) -> None:
    host = urllib.parse.urlparse(server).hostname or ""
    try:
        ok = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise LoadPlanError(f"fairwalk bots only targets a server on this machine, not {host!r}")


def prepare(plan: LoadPlan) -> list[tuple[str, list[str]]]:
    """Create the spaces and rooms; returns (room_id, space ids of its players) per room."""
    layouts = [json.loads(Path(p).read_text()) for p in plan.spaces] or [DEFAULT_LAYOUT]
    space_ids = [call("POST", f"{plan.server}/v1/spaces", lay)["id"] for lay in layouts]
    rooms = []
    for _ in range(plan.rooms):
        body = {"method": plan.method, "max_players": plan.players, "sync_hz": plan.sync_hz}
        room = call("POST", f"{plan.server}/v1/rooms", body)
        rooms.append((room["id"], [space_ids[i % len(space_ids)] for i in range(plan.players)]))
    return rooms


async def run_rooms(
    plan: LoadPlan, rooms: list[tuple[str, list[str]]], offset: int, live: bool
) -> dict[str, Any]:
    bots = [
        (
            rid,
            Bot(
                plan.server,
                rid,
                sp,
                name=f"bot{offset + r}-{i}",
                rate=plan.rate,
                seed=plan.seed * 1_000_003 + (offset + r) * 1000 + i,
            ),
        )
        for r, (rid, spaces) in enumerate(rooms)
        for i, sp in enumerate(spaces)
    ]
    start = time.monotonic()
    over = asyncio.Event()

    async def play() -> None:
        try:
            await run_fleet([b for _, b in bots], plan.duration)
        finally:
            over.set()

    async def report() -> None:
        while live and not over.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(over.wait(), 1.0)
            s = summarise(bots, time.monotonic() - start)
            print(
                f"\r{s['elapsed']:5.0f} s  connected {s['connected']:4d}  failed {s['failed']}  "
                f"dropped {s['dropped']}  poses/s {s['poses_per_s']:8.0f}  "
                f"ping p99 {s['ping_ms']['p99']:6.1f} ms  resets {s['resets']}",
                end="",
                file=sys.stderr,
                flush=True,
            )

    await asyncio.gather(play(), report())
    if live:
        print(file=sys.stderr)
    return summarise(bots, time.monotonic() - start, raw=True)


async def run_fleet(bots: Sequence[Bot], duration: float) -> None:
    """Run every bot for ``duration`` seconds at once, each starting at its own share of
    the period (the poses arrive spread out, as headsets' do)."""
    n = max(1, len(bots))
    await asyncio.gather(*(b.run(duration, offset=(i / n) / b.rate) for i, b in enumerate(bots)))


def summarise(bots: list[tuple[str, Bot]], elapsed: float, raw: bool = False) -> dict[str, Any]:
    rtts = [r for _, b in bots for r in b.stats.rtts]
    errors: Counter[str] = Counter()
    for _, b in bots:
        errors.update(b.stats.errors)
    skews = []
    by_room: dict[str, list[Bot]] = {}
    for rid, b in bots:
        by_room.setdefault(rid, []).append(b)
    for members in by_room.values():
        ids = set.intersection(*(set(b.stats.reset_received) for b in members))
        for r in ids:
            times = [b.stats.reset_received[r] for b in members]
            skews.append(max(times) - min(times))
    out: dict[str, Any] = {
        "elapsed": elapsed,
        "bots": len(bots),
        "connected": sum(b.stats.connects > 0 and not b.stats.failed for _, b in bots),
        "failed": sum(b.stats.failed for _, b in bots),
        "dropped": sum(b.stats.drops for _, b in bots),
        "reconnected": sum(b.stats.reconnects for _, b in bots),
        "poses_sent": sum(b.stats.poses_sent for _, b in bots),
        "messages_received": sum(b.stats.messages_received for _, b in bots),
        "poses_per_s": sum(b.stats.poses_sent for _, b in bots) / max(elapsed, 1e-9),
        "messages_per_s": sum(b.stats.messages_received for _, b in bots) / max(elapsed, 1e-9),
        "ping_ms": _percentiles(rtts),
        "reset_skew_ms": _percentiles(skews),
        # Common resets per room (every bot of a room hears the same ones), summed.
        "resets": sum(
            len(set().union(*(b.stats.reset_received for b in members)))
            for members in by_room.values()
        ),
        "resumes": sum(b.stats.resumes for _, b in bots),
        "errors": dict(errors),
    }
    if raw:
        out["_rtts"] = rtts
        out["_skews"] = skews
    return out


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50": float("nan"), "p95": float("nan"), "p99": float("nan"), "max": float("nan")}
    p50, p95, p99 = np.percentile(values, [50, 95, 99]) * 1e3
    return {
        "p50": float(p50),
        "p95": float(p95),
        "p99": float(p99),
        "max": float(max(values) * 1e3),
    }


def _run(main: Coroutine[Any, Any, dict[str, Any]]) -> dict[str, Any]:
    """Run the bots on uvloop where it is installed (the server's loop too): a bot then
    costs this process less than the server it loads."""
    try:
        import uvloop
    except ImportError:
        return asyncio.run(main)
    with asyncio.Runner(loop_factory=uvloop.new_event_loop) as runner:
        return runner.run(main)


def _worker(args: tuple[LoadPlan, list[tuple[str, list[str]]], int]) -> dict[str, Any]:
    plan, rooms, offset = args
    return _run(run_rooms(plan, rooms, offset, live=False))


def run_load(plan: LoadPlan, *, live: bool = True) -> dict[str, Any]:
    """Run the plan; the merged summary (what ``--json`` writes)."""
    check_loopback(plan.server)
    if plan.rooms * plan.players > MAX_BOTS:
        raise LoadPlanError(f"at most {MAX_BOTS} bots per run")
    if not 0 < plan.duration <= MAX_DURATION:
        raise LoadPlanError(f"duration must be in (0, {MAX_DURATION:g}] seconds")
    rooms = prepare(plan)
    if plan.procs <= 1:
        result = _run(run_rooms(plan, rooms, 0, live))
    else:
        chunks = [rooms[i :: plan.procs] for i in range(plan.procs)]
        offsets = [i * len(rooms) for i in range(plan.procs)]
        with multiprocessing.get_context("spawn").Pool(plan.procs) as pool:
            parts = pool.map(
                _worker, [(plan, c, o) for c, o in zip(chunks, offsets, strict=True) if c]
            )
        result = _merge(parts)
    result.pop("_rtts", None)
    result.pop("_skews", None)
    return result


def _merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"elapsed": max(p["elapsed"] for p in parts)}
    for key in (
        "bots",
        "connected",
        "failed",
        "dropped",
        "reconnected",
        "poses_sent",
        "messages_received",
        "resets",
        "resumes",
    ):
        out[key] = sum(p[key] for p in parts)
    out["poses_per_s"] = out["poses_sent"] / out["elapsed"]
    out["messages_per_s"] = out["messages_received"] / out["elapsed"]
    out["ping_ms"] = _percentiles([r for p in parts for r in p["_rtts"]])
    out["reset_skew_ms"] = _percentiles([s for p in parts for s in p["_skews"]])
    errors: Counter[str] = Counter()
    for p in parts:
        errors.update(p["errors"])
    out["errors"] = dict(errors)
    return out


def format_summary(s: dict[str, Any]) -> str:
    return "\n".join(
        [
            f"bots {s['bots']}: connected {s['connected']}, failed {s['failed']}, "
            f"dropped {s['dropped']}, reconnected {s['reconnected']}",
            f"poses sent {s['poses_per_s']:,.0f}/s, messages received {s['messages_per_s']:,.0f}/s",
            "ping ms p50 {p50:.2f} p95 {p95:.2f} p99 {p99:.2f}".format(**s["ping_ms"]),
            "reset fan-out skew ms p50 {p50:.3f} p99 {p99:.3f} max {max:.3f}".format(
                **s["reset_skew_ms"]
            ),
            f"resets {s['resets']}, resumes {s['resumes']}, errors {s['errors'] or 'none'}",
        ]
    )
