"""SQLite store (WAL): spaces with their skeleton tables, rooms, and each room's event log.

All writes go through one writer thread that owns the write connection and commits queued
work in groups, so the event loop never waits on the disk. A group closes
``commit_interval`` after its first item: under any load the log is committed at least
that often (and no more often), which bounds what a crash can lose. Reads open their own
connection in the calling thread (WAL lets them run beside the writer).
"""

from __future__ import annotations

import contextlib
import os
import queue
import secrets
import sqlite3
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import orjson

SCHEMA = """
CREATE TABLE IF NOT EXISTS spaces (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    layout TEXT NOT NULL,
    table_blob BLOB NOT NULL,
    table_key TEXT NOT NULL,
    info TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS tables (
    key TEXT PRIMARY KEY,
    layout TEXT NOT NULL,
    blob BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS rooms (
    id TEXT PRIMARY KEY,
    config TEXT NOT NULL,
    state TEXT NOT NULL,
    created REAL NOT NULL,
    ended REAL
);
CREATE TABLE IF NOT EXISTS events (
    room_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    t REAL NOT NULL,
    kind TEXT NOT NULL,
    player_id TEXT,
    data TEXT NOT NULL,
    PRIMARY KEY (room_id, seq)
);
"""

_STOP = object()


class SpacesFullError(Exception):
    """The store already holds as many spaces as it may (``put_space(at_most=...)``)."""

    def __init__(self, stored: int) -> None:
        super().__init__(f"{stored} spaces stored")
        self.stored = stored


