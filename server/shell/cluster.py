"""This process's place in a cluster of ``fairwalk serve`` processes, kept in Redis.

As Colyseus keeps its presence in Redis: every process writes its own entry (its URLs and
load) under a key that expires, and renews it each heartbeat, so a process that dies
(even by kill -9) drops out of the directory within ``ttl`` seconds. Where each room
lives is a Redis hash, room -> process; a room whose process has no live entry is
interrupted. Any process can answer for the whole cluster from these keys.

Spaces are shared the same way: a process that stores a space also writes it (layout and
table) to Redis, and a process asked for a space it does not have reads it from there and
keeps a copy in its own store, so a table built once is used everywhere.

Event logs stay in the SQLite store of the process that held the room; the ``logs`` hash
says which process that is, for every room ever placed, so any process can send a request
for a closed room's log there.

A process gone for good (killed, its machine lost) cannot clear its own placements, and a
process started again usually takes a new node id. So once a placement's process has had no
entry for ``forget_after`` seconds, any live process's heartbeat moves it, atomically, from
``rooms`` to an ``interrupted:<room>`` key, which goes on answering for it for
``interrupted_ttl`` seconds: ``rooms`` keeps only rooms that may be open. A process back
under its old id, or on its old data dir, drops those of its own rooms at its first beat.

Keys (prefix ``fairwalk:``): ``node:<id>`` a JSON entry with a TTL; ``rooms`` a hash of
room id -> node id (rooms open now, or whose process died moments ago);
``interrupted:<room>`` the node id a room's process died holding it, with a TTL; ``logs``
a hash of room id -> node id (every room whose log a process keeps); ``space:<id>`` a
stored space as JSON (its table in base64).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

log = logging.getLogger("fairwalk.cluster")

PREFIX = "fairwalk:"
ROOMS = PREFIX + "rooms"
INTERRUPTED = PREFIX + "interrupted:"  # + room id

# Moves a dead process's placements out of the room hash: only while its entry is still
# absent, and only those still placed on it, in one step (no beat of its own between).
_SETTLE = """
if redis.call('EXISTS', ARGV[1]) == 1 then return 0 end
local moved = 0
for i = 5, #ARGV do
  if redis.call('HGET', KEYS[1], ARGV[i]) == ARGV[2] then
    redis.call('SET', ARGV[4] .. ARGV[i], ARGV[2], 'PX', ARGV[3])
    redis.call('HDEL', KEYS[1], ARGV[i])
    moved = moved + 1
  end
end
return moved
"""
LOGS = PREFIX + "logs"


@dataclass(frozen=True)
class Node:
    """One process's directory entry."""

    node_id: str
    http_url: str
    ws_url: str
    rooms: int
    players: int

    @property
    def load(self) -> tuple[int, int]:
        """What placement compares: players first, then rooms."""
        return self.players, self.rooms


