"""What runs in the worker processes: controller decisions and skeleton-table builds.

The controller is numpy-heavy Python; run on the event loop's process it would hold the
GIL that every socket needs. Each worker keeps the tables it has used, by key, loading
each once from the store's SQLite file, so a decision sends only poses and keys across.
"""

from __future__ import annotations

import os
import sqlite3
import time
from dataclasses import dataclass
from typing import Any

import orjson

from rdw_core.controller import Decision, UserState
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from server.room.methods import RoomMethod, make_room_method
from server.shell.table_cache import TableCache

# Per worker, the tables it has used, least recently used first: a table of a 10 m room at
# the default parameters is about 100 kB, one at the size budget 64 MB.
TABLE_BYTES_KEPT = 256 * 1024 * 1024

_db_path: str | None = None
_tables = TableCache(TABLE_BYTES_KEPT)
_methods: dict[tuple[str, ControllerParams], RoomMethod] = {}


@dataclass(frozen=True)
class UserSpec:
    """A :class:`~rdw_core.controller.UserState` with its table named by key."""

    user_id: str
    table_key: str
    x: float
    y: float
    heading: float
    speed: float
    remaining_distance: float

    @classmethod
    def of(cls, user: UserState) -> UserSpec:
        return cls(
            user.user_id,
            user.table.key,
            user.x,
            user.y,
            user.heading,
            user.speed,
            user.remaining_distance,
        )


def init_worker(db_path: str) -> None:
    global _db_path
    _db_path = db_path


def worker_pid() -> int:
    """A no-op that starts a worker (and tells which process answered)."""
    return os.getpid()


def decide_reset(method: str, params: ControllerParams, users: tuple[UserSpec, ...]) -> Any:
    room_method = _method(method, params)
    return room_method.on_common_reset([_user(u, params) for u in users])


def decide_segment(method: str, params: ControllerParams, user: UserSpec) -> Decision:
    return _method(method, params).on_segment_start(_user(user, params))


def decide_turn(
    method: str, params: ControllerParams, user: UserSpec, virtual_turn: float
) -> float:
    return _method(method, params).on_turn_start(_user(user, params), virtual_turn)


def build_table(layout: dict[str, Any], params: ControllerParams) -> tuple[bytes, float]:
    """Build a space's table; returns its bytes and the seconds the build took."""
    space = PhysicalSpace.from_dict(layout, buffer=params.buffer)
    t0 = time.perf_counter()
    table = SkeletonTable.build(space, params)
    return table.to_bytes(), time.perf_counter() - t0


def _method(name: str, params: ControllerParams) -> RoomMethod:
    found = _methods.get((name, params))
    if found is None:
        found = _methods[(name, params)] = make_room_method(name, params)
    return found


def _user(spec: UserSpec, params: ControllerParams) -> UserState:
    return UserState(
        user_id=spec.user_id,
        table=_table(spec.table_key, params),
        x=spec.x,
        y=spec.y,
        heading=spec.heading,
        speed=spec.speed,
        remaining_distance=spec.remaining_distance,
    )


def _table(key: str, params: ControllerParams) -> SkeletonTable:
    table = _tables.get(key)
    if table is not None:
        return table
    layout, blob = _stored(key)
    space = PhysicalSpace.from_dict(layout, buffer=params.buffer)
    table = SkeletonTable.from_bytes(blob, space, params)
    _tables.put(table)
    return table


def _stored(key: str) -> tuple[dict[str, Any], bytes]:
    if _db_path is None:
        raise RuntimeError("the worker was started without a store")
    conn = sqlite3.connect(f"file:{_db_path}?mode=ro", uri=True, timeout=10.0)
    try:
        row = conn.execute(
            "SELECT layout, blob FROM tables WHERE key = ? "
            "UNION ALL SELECT layout, table_blob FROM spaces WHERE table_key = ? LIMIT 1",
            (key, key),
        ).fetchone()
    finally:
        conn.close()
    if row is None:
        raise LookupError(f"no stored skeleton table {key}")
    return orjson.loads(row[0]), bytes(row[1])
