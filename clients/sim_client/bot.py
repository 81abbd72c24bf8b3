"""A headless bot headset: the reference client of docs/protocol.md.

It joins through the HTTP API, speaks the WebSocket protocol, walks with the simulator's
user model (:mod:`rdw_sim.walker`), applies the gains it receives, turns to the reset
heading at 90 deg/s when told to reset, reports ``reset_done``, waits for ``resume``,
streams poses at a fixed rate, keeps a clock offset and round-trip estimate from
``ping``, and reconnects with its reconnect token after a drop, backing off exponentially.

The protocol is this class's, without I/O (frames in: :meth:`Bot.on_frame`; frames out:
:meth:`Bot.tick`); :mod:`clients.sim_client.connection` is its one I/O shell, a sans-I/O
WebSocket and a timer per pose, which :meth:`Bot.run` and a load test's fleet share.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass
from typing import Any

import orjson

from clients.errors import ClientError
from clients.http import call, request
from clients.sim_client.connection import JOIN_FAILURES, Player
from clients.sim_client.stats import BotStats
from rdw_core.space import PhysicalSpace
from rdw_sim.seeding import np_random
from rdw_sim.walker import Walker, random_start, random_turn_target

WORLD_PREFIX = '{"type":"world"'
WORLD_PREFIX_BYTES = WORLD_PREFIX.encode()
WORLDS_READ_EVERY = 30
RESET_TURN_RATE = math.pi / 2  # 90 deg/s
RESET_FACING = math.radians(1.0)
START_MARGIN = 0.1  # m beyond the reset buffer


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
        self._player: Player | None = None  # the connection, once joined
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
        """A seat through the HTTP API, then the WebSocket to its process, up to the
        ``welcome`` (raises what went wrong: a refused seat or hello, an unreachable or
        silent service)."""
        player = Player(self)
        await player.join()
        self._player = player

    async def run(self, duration: float, offset: float = 0.0) -> BotStats:
        """Join (if not yet), play for ``duration`` seconds, the first pose ``offset``
        seconds in, then say bye; reconnects with the reconnect token after a drop."""
        if self._player is None:
            try:
                await self.join()
            except JOIN_FAILURES:
                self.stats.failed = True
                return self.stats
        assert self._player is not None
        await self._player.play(duration, offset)
        return self.stats

    async def reserve_seat(self) -> dict[str, Any]:
        """A seat in the room, through the HTTP API: its player id, WebSocket address and
        seat token (the address is kept for reconnecting)."""
        seat: dict[str, Any] = await asyncio.to_thread(
            call,
            "POST",
            f"{self.server}/v1/rooms/{self.room_id}/seats",
            {"name": self.name, "space_id": self.space_id},
        )
        self.player_id = seat["player_id"]
        self._ws_url = seat["ws_url"]
        return seat

    @property
    def ws_url(self) -> str:
        """The WebSocket address of the seat's process (empty before a seat)."""
        return self._ws_url

    @property
    def stopping(self) -> bool:
        return self._stopping

    def stop(self) -> None:
        """End the run now: bye, and the connection closed (from any thread)."""
        self._stopping = True
        if self._player is not None:
            self._player.finish_soon()

    async def kill_connection(self) -> None:
        """Drop the socket without a goodbye, as a crashed headset would."""
        if self._player is not None:
            self._player.abort()

    async def room_gone(self) -> bool:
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

    # -- the protocol, without I/O (clients.sim_client.connection drives it) ---------------

    def hello_frame(self, credentials: dict[str, str]) -> bytes:
        """The first frame on a new connection: a seat token, or a reconnect token."""
        return orjson.dumps({"type": "hello", "protocol": 1, **credentials})

    def welcomed(self, msg: dict[str, Any]) -> None:
        """The service's ``welcome``: the room's space (placed in it on the first one) and
        the token to reconnect with."""
        first = self.space is None
        self.stats.connects += 1
        self._reconnect_token = msg["reconnect_token"]
        self.target_mode = msg["target_mode"]
        if first:
            self.space = PhysicalSpace.from_dict(msg["space"], buffer=msg["params"]["buffer"])
            self._place(msg["params"]["buffer"])

    @property
    def reconnect_credentials(self) -> dict[str, str]:
        return {"reconnect_token": self._reconnect_token}

    def on_frame(self, raw: str | bytes) -> None:
        """A frame received after the welcome."""
        self.stats.messages_received += 1
        if self.record:
            self.frames.append(raw if isinstance(raw, str) else raw.decode())
        prefix = WORLD_PREFIX if isinstance(raw, str) else WORLD_PREFIX_BYTES
        if raw.startswith(prefix):  # type: ignore[arg-type]
            # A bot has no avatars to draw: it reads one snapshot a second (who is there),
            # not all thirty, so a load test measures the server, not its bots.
            self._worlds_skipped = (self._worlds_skipped + 1) % WORLDS_READ_EVERY
            if self._worlds_skipped:
                return
        self.handle(orjson.loads(raw))

    def ping_frame(self, now: float) -> bytes:
        return orjson.dumps({"type": "ping", "t": now, "rtt": self.rtt})

    def bye_frame(self) -> bytes:
        return orjson.dumps({"type": "bye"})

    def _place(self, buffer: float) -> None:
        """Start somewhere in the room with clearance, facing a random way."""
        assert self.space is not None
        start = random_start(self.rng, self.space.clearance(buffer), buffer + START_MARGIN)
        self.walker = Walker(start, speed=self.speed)

    # -- what the service says ----------------------------------------------------------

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

    def tick(self, dt: float, now: float) -> list[bytes]:
        """One step of ``dt`` seconds at time ``now``: walk (or turn toward the reset
        heading), and the frames to send for it, in order: a new target where the bot
        draws its own, the pose, and ``reset_done`` after the pose that faces the reset
        heading (the server checks that pose). orjson writes them several times faster
        than json, which matters at 90 poses a second for every bot of a load test."""
        out = []
        w = self.walker
        done = False
        if self.reset is not None:
            # Frozen in the world: only the physical heading turns, toward the reset heading.
            left = w.turn_physically(float(self.reset["heading"]), RESET_TURN_RATE * dt)
            done = abs(left) <= RESET_FACING and not self.reset_reported
        else:
            if self.target is None and self.target_mode == "client":
                self.target = random_turn_target(self.rng, *w.virtual)
                out.append(
                    orjson.dumps({"type": "target", "x": self.target[0], "y": self.target[1]})
                )
            if self.target is not None and w.step(
                self.target, dt, self.curvature, self.translation, self.rotation
            ):
                self.target = None
        (px, py, ph), (vx, vy, vh) = w.physical, w.virtual
        ph, vh = math.remainder(ph, 2 * math.pi), math.remainder(vh, 2 * math.pi)
        self._seq += 1
        out.append(
            orjson.dumps(
                {
                    "type": "pose",
                    "seq": self._seq,
                    "t": now,
                    "physical": {"x": px, "y": py, "heading": ph},
                    "virtual": {"x": vx, "y": vy, "heading": vh},
                }
            )
        )
        self.stats.poses_sent += 1
        if done and self.reset is not None:
            self.reset_reported = True
            out.append(orjson.dumps({"type": "reset_done", "reset_id": self.reset["reset_id"]}))
        if self.record:
            rid = int(self.reset["reset_id"]) if self.reset is not None else None
            self.samples.append(Sample(now, px, py, vx, vy, rid))
        return out