class Cluster:
    """Membership of the cluster at ``url`` (``redis://host:port/db``) as ``node_id``.

    ``local`` returns this process's room ids and its player count; each heartbeat
    writes the entry and squares the room hash with them, so a placement lost while Redis
    was away comes back, and a room closed meanwhile goes.
    """

    def __init__(
        self,
        url: str,
        node_id: str,
        http_url: str,
        ws_url: str,
        local: Callable[[], tuple[list[str], int]],
        *,
        spaces: Callable[[], list[dict[str, Any]]] | None = None,
        logs: Callable[[], list[str]] | None = None,
        heartbeat: float = 1.0,
        ttl: float = 3.0,
        forget_after: float = 30.0,
        interrupted_ttl: float = 7 * 86400.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        import redis
        import redis.asyncio

        # Short timeouts: a Redis that does not answer must not hold a request (or a
        # heartbeat) for long; the callers fall back to this process alone.
        options: dict[str, Any] = {
            "decode_responses": True, "socket_timeout": 1.0, "socket_connect_timeout": 1.0,
        }  # fmt: skip
        self.redis = redis.asyncio.from_url(url, **options)
        # The heartbeat has its own thread and connection: a busy or stalled event loop
        # (a worker pool starting on a loaded machine) must not let the entry expire.
        self._beat_redis = redis.Redis.from_url(url, **options)
        self.node_id = node_id
        self.http_url = http_url
        self.ws_url = ws_url
        self.local = local
        self.spaces = spaces
        self.logs = logs
        self.heartbeat = heartbeat
        self.ttl = ttl
        self.forget_after = forget_after
        self.interrupted_ttl = interrupted_ttl
        self._clock = clock
        self._dead_since: dict[str, float] = {}  # node id -> when first seen without entry
        self._stopping = threading.Event()
        self._beating: threading.Thread | None = None
        self._republish = False

    async def start(self) -> None:
        """Join: the first entry is written before the service takes requests."""
        await asyncio.to_thread(self._beat)
        self._beating = threading.Thread(
            target=self._beat_loop, name="fairwalk-heartbeat", daemon=True
        )
        self._beating.start()

    async def stop(self) -> None:
        """Leave: this process's entry goes at once (its rooms read as interrupted)."""
        self._stopping.set()
        if self._beating is not None:
            await asyncio.to_thread(self._beating.join, 5.0)
        with contextlib.suppress(Exception):
            await self.redis.delete(self._key(self.node_id))
        await self.redis.aclose()
        self._beat_redis.close()

    def entry(self) -> Node:
        rooms, players = self._local()
        return Node(self.node_id, self.http_url, self.ws_url, len(rooms), players)

    def _local(self) -> tuple[list[str], int]:
        """``local()``, read from the heartbeat's thread too: a room made or closed while
        it is read makes the read start again."""
        while True:
            try:
                return self.local()
            except RuntimeError:  # dictionary changed size during iteration
                continue

    def _beat(self) -> None:
        r = self._beat_redis
        value = json.dumps(asdict(self.entry()))
        before = r.set(self._key(self.node_id), value, px=int(self.ttl * 1000), get=True)
        if before is None:
            # No entry of ours: we just joined, or Redis lost its keys (a restart without
            # persistence). Publish our spaces again so other processes can still seat,
            # and where our rooms' logs are, so they can still be exported; until that has
            # gone through, every beat tries again.
            self._republish = True
        held: set[str] = set()
        own_interrupted: list[str] = []
        if self._republish:
            for row in self.spaces() if self.spaces is not None else []:
                self._share(r, row)
            logged = self.logs() if self.logs is not None else []
            for i in range(0, len(logged), 1000):  # a long history in bounded commands
                r.hset(LOGS, items=[x for k in logged[i : i + 1000] for x in (k, self.node_id)])
            # A room whose log this process keeps was held here, in this life or (on the
            # same data dir, under another node id) an earlier one: a placement of it that
            # is not open here now is stale, and would read as interrupted for good.
            held = set(logged)
            # Interrupted rooms of this id (a process back under its old one) or of this
            # store (back on its data dir) are ours to answer for again.
            for key in r.scan_iter(match=INTERRUPTED + "*", count=1000):
                room = key.removeprefix(INTERRUPTED)
                if room in held or r.get(key) == self.node_id:
                    own_interrupted.append(key)
        placed: dict[str, str] = r.hgetall(ROOMS)  # type: ignore[assignment]
        # This process's rooms read after the hash: a room made meanwhile is in neither
        # (or both), never taken for one that closed.
        rooms = set(self._local()[0])
        gone = [k for k, n in placed.items() if k not in rooms and (n == self.node_id or k in held)]
        missing = [k for k in rooms if placed.get(k) != self.node_id]
        if gone:
            r.hdel(ROOMS, *gone)
        if own_interrupted:
            r.delete(*own_interrupted)
        if missing:
            items = [x for k in missing for x in (k, self.node_id)]
            r.hset(ROOMS, items=items)
            r.hset(LOGS, items=items)
            # Back after a stall longer than forget_after: no longer interrupted.
            r.delete(*(INTERRUPTED + k for k in missing))
        dropped = set(gone)
        self._settle_dead(r, {k: n for k, n in placed.items() if k not in dropped})
        self._republish = False  # all of it went through: a beat that failed midway retries

    def _settle_dead(self, r: Any, placed: dict[str, str]) -> None:
        """Move the placements of processes gone ``forget_after`` seconds to INTERRUPTED."""
        owners = sorted({n for n in placed.values() if n != self.node_id})
        pipe = r.pipeline(transaction=False)
        for n in owners:  # EXISTS of several keys only counts them: one each
            pipe.exists(self._key(n))
        alive = [bool(v) for v in pipe.execute()] if owners else []
        now = self._clock()
        dead = [n for n, up in zip(owners, alive, strict=True) if not up]
        self._dead_since = {n: self._dead_since.get(n, now) for n in dead}
        ttl_ms = str(int(self.interrupted_ttl * 1000))
        for n in dead:
            if now - self._dead_since[n] < self.forget_after:
                continue
            rooms = [k for k, owner in placed.items() if owner == n]
            r.eval(_SETTLE, 1, ROOMS, self._key(n), n, ttl_ms, INTERRUPTED, *rooms)

    def _beat_loop(self) -> None:
        while not self._stopping.wait(self.heartbeat):
            try:
                self._beat()
            except Exception as exc:  # Redis away for a moment: try again next beat
                log.warning("cluster heartbeat failed: %s", exc)

    @staticmethod
    def _key(node_id: str) -> str:
        return f"{PREFIX}node:{node_id}"

    # -- the directory -------------------------------------------------------------------

    async def nodes(self) -> list[Node]:
        """The live processes, by node id."""
        keys = sorted([k async for k in self.redis.scan_iter(match=self._key("*"))])
        values = await self.redis.mget(keys) if keys else []
        return [Node(**json.loads(v)) for v in values if v is not None]

    async def least_loaded(self) -> Node:
        """Where a new room goes: the live process with the fewest players, then rooms
        (this one when tied, so a lone process needs no hop; this one too when Redis
        cannot be asked)."""
        me = self.entry()
        try:
            live = await self.nodes()
            placed = await self.redis.hgetall(ROOMS)
        except Exception as exc:
            log.warning("cluster: placing here, Redis did not answer: %s", exc)
            return me
        # Rooms counted from the room hash, which each process writes as it makes a room:
        # the entries' counts are up to a heartbeat old, and a burst of new rooms would
        # all go to the process that looked empty a second ago.
        counts = Counter(placed.values())
        others = [replace(n, rooms=counts[n.node_id]) for n in live if n.node_id != self.node_id]
        return min([me, *others], key=lambda n: n.load)

    async def place(self, room_id: str) -> None:
        """Record a new room (and its log) here at once (else the next heartbeat does)."""
        try:
            async with self.redis.pipeline(transaction=False) as pipe:
                pipe.hset(ROOMS, room_id, self.node_id)
                pipe.hset(LOGS, room_id, self.node_id)
                await pipe.execute()
        except Exception as exc:
            log.warning("cluster: room %s not placed yet: %s", room_id, exc)

    async def forget(self, room_id: str) -> None:
        """Drop a closed room at once (else the next heartbeat does); where its log is
        stays recorded (written again here, in case its placement never was)."""
        try:
            async with self.redis.pipeline(transaction=False) as pipe:
                pipe.hdel(ROOMS, room_id)
                pipe.delete(INTERRUPTED + room_id)  # closed while this process was stalled
                pipe.hset(LOGS, room_id, self.node_id)
                await pipe.execute()
        except Exception as exc:
            log.warning("cluster: room %s not forgotten yet: %s", room_id, exc)

    async def forget_logs(self, room_ids: list[str]) -> None:
        """Drop the record of where these rooms' logs are (deleted by retention), and of
        their interruption."""
        for i in range(0, len(room_ids), 1000):  # bounded commands
            await self.redis.hdel(LOGS, *room_ids[i : i + 1000])
            await self.redis.delete(*(INTERRUPTED + k for k in room_ids[i : i + 1000]))

    async def owner(self, room_id: str, *, of_log: bool = False) -> tuple[str | None, Node | None]:
        """The id of the process a room was placed on, and its entry if it is alive; with
        ``of_log``, of the process that keeps its log (the room may be closed)."""
        node_id = await self.redis.hget(ROOMS, room_id)
        if node_id is None:
            node_id = await self.redis.get(INTERRUPTED + room_id)
        if of_log:  # the log's record, else (placed before logs were recorded) the room's
            node_id = await self.redis.hget(LOGS, room_id) or node_id
        if node_id is None:
            return None, None
        value = await self.redis.get(self._key(str(node_id)))
        return str(node_id), Node(**json.loads(value)) if value is not None else None

    async def rooms(self) -> list[dict[str, Any]]:
        """Every placed room, and every room whose process died holding it: its process and
        whether that process is alive."""
        # The room hash first: a room moved meanwhile is then in one listing or both.
        placed = await self.redis.hgetall(ROOMS)
        keys = [k async for k in self.redis.scan_iter(match=INTERRUPTED + "*", count=1000)]
        values = await self.redis.mget(keys) if keys else []
        gone = {k.removeprefix(INTERRUPTED): v for k, v in zip(keys, values, strict=True) if v}
        placed = {**gone, **placed}
        live = {n.node_id for n in await self.nodes()}
        return [
            {"room_id": r, "node_id": n, "state": "live" if n in live else "interrupted"}
            for r, n in sorted(placed.items())
        ]

    # -- spaces --------------------------------------------------------------------------

    async def share_space(self, row: dict[str, Any]) -> None:
        """Publish a stored space (a :meth:`Store.space` row) for the other processes."""
        try:
            await self.redis.set(f"{PREFIX}space:{row['id']}", _space_json(row))
        except Exception as exc:
            log.warning("cluster: space %s not shared: %s", row["id"], exc)

    @staticmethod
    def _share(r: Any, row: dict[str, Any]) -> None:
        r.set(f"{PREFIX}space:{row['id']}", _space_json(row))

    async def shared_space(self, space_id: str) -> dict[str, Any] | None:
        """A space another process stored, as a :meth:`Store.space` row, or None."""
        value = await self.redis.get(f"{PREFIX}space:{space_id}")
        if value is None:
            return None
        row: dict[str, Any] = json.loads(value)
        row["table"] = base64.b64decode(row["table"])
        return row

    async def unshare_space(self, space_id: str) -> None:
        """Withdraw a deleted space (copies other processes hold stay theirs)."""
        try:
            await self.redis.delete(f"{PREFIX}space:{space_id}")
        except Exception as exc:
            log.warning("cluster: space %s not withdrawn: %s", space_id, exc)


def _space_json(row: dict[str, Any]) -> str:
    return json.dumps({**row, "table": base64.b64encode(row["table"]).decode()})
