"""The asyncio shell: owns the clock, the sockets, the store and the worker thread.

Rooms are pure (:mod:`server.room`); this module feeds them messages with ``now`` and
carries out the effects they return.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from rdw_core.errors import TableMismatchError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable, table_key
from rdw_core.space import PhysicalSpace
from server.errors import CloseCode, ErrorCode, RoomError
from server.room.effects import Close, DecideReset, DecideSegment, Effect, Log, Send
from server.room.messages import Error, encode
from server.room.room import Room
from server.room.state import RoomConfig
from server.room.tokens import SeatSigner
from server.shell.connection import Connection
from server.shell.metrics import Metrics
from server.shell.settings import Settings
from server.shell.store import Store, load_or_create_secret

log = logging.getLogger("fairwalk")


@dataclass
class LiveRoom:
    room: Room
    conns: dict[str, Connection] = field(default_factory=dict)
    event_seq: int = 0
    tasks: set[asyncio.Task[None]] = field(default_factory=set)


class Service:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.store = Store(
            settings.data_dir / "fairwalk.sqlite3", batch_interval=settings.log_batch_interval
        )
        self.signer = SeatSigner(
            load_or_create_secret(settings.data_dir), lambda: secrets.token_hex(8)
        )
        self.rooms: dict[str, LiveRoom] = {}
        self.metrics = Metrics()
        self.tables: dict[str, SkeletonTable] = {}
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fairwalk-decide")
        self._t0_wall = time.time()
        self._t0_mono = time.monotonic()
        self._ticker: asyncio.Task[None] | None = None
        self._draining = False
        self.interrupted_at_start = self.store.mark_interrupted(self.now())

    def now(self) -> float:
        """Server time: wall-clock seconds, advancing monotonically."""
        return self._t0_wall + (time.monotonic() - self._t0_mono)

    # -- life cycle ----------------------------------------------------------------------

    async def start(self) -> None:
        self._ticker = asyncio.create_task(self._tick_loop(), name="fairwalk-tick")

    async def drain(self) -> None:
        """Tell every player the server is going away (close 1001) and log it."""
        if self._draining:
            return
        self._draining = True
        now = self.now()
        closing = []
        for live in list(self.rooms.values()):
            self._log(live, Log("shutdown", None, {}), now)
            for conn in list(live.conns.values()):
                self.send_error(conn, ErrorCode.ROOM_CLOSED, "the server is shutting down")
                conn.close(CloseCode.GOING_AWAY)
                closing.append(conn)
            self.store.set_room_state(live.room.room_id, "interrupted", now)
        for conn in closing:
            await conn.wait_closed()

    async def stop(self) -> None:
        if self._ticker:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
        await self.drain()
        self.executor.shutdown(wait=True)
        await asyncio.to_thread(self.store.close)

    async def _tick_loop(self) -> None:
        interval = self.settings.tick_interval
        expected = time.monotonic() + interval
        while True:
            await asyncio.sleep(max(0.0, expected - time.monotonic()))
            self.metrics.loop_lag = max(0.0, time.monotonic() - expected)
            expected = time.monotonic() + interval
            now = self.now()
            for live in list(self.rooms.values()):
                try:
                    self.dispatch(live, live.room.tick(now))
                except Exception:  # one broken room must not stop the others' clocks
                    log.exception("tick failed in room %s", live.room.room_id)

    # -- spaces and tables ---------------------------------------------------------------

    def table_for(self, space_id: str, params: ControllerParams) -> SkeletonTable:
        """The skeleton table of a stored space for ``params`` (built once, then cached)."""
        row = self.store.space(space_id)
        if row is None:
            raise RoomError(f"no space {space_id}")
        space = PhysicalSpace.from_dict(row["layout"], buffer=params.buffer)
        key = table_key(space, params)
        table = self.tables.get(key)
        if table is None:
            table = self._stored_table(row, space, params, key)
            self.tables[key] = table
        return table

    @staticmethod
    def _stored_table(
        row: dict[str, Any], space: PhysicalSpace, params: ControllerParams, key: str
    ) -> SkeletonTable:
        if row["table_key"] == key:
            try:
                return SkeletonTable.from_bytes(row["table"], space, params)
            except TableMismatchError:
                pass  # written by an older version of the format: build it again
        return SkeletonTable.build(space, params)

    def space_in_use(self, space_id: str) -> bool:
        return any(
            p.space_id == space_id
            for live in self.rooms.values()
            for p in live.room.players.values()
        )

    # -- rooms ---------------------------------------------------------------------------

    def create_room(
        self,
        *,
        method: str,
        max_players: int,
        target_mode: str,
        params: ControllerParams,
        config: dict[str, Any],
    ) -> LiveRoom:
        room_id = "rm_" + secrets.token_hex(6)
        room_config = RoomConfig(
            seat_ttl=self.settings.seat_ttl,
            reconnect_grace=self.settings.reconnect_grace,
            reset_timeout=self.settings.reset_timeout,
            pose_log_hz=self.settings.pose_log_hz,
        )
        now = self.now()
        seed = secrets.randbits(63)
        room = Room(
            room_id,
            tokens=lambda: secrets.token_urlsafe(24),
            method=method,
            max_players=max_players,
            target_mode=target_mode,
            params=params,
            config=room_config,
            seed=seed,
        )
        live = LiveRoom(room)
        self.rooms[room_id] = live
        self.store.put_room(room_id, config, "live", now)
        # The seed goes into the log, so a study can replay the room's random targets.
        self._log(live, Log("room_created", None, {**config, "seed": seed}), now)
        return live

    def close_room(self, room_id: str) -> None:
        live = self.rooms.pop(room_id)
        now = self.now()
        self.dispatch(live, live.room.close(now))
        self.store.set_room_state(room_id, "closed", now)

    # -- effects -------------------------------------------------------------------------

    def dispatch(self, live: LiveRoom, effects: list[Effect]) -> None:
        now = self.now()
        for eff in effects:
            match eff:
                case Send(to=to, message=message):
                    text = encode(message)
                    if isinstance(message, Error):
                        self.metrics.errors_sent += 1
                    for pid in to:
                        conn = live.conns.get(pid)
                        if conn is None:
                            continue
                        if conn.push(text):
                            self.metrics.messages_out += 1
                        else:
                            self._drop_slow(live, conn)
                case Log():
                    self._log(live, eff, now)
                case DecideReset():
                    self.metrics.resets += 1
                    self._spawn(live, self._decide_reset(live, eff))
                case DecideSegment():
                    self._spawn(live, self._decide_segment(live, eff))
                case Close(player_id=pid, code=code):
                    conn = live.conns.pop(pid, None)
                    if conn is not None:
                        conn.close(code)

    def _spawn(self, live: LiveRoom, coro: Any) -> None:
        task = asyncio.ensure_future(coro)
        live.tasks.add(task)
        task.add_done_callback(live.tasks.discard)

    def _log(self, live: LiveRoom, eff: Log, now: float) -> None:
        live.event_seq += 1
        self.store.append_events(
            [(live.room.room_id, live.event_seq, now, eff.kind, eff.player_id, eff.data)]
        )

    def _drop_slow(self, live: LiveRoom, conn: Connection) -> None:
        self.metrics.dropped_slow += 1
        live.conns.pop(conn.player_id, None)
        conn.close(CloseCode.POLICY)
        self.dispatch(live, live.room.disconnect(conn.player_id, self.now()))
        self._log(live, Log("slow_consumer", conn.player_id, {}), self.now())

    async def _off_loop(self, kind: str, fn: Any, *args: Any) -> Any:
        """Run a controller call on the worker thread, timing it for /metrics."""
        t0 = time.perf_counter()
        result = await asyncio.get_running_loop().run_in_executor(self.executor, fn, *args)
        self.metrics.decision_seconds[kind].observe(time.perf_counter() - t0)
        return result

    async def _decide_reset(self, live: LiveRoom, eff: DecideReset) -> None:
        room = live.room
        decisions = await self._off_loop("reset", eff.run)
        self.dispatch(live, room.apply_reset_decisions(eff.reset_id, decisions, self.now()))

    async def _decide_segment(self, live: LiveRoom, eff: DecideSegment) -> None:
        room = live.room
        decision = await self._off_loop("segment", eff.run)
        self.dispatch(
            live, room.apply_segment_decision(eff.player_id, eff.segment, decision, self.now())
        )

    def send_error(self, conn: Connection, code: ErrorCode, message: str) -> None:
        """An ``error`` straight from the shell (not from a room), counted like the others."""
        conn.push(encode(Error(code=code, message=message)))
        self.metrics.errors_sent += 1
