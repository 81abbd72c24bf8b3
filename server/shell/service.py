"""The asyncio shell: owns the clock, the sockets, the store and the worker pools.

Rooms are pure (:mod:`server.room`); this module feeds them messages with ``now`` and
carries out the effects they return. Controller decisions run in worker processes, one at
a time per room (its lane) and never longer than the reset deadline before a safe heading
goes out instead; table builds run in a pool of their own, under a cost budget.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import secrets
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import orjson
from pebble import ProcessExpired

from rdw_core.errors import TableMismatchError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import (
    SkeletonTable,
    build_cost,
    estimated_bytes,
    estimated_cells,
    table_key,
)
from rdw_core.space import PhysicalSpace
from server.errors import CloseCode, ErrorCode, RoomError
from server.room.effects import (
    Close,
    DecideReset,
    DecideSegment,
    DecideTurn,
    Effect,
    Log,
    Send,
)
from server.room.messages import Error, encode
from server.room.room import Room
from server.room.state import RoomConfig
from server.room.tokens import SeatSigner
from server.shell import logs, workers
from server.shell.cluster import Cluster
from server.shell.connection import Connection
from server.shell.metrics import Metrics
from server.shell.pools import PoolClosedError, PoolFullError, WorkerPool
from server.shell.settings import Settings
from server.shell.store import Store, load_or_create_secret
from server.shell.table_cache import TableCache
from server.shell.workers import UserSpec

log = logging.getLogger("fairwalk")

# A room's segment decisions waiting in its lane at most; resets always queue.
MAX_SEGMENTS_WAITING = 8
RETENTION_CHECK = 3600.0  # seconds between rounds of deleting old rooms' logs


class ClusterUnavailableError(RoomError):
    """Redis, which says where rooms and spaces of other processes are, did not answer."""


class BuildRefusedError(RoomError):
    """A table build over the cost budget, or with the build queue full."""

    def __init__(self, message: str, *, busy: bool = False) -> None:
        super().__init__(message)
        self.busy = busy


# Log kinds whose data the players choose: bounded per room (Settings.max_room_log_mb).
PLAYER_PAYLOADS = frozenset({"event", "props"})


@dataclass
class LiveRoom:
    room: Room
    owner: str | None = None  # the API key that created it, for quotas
    conns: dict[str, Connection] = field(default_factory=dict)
    spectators: int = 0
    event_seq: int = 0
    logged_bytes: int = 0  # of the players' own payloads (events, properties) in the log
    log_budget_spent: bool = False
    tasks: set[asyncio.Task[None]] = field(default_factory=set)
    # The room's decisions run one at a time, in order; other rooms' never wait on them.
    lane: asyncio.Lock = field(default_factory=asyncio.Lock)
    segments_waiting: int = 0


class Service:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        db_path = settings.data_dir / "fairwalk.sqlite3"
        self.store = Store(db_path, commit_interval=settings.commit_interval)
        self.signer = SeatSigner(
            load_or_create_secret(settings.data_dir), lambda: secrets.token_hex(8)
        )
        self.rooms: dict[str, LiveRoom] = {}
        self.metrics = Metrics()
        self.metrics.gauge("fairwalk_rooms", "Live rooms.", lambda: len(self.rooms))
        self.metrics.gauge(
            "fairwalk_players",
            "Seated players.",
            lambda: sum(len(r.room.players) for r in self.rooms.values()),
        )
        self.metrics.gauge(
            "fairwalk_connections",
            "Open player connections.",
            lambda: sum(len(r.conns) for r in self.rooms.values()),
        )
        self.tables = TableCache(settings.table_cache_mb * 1024 * 1024)
        self._seating: Counter[str] = Counter()  # seats being prepared, by space
        self._deleting: set[str] = set()  # spaces whose deletion is under way
        # Tables stored for parameters other than their space's own, for the workers to
        # read while rooms use them (_release_unused_tables). None is in use at a start.
        self._extra_keys: set[str] = set()
        self.store.delete_all_extra_tables().result(timeout=30)
        self._building: dict[str, asyncio.Future[SkeletonTable]] = {}
        self.decisions = WorkerPool(
            "decision", settings.decision_workers, str(db_path), timeout=settings.decision_timeout
        )
        self.builds = WorkerPool(
            "build",
            settings.build_workers,
            str(db_path),
            timeout=settings.build_timeout,
            max_waiting=settings.max_pending_builds,
        )
        self._t0_wall = time.time()
        self._t0_mono = time.monotonic()
        self._ticker: asyncio.Task[None] | None = None
        self._syncer: asyncio.Task[None] | None = None
        self._retention: asyncio.Task[None] | None = None
        self._draining = False
        self.cluster: Cluster | None = None
        self._free_tasks: set[asyncio.Task[Any]] = set()
        self.interrupted_at_start = self.store.mark_interrupted(self.now())

    def _stored_spaces(self) -> list[dict[str, Any]]:
        """Every space this process stores, as full rows (the cluster's heartbeat thread
        shares them again when Redis has lost them)."""
        rows = (self.store.space(s["id"]) for s in self.store.spaces())
        return [r for r in rows if r is not None]

    def now(self) -> float:
        """Server time: wall-clock seconds, advancing monotonically."""
        return self._t0_wall + (time.monotonic() - self._t0_mono)

    # -- life cycle ----------------------------------------------------------------------

    async def start(self) -> None:
        # Workers first: starting them can hold this thread for a while on a busy machine,
        # and a cluster entry written before that could expire before its next heartbeat.
        self.decisions.warm()
        s = self.settings
        if s.redis_url:
            http_url = (s.public_url or f"http://{s.host}:{s.port}").rstrip("/")
            self.cluster = Cluster(
                s.redis_url,
                s.node_id or "node-" + secrets.token_hex(4),
                http_url,
                "ws" + http_url.removeprefix("http"),
                lambda: (list(self.rooms), sum(len(r.room.players) for r in self.rooms.values())),
                spaces=self._stored_spaces,
                logs=self.store.room_ids,
            )
            await self.cluster.start()
        if s.log_retention_days > 0:
            self._retention = asyncio.create_task(
                self._retention_loop(s.log_retention_days * 86400.0), name="fairwalk-retention"
            )
        self._ticker = asyncio.create_task(self._tick_loop(), name="fairwalk-tick")
        self._syncer = asyncio.create_task(self._sync_loop(), name="fairwalk-world")

    async def drain(self) -> None:
        """Tell every player the server is going away (close 1001) and log it."""
        if self._draining:
            return
        self._draining = True
        # Uploads waiting on a build get a 503 now rather than holding the shutdown.
        await self.builds.join()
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
        for loop_task in (self._ticker, self._syncer, self._retention):
            if loop_task:
                loop_task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await loop_task
        await self.drain()
        # Running builds and decisions are stopped, not waited for: a build can take minutes.
        for live in self.rooms.values():
            for task in list(live.tasks):
                task.cancel()
        await self.decisions.join()
        await self.builds.join()
        if self.cluster is not None:
            await self.cluster.stop()
        await asyncio.to_thread(self.store.close)

    async def _tick_loop(self) -> None:
        interval = self.settings.tick_interval
        expected = time.monotonic() + interval
        while True:
            await asyncio.sleep(max(0.0, expected - time.monotonic()))
            self.metrics.loop_lag.observe(max(0.0, time.monotonic() - expected))
            expected = time.monotonic() + interval
            now = self.now()
            for live in list(self.rooms.values()):
                try:
                    self.dispatch(live, live.room.tick(now))
                except Exception:  # one broken room must not stop the others' clocks
                    log.exception("tick failed in room %s", live.room.room_id)
                if live.room.closed:  # closed itself (empty past its time to live)
                    self.rooms.pop(live.room.room_id, None)
                    self.store.set_room_state(live.room.room_id, "closed", now)
                    self._release_unused_tables()
                    if self.cluster is not None:  # not awaited: the clocks go on
                        self._spawn_free(self.cluster.forget(live.room.room_id))

    async def _retention_loop(self, keep: float) -> None:
        """Delete closed rooms' records and logs once they are ``keep`` seconds old: at
        the start, then every hour (or twice in ``keep``, if that is shorter)."""
        while True:
            await self.expire_logs(keep)
            await asyncio.sleep(min(RETENTION_CHECK, keep / 2))

    async def expire_logs(self, keep: float) -> list[str]:
        """Delete the records and logs of rooms that ended over ``keep`` seconds ago;
        returns their ids. A failure is logged, and the next round tries again."""
        try:
            ids = await asyncio.wrap_future(self.store.delete_ended_before(self.now() - keep))
            if ids and self.cluster is not None:
                await self.cluster.forget_logs(ids)
        except Exception:
            log.exception("deleting old room logs failed")
            return []
        if ids:
            log.info("deleted %d closed rooms' logs older than %g days", len(ids), keep / 86400)
        return ids

    async def _sync_loop(self) -> None:
        """The shared world's clock: each room sends its snapshots when they are due."""
        longest = self.settings.world_tick
        while True:
            # Wake when the first room's snapshot is due, so none waits for a loop tick.
            due = min((live.room.next_sync for live in self.rooms.values()), default=math.inf)
            await asyncio.sleep(min(longest, max(0.001, due - self.now())))
            now = self.now()
            for live in list(self.rooms.values()):
                try:
                    self.dispatch(live, live.room.sync(now))
                except Exception:
                    log.exception("world sync failed in room %s", live.room.room_id)

    # -- spaces and tables ---------------------------------------------------------------

    async def space_of(self, space_id: str, params: ControllerParams) -> tuple[Any, PhysicalSpace]:
        """A stored space's row and geometry (read and validated off the event loop)."""
        row = await asyncio.to_thread(self.store.space, space_id)
        if row is None and self.cluster is not None:
            try:
                row = await self.cluster.shared_space(space_id)
            except Exception as exc:
                raise ClusterUnavailableError(f"Redis did not answer: {exc}") from None
            if row is not None:  # stored by another process: kept here from now on
                await asyncio.wrap_future(self.store.put_space(
                    row["id"], row["name"], row["layout"], row["table"], row["table_key"],
                    row["info"], row["created"], if_absent=True,
                ))  # fmt: skip
        if row is None:
            raise RoomError(f"no space {space_id}")
        space = await asyncio.to_thread(
            PhysicalSpace.from_dict, row["layout"], buffer=params.buffer
        )
        return row, space

    async def table_for(self, space_id: str, params: ControllerParams) -> SkeletonTable:
        """The skeleton table of a stored space for ``params``: cached, loaded, or built in
        the build pool when its estimated cost is within the budget."""
        row, space = await self.space_of(space_id, params)
        key = table_key(space, params)
        table = self.tables.get(key)
        if table is not None:
            return table
        if row["table_key"] == key:
            # A table written by an older version of the format is built again below.
            with contextlib.suppress(TableMismatchError):
                table = await asyncio.to_thread(_loaded, row["table"], space, params)
        if table is None:
            table = await self.build_table(space, params)
            blob = table.to_bytes()
            if row["table_key"] == key:
                stored = self.store.replace_space_table(space_id, blob)
            else:  # other parameters than the space's own: the workers read it from here
                stored = self.store.put_table(key, space.to_dict(), blob)
                self._extra_keys.add(key)
            await asyncio.wrap_future(stored)
        self.tables.put(table)
        return table

    def check_cost(self, space: PhysicalSpace, params: ControllerParams, budget: float) -> float:
        size_mb = estimated_bytes(space, params) / 2**20
        if size_mb > self.settings.max_table_mb:
            raise BuildRefusedError(
                f"the skeleton table would take {size_mb:.3g} MB (about "
                f"{estimated_cells(space, params):.0f} cells x {params.orientations} "
                f"headings); the limit is {self.settings.max_table_mb:g} MB: use a smaller "
                f"layout, or a coarser delta or fewer orientations"
            )
        cost = build_cost(space, params)
        if cost > budget:
            raise BuildRefusedError(
                f"the skeleton table would cost {cost:.3g} units (cells x headings x "
                f"candidates x tests); the budget is {budget:.3g}: use a smaller or simpler "
                f"layout, or a coarser delta or fewer orientations"
            )
        return cost

    async def build_table(
        self, space: PhysicalSpace, params: ControllerParams, budget: float | None = None
    ) -> SkeletonTable:
        """Build a table in the build pool (one build per key at a time)."""
        # Off the loop: the cost of a large outline takes seconds to work out (its core is
        # a buffer of the whole floor), and every room's poses wait on the loop.
        limit = self.settings.max_build_cost if budget is None else budget
        await asyncio.to_thread(self.check_cost, space, params, limit)
        key = table_key(space, params)
        running = self._building.get(key)
        if running is None:
            running = asyncio.ensure_future(self._build(space, params))
            self._building[key] = running
            running.add_done_callback(lambda _: self._building.pop(key, None))
        return await asyncio.shield(running)

    async def _build(self, space: PhysicalSpace, params: ControllerParams) -> SkeletonTable:
        try:
            blob, seconds = await self.builds.run(workers.build_table, space.to_dict(), params)
        except PoolFullError as exc:
            raise BuildRefusedError(f"the table builder is busy: {exc}", busy=True) from None
        except PoolClosedError:
            raise BuildRefusedError("the service is shutting down", busy=True) from None
        except TimeoutError:
            raise BuildRefusedError(
                f"the table build took over {self.settings.build_timeout:g} s and was stopped",
                busy=True,
            ) from None
        except (ProcessExpired, RuntimeError) as exc:  # a worker died, or the pool broke
            log.error("table build failed: %r", exc)
            raise BuildRefusedError("the table builder failed; try again", busy=True) from None
        self.metrics.build_seconds.observe(seconds)
        return await asyncio.to_thread(_loaded, blob, space, params)

    def _release_unused_tables(self) -> None:
        """Drop, from memory and from the store, the tables for other parameters than a
        space's own that no live room's player has: a client seating one space under
        ever new parameters (every buffer value is a new table) filled the disk with them.
        Not while a seat is being prepared, which may be about to use one."""
        if self._seating or not self._extra_keys:
            return
        used = {p.table.key for live in self.rooms.values() for p in live.room.players.values()}
        unused = self._extra_keys - used
        if unused:
            self._extra_keys -= unused
            for key in unused:
                self.tables.drop(key)
            self.store.delete_tables(sorted(unused))

    def space_in_use(self, space_id: str) -> bool:
        """A live room's player has the space, or a seat for it is being prepared."""
        return space_id in self._seating or any(
            p.space_id == space_id
            for live in self.rooms.values()
            for p in live.room.players.values()
        )

    @contextlib.contextmanager
    def seating(self, space_id: str) -> Iterator[None]:
        """While a seat on ``space_id`` is prepared (its table loaded or built), the space
        counts as in use: deleting it then would leave the seat on a space that is gone."""
        if space_id in self._deleting:
            raise RoomError(f"no space {space_id}")
        self._seating[space_id] += 1
        try:
            yield
        finally:
            self._seating[space_id] -= 1
            if not self._seating[space_id]:
                del self._seating[space_id]

    @contextlib.contextmanager
    def deleting(self, space_id: str) -> Iterator[None]:
        """While a space is deleted, no seat on it begins."""
        self._deleting.add(space_id)
        try:
            yield
        finally:
            self._deleting.discard(space_id)

    # -- rooms ---------------------------------------------------------------------------

    async def create_room(
        self,
        *,
        owner: str | None,
        method: str,
        max_players: int,
        target_mode: str,
        params: ControllerParams,
        config: dict[str, Any],
        sync_hz: float = 30.0,
    ) -> LiveRoom:
        room_id = "rm_" + secrets.token_hex(6)
        room_config = RoomConfig(
            seat_ttl=self.settings.seat_ttl,
            reconnect_grace=self.settings.reconnect_grace,
            reset_timeout=self.settings.reset_timeout,
            pose_log_hz=self.settings.pose_log_hz,
            max_walk_speed=self.settings.max_walk_speed,
            max_turn_rate=self.settings.max_turn_rate,
            reset_heading_tolerance=self.settings.reset_heading_tolerance,
            empty_ttl=self.settings.empty_room_ttl,
            sync_hz=sync_hz,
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
        live = LiveRoom(room, owner=owner)
        self.rooms[room_id] = live
        # The seed goes into the log, so a study can replay the room's random targets.
        self._log(live, Log("room_created", None, {**config, "seed": seed}), now)
        # Stored before the 201 goes out: a list read right after it finds the room.
        await asyncio.wrap_future(self.store.put_room(room_id, config, "live", now))
        if self.cluster is not None:
            await self.cluster.place(room_id)
        return live

    def check_room_quota(self, owner: str | None) -> None:
        if len(self.rooms) >= self.settings.max_rooms:
            raise RoomError(f"the service already has {self.settings.max_rooms} live rooms")
        mine = sum(1 for live in self.rooms.values() if live.owner == owner)
        if owner is not None and mine >= self.settings.max_rooms_per_key:
            raise RoomError(
                f"this key already has {mine} live rooms (quota {self.settings.max_rooms_per_key})"
            )

    async def close_room(self, room_id: str) -> None:
        """Close a room; returns once the store says so (a list read next sees it)."""
        live = self.rooms.pop(room_id)
        for task in list(live.tasks):  # its queued decisions would go to nobody
            task.cancel()
        now = self.now()
        self.dispatch(live, live.room.close(now))
        self._release_unused_tables()
        await asyncio.wrap_future(self.store.set_room_state(room_id, "closed", now))
        if self.cluster is not None:
            await self.cluster.forget(room_id)

    # -- effects -------------------------------------------------------------------------

    def dispatch(self, live: LiveRoom, effects: list[Effect]) -> None:
        now = self.now()
        for eff in effects:
            match eff:
                case Send(to=to, message=message):
                    text = encode(message)
                    if isinstance(message, Error):
                        self._error_sent(message.code, to, live)
                    for pid in to:
                        conn = live.conns.get(pid)
                        if conn is None:
                            continue
                        if conn.push(text):
                            self.metrics.messages_out.inc()
                        else:
                            self._drop_slow(live, conn)
                case Log(kind="resume", data=data):
                    self._log(live, eff, now)
                    started = live.room.reset_started(data["reset_id"])
                    if started is not None:
                        self.metrics.reset_seconds.observe(now - started)
                case Log():
                    self._log(live, eff, now)
                case DecideReset():
                    self.metrics.resets.inc()
                    self._spawn(live, self._decide_reset(live, eff))
                case DecideSegment():
                    self._spawn(live, self._decide_segment(live, eff))
                case DecideTurn():
                    self._spawn(live, self._decide_turn(live, eff))
                case Close(player_id=pid, code=code):
                    conn = live.conns.pop(pid, None)
                    if conn is not None:
                        conn.close(code)

    def _spawn_free(self, coro: Any) -> None:
        """A task of no room's (kept referenced until done)."""
        task = asyncio.ensure_future(coro)
        self._free_tasks.add(task)
        task.add_done_callback(self._free_tasks.discard)

    def _spawn(self, live: LiveRoom, coro: Any) -> None:
        task = asyncio.ensure_future(coro)
        live.tasks.add(task)
        task.add_done_callback(live.tasks.discard)

    def _log(self, live: LiveRoom, eff: Log, now: float) -> None:
        if eff.kind in logs.LOGGED_KINDS:
            logs.event(live.room.room_id, eff.kind, eff.player_id, eff.data)
        data = eff.data
        if eff.kind in PLAYER_PAYLOADS:
            data = self._within_budget(live, eff, now)
        live.event_seq += 1
        try:
            self.store.append_events(
                [(live.room.room_id, live.event_seq, now, eff.kind, eff.player_id, data)]
            )
        except TypeError:  # not encodable (the protocol's limits should make this never)
            log.exception("room %s: event %s not logged", live.room.room_id, eff.kind)

    def _within_budget(self, live: LiveRoom, eff: Log, now: float) -> dict[str, Any]:
        """A game event or property change as the log keeps it: whole until the room's
        budget is spent, then its size alone (one client changing 16 KiB of properties at
        the event rate wrote a gigabyte an hour, for good)."""
        size = len(orjson.dumps(eff.data))
        if not live.log_budget_spent:
            if live.logged_bytes + size <= self.settings.max_room_log_mb * 2**20:
                live.logged_bytes += size
                return eff.data
            live.log_budget_spent = True  # and said so, once
            limit = {"max_room_log_mb": self.settings.max_room_log_mb}
            self._log(live, Log("log_budget_spent", None, limit), now)
        return {"bytes": size, "kept": False}

    def _drop_slow(self, live: LiveRoom, conn: Connection) -> None:
        self.metrics.dropped_slow.inc()
        live.conns.pop(conn.player_id, None)
        conn.close(CloseCode.POLICY)
        self.dispatch(live, live.room.disconnect(conn.player_id, self.now()))
        self._log(live, Log("slow_consumer", conn.player_id, {}), self.now())

    async def _in_lane(
        self,
        live: LiveRoom,
        kind: str,
        fn: Callable[..., Any],
        *args: Any,
        wanted: Callable[[], bool] = lambda: True,
    ) -> Any:
        """Run a controller call in a worker, after the room's earlier calls; timed. A call
        no longer ``wanted`` once its turn comes is skipped (returns None)."""
        async with live.lane:
            if not wanted():
                return None
            t0 = time.perf_counter()
            result = await self.decisions.run(fn, *args)
            self.metrics.decision_seconds.labels(kind).observe(time.perf_counter() - t0)
            return result

    async def _decide_reset(self, live: LiveRoom, eff: DecideReset) -> None:
        room = live.room
        users = tuple(UserSpec.of(u) for u in eff.users)
        call = asyncio.ensure_future(
            self._in_lane(live, "reset", workers.decide_reset, room.method, room.params, users)
        )
        try:
            decisions = await asyncio.wait_for(
                asyncio.shield(call), self.settings.decision_deadline
            )
        except TimeoutError:
            # Players are walking toward a wall: a safe heading now beats the best one late.
            self.metrics.fallback_resets.inc()
            log.warning("room %s: reset %d fell back", room.room_id, eff.reset_id)
            self.dispatch(live, room.fall_back(eff.reset_id, self.now()))
            decisions = await self._settle(room.room_id, call)
            if decisions is None:
                return
        except PoolClosedError:
            return  # shutting down
        except Exception:
            log.exception("room %s: reset decision failed", room.room_id)
            self.metrics.fallback_resets.inc()
            self.dispatch(live, room.fall_back(eff.reset_id, self.now()))
            return
        self.dispatch(live, room.apply_reset_decisions(eff.reset_id, decisions, self.now()))

    async def _decide_segment(self, live: LiveRoom, eff: DecideSegment) -> None:
        room = live.room
        decision = await self._decide_gains(
            live,
            "segment",
            (workers.decide_segment, room.method, room.params, UserSpec.of(eff.user)),
            lambda: room.wants_segment(eff.player_id, eff.segment),
        )
        if decision is not None:
            self.dispatch(
                live,
                room.apply_segment_decision(eff.player_id, eff.segment, decision, self.now()),
            )

    async def _decide_turn(self, live: LiveRoom, eff: DecideTurn) -> None:
        room = live.room
        call = (workers.decide_turn, room.method, room.params, UserSpec.of(eff.user))
        gain = await self._decide_gains(
            live,
            "turn",
            (*call, eff.virtual_turn),
            lambda: room.wants_turn(eff.player_id, eff.turn),
        )
        if gain is not None:
            self.dispatch(live, room.apply_turn_decision(eff.player_id, eff.turn, gain))

    async def _decide_gains(
        self, live: LiveRoom, kind: str, call: tuple[Any, ...], wanted: Callable[[], bool]
    ) -> Any:
        """A segment's or a turn's gains from a worker, or None: skipped when the room has
        too many waiting (a flood of segment starts or targets: the player keeps the gains
        they have), no longer wanted, or failed."""
        if live.segments_waiting >= MAX_SEGMENTS_WAITING:
            return None
        live.segments_waiting += 1
        try:
            lane = self._in_lane(live, kind, *call, wanted=wanted)
            return await self._settle(live.room.room_id, asyncio.ensure_future(lane))
        finally:
            live.segments_waiting -= 1

    @staticmethod
    async def _settle(room_id: str, call: asyncio.Future[Any]) -> Any:
        """The result of a controller call, or None (logged) if it failed or timed out:
        a room keeps its neutral gains rather than going down with a worker."""
        try:
            return await call
        except PoolClosedError:
            return None  # shutting down
        except Exception:
            log.exception("room %s: a controller call failed", room_id)
            return None

    def _error_sent(self, code: str, to: tuple[str, ...], live: LiveRoom | None) -> None:
        """Every error sent, from a room or from the shell: counted, and one log line."""
        self.metrics.errors_sent.inc()
        room = live.room.room_id if live is not None else None
        logs.event(room or "-", "error", ",".join(to), {"code": code})

    def send_error(
        self, conn: Connection, code: ErrorCode, message: str, live: LiveRoom | None = None
    ) -> None:
        """An ``error`` straight from the shell (not from a room), counted like the others;
        a player whose queue is full is dropped, as for any other message."""
        self._error_sent(code, (conn.player_id,), live)
        if not conn.push(encode(Error(code=code, message=message))) and live is not None:
            self._drop_slow(live, conn)


def _loaded(blob: bytes, space: PhysicalSpace, params: ControllerParams) -> SkeletonTable:
    """A table from its bytes, with the grid its rooms' per-pose checks read
    (:meth:`rdw_core.boundary.Clearance.prepare_one_pose_checks`) built here, in a
    thread, before anyone holds the table: not at a room's first pose, on the event loop."""
    table = SkeletonTable.from_bytes(blob, space, params)
    table.space.clearance(params.buffer).prepare_one_pose_checks()
    return table