class Store:
    def __init__(self, path: Path, *, commit_interval: float = 0.05) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._commit_interval = commit_interval
        self._queue: queue.Queue[Any] = queue.Queue()
        self._events: deque[tuple[str, int, float, str, str | None, str]] = deque()
        self._events_queued = False
        conn = self._connect()
        conn.executescript(SCHEMA)
        conn.commit()
        conn.close()
        self._thread = threading.Thread(target=self._run, name="fairwalk-store", daemon=True)
        self._thread.start()

    def _connect(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.path, timeout=10.0, check_same_thread=False)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        return conn

    # -- the writer thread ---------------------------------------------------------------

    def _run(self) -> None:
        conn = self._connect()
        stop = False
        while not stop:
            batch = [self._queue.get()]
            # Group commit by time: gather for ``commit_interval`` after the first item, then
            # commit, whatever the load (a few commits a second, each bounded in age). A stop
            # is the last item ever queued: commit at once rather than wait out the interval.
            closes = time.monotonic() + self._commit_interval
            while batch[-1] is not _STOP and (left := closes - time.monotonic()) > 0:
                try:
                    batch.append(self._queue.get(timeout=left))
                except queue.Empty:
                    break
            futures: list[tuple[Future[Any], Any]] = []
            with conn:
                for work in batch:
                    if work is _STOP:
                        stop = True
                        continue
                    fn, fut = work
                    try:
                        result = fn(conn)
                        if fut is not None:
                            futures.append((fut, result))
                    except Exception as exc:  # the caller sees it; the writer goes on
                        if fut is not None:
                            fut.set_exception(exc)
            for fut, result in futures:
                fut.set_result(result)
        conn.close()

    def submit(self, fn: Callable[[sqlite3.Connection], Any]) -> Future[Any]:
        fut: Future[Any] = Future()
        self._queue.put((fn, fut))
        return fut

    def flush(self) -> None:
        """Block until everything queued so far is committed."""
        self.submit(lambda conn: None).result(timeout=30)

    def close(self) -> None:
        """Commit everything queued so far (the stop comes after it) and end the writer."""
        self._queue.put(_STOP)
        self._thread.join(timeout=30)

    # -- writes --------------------------------------------------------------------------

    def append_events(
        self, rows: list[tuple[str, int, float, str, str | None, dict[str, Any]]]
    ) -> None:
        # Encoded now, so a caller's later change to ``data`` cannot reach the log. The rows
        # wait in a deque that one queued write drains: a pose log costs an append, not a
        # hand-off to the writer thread each (its lock and wake-up were a tenth of a busy
        # server's time). All or none: a row that will not encode leaves none of its call's.
        encoded = [(r, s, t, k, p, orjson.dumps(d).decode()) for r, s, t, k, p, d in rows]
        self._events.extend(encoded)
        if not self._events_queued:
            self._events_queued = True
            self._queue.put((self._write_events, None))

    def _write_events(self, conn: sqlite3.Connection) -> None:
        # Cleared before draining: a row appended after the last pop queues its own write.
        self._events_queued = False
        rows = []
        with contextlib.suppress(IndexError):
            while True:
                rows.append(self._events.popleft())
        conn.executemany("INSERT OR REPLACE INTO events VALUES (?, ?, ?, ?, ?, ?)", rows)

    def put_space(
        self,
        space_id: str,
        name: str,
        layout: dict[str, Any],
        table: bytes,
        key: str,
        info: dict[str, Any],
        created: float,
        *,
        if_absent: bool = False,
        at_most: int | None = None,
    ) -> Future[Any]:
        """Store a space; ``if_absent`` keeps one already there (a copy from the cluster
        that two requests fetched at once). With ``at_most``, a space that would make more
        than that many is refused with :class:`SpacesFullError`: counted in the writer,
        where no other upload can come between the count and the row."""
        verb = "INSERT OR IGNORE" if if_absent else "INSERT"
        row = (
            space_id,
            name,
            orjson.dumps(layout).decode(),
            table,
            key,
            orjson.dumps(info).decode(),
            created,
        )

        def insert(conn: sqlite3.Connection) -> Any:
            if at_most is not None:
                stored = int(conn.execute("SELECT COUNT(*) FROM spaces").fetchone()[0])
                if stored >= at_most:
                    raise SpacesFullError(stored)
            return conn.execute(f"{verb} INTO spaces VALUES (?, ?, ?, ?, ?, ?, ?)", row)

        return self.submit(insert)

    def put_table(self, key: str, layout: dict[str, Any], table: bytes) -> Future[Any]:
        """A table built for parameters other than the space's stored one, for the workers."""
        row = (key, orjson.dumps(layout).decode(), table)
        return self.submit(
            lambda conn: conn.execute("INSERT OR REPLACE INTO tables VALUES (?, ?, ?)", row)
        )

    def replace_space_table(self, space_id: str, table: bytes) -> Future[Any]:
        """A space's table rebuilt in the current format (same key)."""
        return self.submit(
            lambda conn: conn.execute(
                "UPDATE spaces SET table_blob = ? WHERE id = ?", (table, space_id)
            )
        )

    def delete_all_extra_tables(self) -> Future[Any]:
        """Every table :meth:`put_table` stored: at a start no room uses any of them."""
        return self.submit(lambda conn: conn.execute("DELETE FROM tables"))

    def delete_tables(self, keys: list[str]) -> Future[Any]:
        """Drop tables :meth:`put_table` stored (a space's own stays with its space)."""
        rows = [(k,) for k in keys]
        return self.submit(lambda conn: conn.executemany("DELETE FROM tables WHERE key = ?", rows))

    def delete_space(self, space_id: str) -> Future[Any]:
        return self.submit(
            lambda conn: conn.execute("DELETE FROM spaces WHERE id = ?", (space_id,))
        )

    def put_room(
        self, room_id: str, config: dict[str, Any], state: str, created: float
    ) -> Future[Any]:
        row = (room_id, orjson.dumps(config).decode(), state, created)
        return self.submit(
            lambda conn: conn.execute(
                "INSERT OR REPLACE INTO rooms (id, config, state, created) VALUES (?, ?, ?, ?)", row
            )
        )

    def set_room_state(self, room_id: str, state: str, ended: float | None) -> Future[Any]:
        return self.submit(
            lambda conn: conn.execute(
                "UPDATE rooms SET state = ?, ended = ? WHERE id = ?", (state, ended, room_id)
            )
        )

    def delete_ended_before(self, cutoff: float) -> Future[list[str]]:
        """Delete the record and the log of every room that ended before ``cutoff``;
        the future gives their ids."""

        def delete(conn: sqlite3.Connection) -> list[str]:
            ids = [
                (r[0],)
                for r in conn.execute(
                    "SELECT id FROM rooms WHERE state != 'live' AND ended < ?", (cutoff,)
                )
            ]
            conn.executemany("DELETE FROM events WHERE room_id = ?", ids)
            conn.executemany("DELETE FROM rooms WHERE id = ?", ids)
            return [i for (i,) in ids]

        return self.submit(delete)

    def mark_interrupted(self, ended: float) -> int:
        """Rooms left 'live' by a previous run did not end cleanly: say so."""
        cur = self.submit(
            lambda conn: conn.execute(
                "UPDATE rooms SET state = 'interrupted', ended = ? WHERE state = 'live'", (ended,)
            )
        )
        return int(cur.result(timeout=30).rowcount)

    # -- reads (any thread) --------------------------------------------------------------

    def _read(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.path, timeout=10.0)
        conn.row_factory = sqlite3.Row
        return conn

    def spaces(self) -> list[dict[str, Any]]:
        with self._read() as conn:
            rows = conn.execute(
                "SELECT id, name, info, created FROM spaces ORDER BY created"
            ).fetchall()
        return [
            {"id": r["id"], "name": r["name"], **orjson.loads(r["info"]), "created": r["created"]}
            for r in rows
        ]

    def space_count(self) -> int:
        with self._read() as conn:
            return int(conn.execute("SELECT COUNT(*) FROM spaces").fetchone()[0])

    def space(self, space_id: str) -> dict[str, Any] | None:
        with self._read() as conn:
            r = conn.execute("SELECT * FROM spaces WHERE id = ?", (space_id,)).fetchone()
        if r is None:
            return None
        return {
            "id": r["id"],
            "name": r["name"],
            "layout": orjson.loads(r["layout"]),
            "table": bytes(r["table_blob"]),
            "table_key": r["table_key"],
            "info": orjson.loads(r["info"]),
            "created": r["created"],
        }

    def rooms(
        self,
        state: str | None = None,
        limit: int = -1,
        offset: int = 0,
        *,
        newest_first: bool = False,
    ) -> list[dict[str, Any]]:
        """Rooms oldest (or newest) first, ``limit`` of them (-1: all) from ``offset``."""
        where = "WHERE state = ?" if state is not None else ""
        order = "created DESC, id DESC" if newest_first else "created, id"
        args = ((state,) if state is not None else ()) + (limit, offset)
        with self._read() as conn:
            rows = conn.execute(
                f"SELECT * FROM rooms {where} ORDER BY {order} LIMIT ? OFFSET ?", args
            ).fetchall()
        return [_room_row(r) for r in rows]

    def room_ids(self) -> list[str]:
        """Every room this store has a record (and a log) of."""
        with self._read() as conn:
            return [r["id"] for r in conn.execute("SELECT id FROM rooms ORDER BY created, id")]

    def room(self, room_id: str) -> dict[str, Any] | None:
        with self._read() as conn:
            r = conn.execute("SELECT * FROM rooms WHERE id = ?", (room_id,)).fetchone()
        return None if r is None else _room_row(r)

    def events(self, room_id: str) -> Iterator[dict[str, Any]]:
        conn = self._read()
        try:
            for r in conn.execute(
                "SELECT seq, t, kind, player_id, data FROM events WHERE room_id = ? ORDER BY seq",
                (room_id,),
            ):
                yield _event(r)
        finally:
            conn.close()

    def events_after(self, room_id: str, seq: int, limit: int) -> list[dict[str, Any]]:
        """Up to ``limit`` of a room's events after ``seq``, in order: a page of an export
        too long to hold at once (each page its own query, so any thread may read it)."""
        with self._read() as conn:
            rows = conn.execute(
                "SELECT seq, t, kind, player_id, data FROM events WHERE room_id = ? AND seq > ? "
                "ORDER BY seq LIMIT ?",
                (room_id, seq, limit),
            ).fetchall()
        return [_event(r) for r in rows]


def _event(r: sqlite3.Row) -> dict[str, Any]:
    return {
        "seq": r["seq"],
        "t": r["t"],
        "kind": r["kind"],
        "player_id": r["player_id"],
        "data": orjson.loads(r["data"]),
    }


def _room_row(r: sqlite3.Row) -> dict[str, Any]:
    return {
        "id": r["id"],
        **orjson.loads(r["config"]),
        "state": r["state"],
        "created": r["created"],
        "ended": r["ended"],
    }


def load_or_create_secret(data_dir: Path) -> bytes:
    """The signing secret kept in ``data_dir/secret.key``, generated on first start."""
    path = data_dir / "secret.key"
    if path.exists():
        secret = path.read_bytes()
        if len(secret) >= 32:
            return secret
    data_dir.mkdir(parents=True, exist_ok=True)
    secret = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(secret)
    return secret
