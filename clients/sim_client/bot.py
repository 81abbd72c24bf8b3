"""A headless bot headset: the reference client of docs/protocol.md.

It joins through the HTTP API, speaks the WebSocket protocol, walks with the simulator's
user model (:mod:`rdw_sim.walker`), applies the gains it receives, turns to the reset
heading at 90 deg/s when told to reset, reports ``reset_done``, waits for ``resume``,
streams poses at a fixed rate, keeps a clock offset and round-trip estimate from
``ping``, and reconnects with its reconnect token after a drop, backing off exponentially.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import orjson
import websockets
from websockets.asyncio.client import ClientConnection

from clients.errors import ClientError, JoinRefusedError
from clients.http import call, request
from rdw_core.space import PhysicalSpace
from rdw_sim.seeding import np_random
from rdw_sim.walker import Walker, random_start, random_turn_target

WORLD_PREFIX = '{"type":"world"'
WORLDS_READ_EVERY = 30
RESET_TURN_RATE = math.pi / 2  # 90 deg/s
RESET_FACING = math.radians(1.0)
START_MARGIN = 0.1  # m beyond the reset buffer


@dataclass
class BotStats:
    poses_sent: int = 0
    messages_received: int = 0
    rtts: list[float] = field(default_factory=list)
    resets: int = 0
    resumes: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    connects: int = 0
    drops: int = 0
    reconnects: int = 0
    failed: bool = False
    reset_received: dict[int, float] = field(default_factory=dict)  # reset_id -> monotonic
    segments: list[int] = field(default_factory=list)
    rotation_gains: list[float] = field(default_factory=list)  # from every gains message
    peers_seen: set[str] = field(default_factory=set)  # other players in world snapshots
    worlds: int = 0
    room_gone: str | None = None  # why the room cannot be rejoined, as the service said
    room_gone_at: float | None = None  # monotonic time the bot learnt it


@dataclass
class Sample:
    """One recorded step, for checking a run afterwards."""

    t: float
    px: float
    py: float
    vx: float
    vy: float
    reset_id: int | None  # the open reset, if any


class Bot:
    def __init__(
        self,
        server: str,
        room_id: str,
        space_id: str,
        *,
        name: str = "bot",
        rate: float = 90.0,
        seed: int = 0,
        speed: float = 1.0,
        record: bool = False,
        reconnect_tries: int = 8,
    ) -> None:
        self.server = server.rstrip("/")
        self.room_id = room_id
        self.space_id = space_id
        self.name = name
        self.rate = rate
        self.rng = np_random(seed)
        self.speed = speed
        self.record = record
        self.reconnect_tries = reconnect_tries
        self.stats = BotStats()
        self.samples: list[Sample] = []
        self.player_id = ""
        self._worlds_skipped = 0
        self.frames: list[str] = []  # every frame received, when recording
        self.ws: ClientConnection | None = None
        self.space: PhysicalSpace | None = None
        self.walker = Walker((0.0, 0.0, 0.0), speed=speed)
        self.target: tuple[float, float] | None = None
        self.target_mode = "client"
        self.curvature = 0.0
        self.translation = 1.0
        self.rotation = 1.0
        self.reset: dict[str, Any] | None = None
        self.reset_reported = False
        self.clock_offset = 0.0
        self.rtt = 0.1
        self._seq = 0
        self._reconnect_token = ""
        self._ws_url = ""
        self._stopping = False

    # -- joining -------------------------------------------------------------------------

    async def join(self) -> None:
        seat = await asyncio.to_thread(
            call,
            "POST",
            f"{self.server}/v1/rooms/{self.room_id}/seats",
            {"name": self.name, "space_id": self.space_id},
        )
        self.player_id = seat["player_id"]
        self._ws_url = seat["ws_url"]
        await self._connect({"seat_token": seat["seat_token"]})

    async def _connect(self, credentials: dict[str, str]) -> None:
        ws = await websockets.connect(
            self._ws_url, open_timeout=5, close_timeout=2, compression=None, max_queue=None
        )
        await _send(ws, {"type": "hello", "protocol": 1, **credentials})
        while True:
            raw = await asyncio.wait_for(ws.recv(), 5)
            if self.record:
                self.frames.append(str(raw))
            msg = orjson.loads(raw)
            if msg["type"] == "welcome":
                break
            if msg["type"] == "error":
                await ws.close()
                raise JoinRefusedError(msg["code"], msg["message"])
        first = self.space is None
        self.ws = ws
        self.stats.connects += 1
        self._reconnect_token = msg["reconnect_token"]
        self.target_mode = msg["target_mode"]
        if first:
            self.space = PhysicalSpace.from_dict(msg["space"], buffer=msg["params"]["buffer"])
            self._place(msg["params"]["buffer"])

    def _place(self, buffer: float) -> None:
        """Start somewhere in the room with clearance, facing a random way."""
        assert self.space is not None
        start = random_start(self.rng, self.space.clearance(buffer), buffer + START_MARGIN)
        self.walker = Walker(start, speed=self.speed)

    # -- running -------------------------------------------------------------------------

    async def run(self, duration: float) -> BotStats:
        """Join (if not yet), play for ``duration`` seconds, then say bye."""
        try:
            if self.ws is None:
                await self.join()
        except (OSError, ClientError, TimeoutError, websockets.WebSocketException):
            self.stats.failed = True
            return self.stats
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline and not self._stopping:
            ws = self.ws
            assert ws is not None
            tasks = [
                asyncio.create_task(self._read(ws)),
                asyncio.create_task(self._play(ws, deadline)),
                asyncio.create_task(self._ping(ws)),
            ]
            done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for t in done:  # a dropped socket ends the reader: retrieved, not left to warn
                if not t.cancelled():
                    t.exception()
            for t in pending:
                t.cancel()
            for t in pending:
                with contextlib.suppress(asyncio.CancelledError, websockets.ConnectionClosed):
                    await t
            if time.monotonic() >= deadline or self._stopping:
                break
            self.stats.drops += 1
            if not await self._reconnect(deadline):
                self.stats.failed = True
                return self.stats
        with contextlib.suppress(Exception):
            if self.ws is not None:
                await _send(self.ws, {"type": "bye"})
                await self.ws.close()
        return self.stats

    async def _reconnect(self, deadline: float) -> bool:
        delay = 0.1
        for _ in range(self.reconnect_tries):
            if time.monotonic() >= deadline:
                return False
            await asyncio.sleep(delay)
            try:
                await self._connect({"reconnect_token": self._reconnect_token})
                self.stats.reconnects += 1
                return True
            except (OSError, ClientError, TimeoutError, websockets.WebSocketException):
                delay = min(5.0, delay * 2)
            if await self._room_gone():
                return False
        return False

    async def _room_gone(self) -> bool:
        """Ask the service (through the address joined, any process of a cluster) whether
        the room still exists; a closed or interrupted one ends the reconnecting."""
        try:
            status, body = await asyncio.to_thread(
                request, "GET", f"{self.server}/v1/rooms/{self.room_id}", timeout=2.0
            )
        except ClientError:
            return False  # the service is unreachable too: keep trying
        code = body.get("code") if isinstance(body, dict) else None
        state = body.get("state") if isinstance(body, dict) and status == 200 else None
        why = code if status in (404, 410, 503) and code else state
        if why in ("room_interrupted", "not_found", "closed", "interrupted"):
            self.stats.room_gone, self.stats.room_gone_at = str(why), time.monotonic()
            return True
        return False

    async def kill_connection(self) -> None:
        """Drop the socket without a goodbye, as a crashed headset would."""
        if self.ws is not None:
            self.ws.transport.abort()

    def stop(self) -> None:
        self._stopping = True

    async def _read(self, ws: ClientConnection) -> None:
        async for raw in ws:
            self.stats.messages_received += 1
            if self.record:
                self.frames.append(str(raw))
            if isinstance(raw, str) and raw.startswith(WORLD_PREFIX):
                # A bot has no avatars to draw: it reads one snapshot a second (who is
                # there), not all thirty, so a load test measures the server, not its bots.
                self._worlds_skipped = (self._worlds_skipped + 1) % WORLDS_READ_EVERY
                if self._worlds_skipped:
                    continue
            self.handle(orjson.loads(raw))

    def handle(self, msg: dict[str, Any]) -> None:
        kind = msg["type"]
        if kind == "gains":
            curvature = float(msg["curvature"])
            translation = float(msg["translation"])
            rotation = float(msg.get("rotation", 1.0))
            if not (math.isfinite(curvature) and translation > 0 and rotation > 0):
                # A walker divides by both gains: counted as the server's error, not applied.
                self.stats.errors["bad_gains"] += 1
                return
            self.curvature, self.translation, self.rotation = curvature, translation, rotation
            self.stats.rotation_gains.append(self.rotation)
            self.stats.segments.append(int(msg["segment"]))
        elif kind == "reset":
            rid = int(msg["reset_id"])
            if self.reset is None or self.reset["reset_id"] != rid:
                self.reset_reported = False
            self.reset = msg
            if rid not in self.stats.reset_received:  # a reconnect may deliver it again
                self.stats.reset_received[rid] = time.monotonic()
                self.stats.resets += 1
        elif kind == "world":
            self.stats.worlds += 1
            self.stats.peers_seen.update(p["player_id"] for p in msg["players"])
        elif kind == "resume":
            if self.reset is not None and msg["reset_id"] == self.reset["reset_id"]:
                # The turn toward the target is folded into the reset: walk off facing it.
                self.walker.face_virtually(float(self.reset["virtual_heading"]))
                self.reset = None
            elif msg.get("missed") and msg.get("virtual_heading") is not None:
                self.walker.face_virtually(float(msg["virtual_heading"]))
            self.stats.resumes += 1
        elif kind == "target":
            self.target = (float(msg["x"]), float(msg["y"]))
        elif kind == "pong":
            now = time.monotonic()
            rtt = now - float(msg["t"])
            self.rtt = 0.8 * self.rtt + 0.2 * rtt
            self.stats.rtts.append(rtt)
            self.clock_offset = float(msg["server_time"]) + rtt / 2 - time.time()
        elif kind == "error":
            self.stats.errors[msg["code"]] += 1

    async def _ping(self, ws: ClientConnection) -> None:
        while True:
            await _send(ws, {"type": "ping", "t": time.monotonic(), "rtt": self.rtt})
            await asyncio.sleep(1.0)

    async def _play(self, ws: ClientConnection, deadline: float) -> None:
        period = 1.0 / self.rate
        last = time.monotonic()
        next_tick = last
        while time.monotonic() < deadline and not self._stopping:
            next_tick += period
            await asyncio.sleep(max(0.0, next_tick - time.monotonic()))
            now = time.monotonic()
            dt, last = min(now - last, 0.25), now
            await self._step(ws, dt, now)

    async def _step(self, ws: ClientConnection, dt: float, now: float) -> None:
        w = self.walker
        done = False
        if self.reset is not None:
            # Frozen in the world: only the physical heading turns, toward the reset heading.
            left = w.turn_physically(float(self.reset["heading"]), RESET_TURN_RATE * dt)
            done = abs(left) <= RESET_FACING and not self.reset_reported
        else:
            if self.target is None and self.target_mode == "client":
                self.target = random_turn_target(self.rng, *w.virtual)
                await _send(ws, {"type": "target", "x": self.target[0], "y": self.target[1]})
            if self.target is not None and w.step(
                self.target, dt, self.curvature, self.translation, self.rotation
            ):
                self.target = None
        (px, py, ph), (vx, vy, vh) = w.physical, w.virtual
        ph, vh = math.remainder(ph, 2 * math.pi), math.remainder(vh, 2 * math.pi)
        self._seq += 1
        await _send(
            ws,
            {
                "type": "pose",
                "seq": self._seq,
                "t": now,
                "physical": {"x": px, "y": py, "heading": ph},
                "virtual": {"x": vx, "y": vy, "heading": vh},
            },
        )
        self.stats.poses_sent += 1
        if done and self.reset is not None:
            # After the pose that faces the reset heading: the server checks that pose.
            self.reset_reported = True
            await _send(ws, {"type": "reset_done", "reset_id": self.reset["reset_id"]})
        if self.record:
            rid = int(self.reset["reset_id"]) if self.reset is not None else None
            self.samples.append(Sample(now, px, py, vx, vy, rid))


async def _send(ws: ClientConnection, message: dict[str, Any]) -> None:
    """One message as a text frame; orjson writes it several times faster than json, which
    matters at 90 poses a second for every bot of a load test."""
    await ws.send(orjson.dumps(message), text=True)
