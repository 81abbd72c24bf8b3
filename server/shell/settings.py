"""Service settings: defaults, then ``FAIRWALK_*`` environment variables, then CLI flags.

pydantic-settings reads and checks them: a bad value stops the service with a message
naming the variable. Lists (``FAIRWALK_API_KEYS``, ``FAIRWALK_CORS_ORIGINS``) are comma
separated. :func:`settings_table` renders the README's table of them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

Words = Annotated[tuple[str, ...], NoDecode]
PREFIX = "FAIRWALK_"


def _f(default: Any, doc: str, **bounds: Any) -> Any:
    return Field(default, description=doc, **bounds)


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix=PREFIX, frozen=True, extra="ignore")

    host: str = _f("127.0.0.1", "bind address")
    port: int = _f(8000, "port", ge=0, le=65535)
    data_dir: Path = _f(Path("data"), "where SQLite and the signing secret live")
    api_keys: Words = _f((), "`role:key` entries, roles `server` and `read`; none: open")
    insecure: bool = _f(False, "serve a non-loopback address with no keys")
    cors_origins: Words = _f((), "browser origins allowed besides the service's own pages")
    public_url: str | None = _f(None, "base of `ws_url` in seat replies (else the request's)")
    redis_url: str | None = _f(None, "Redis of a cluster of processes; none: this one alone")
    node_id: str | None = _f(None, "this process's name in the cluster (default: random)")
    max_rooms: int = _f(256, "live rooms at most", ge=1)
    max_rooms_per_key: int = _f(64, "live rooms per API key at most", ge=1)
    max_spectators: int = _f(8, "spectators per room at most", ge=0)
    max_spaces: int = _f(10_000, "stored spaces at most", ge=1)
    max_body: int = _f(2 * 1024 * 1024, "request body limit, bytes", ge=1024)
    seat_ttl: float = _f(15.0, "seconds a seat token stays valid", gt=0)
    hello_timeout: float = _f(5.0, "seconds for a socket's hello", gt=0)
    reconnect_grace: float = _f(30.0, "seconds a dropped player's seat is kept", ge=0)
    reset_timeout: float = _f(20.0, "seconds before an unfinished reset resumes anyway", gt=0)
    empty_room_ttl: float = _f(60.0, "seconds an empty room lives", gt=0)
    pose_log_hz: float = _f(5.0, "poses a second per player in the event log", gt=0)
    max_walk_speed: float = _f(3.0, "m/s beyond which a pose is implausible", gt=0)
    max_turn_rate: float = _f(4 * math.pi, "rad/s beyond which a pose is implausible", gt=0)
    reset_heading_tolerance: float = _f(
        math.radians(20.0), "rad a `reset_done` pose may be off the reset heading", gt=0
    )
    max_frame: int = _f(16 * 1024, "WebSocket frame limit, bytes", ge=256)
    max_messages_per_second: float = _f(240.0, "messages a second per player", gt=0)
    outgoing_queue: int = _f(256, "frames queued per player before it counts as slow", ge=8)
    ping_interval: float = _f(5.0, "seconds between WebSocket pings", gt=0)
    ping_timeout: float = _f(10.0, "seconds of silence before a peer is dropped", gt=0)
    tick_interval: float = _f(0.1, "seconds between room clock ticks", gt=0)
    world_tick: float = _f(0.1, "longest sleep of the world loop (it wakes when due)", gt=0)
    decision_workers: int = _f(2, "controller worker processes", ge=1)
    decision_deadline: float = _f(0.15, "seconds before a reset falls back", gt=0)
    decision_timeout: float = _f(10.0, "seconds before a decision is stopped", gt=0)
    build_workers: int = _f(1, "table build worker processes", ge=1)
    build_timeout: float = _f(900.0, "seconds before a table build is stopped", gt=0)
    max_pending_builds: int = _f(4, "table builds running or waiting at most", ge=1)
    max_build_cost: float = _f(
        2e9, "a layout's table build budget (cost units, about 1e-8 s of one core each)", gt=0
    )
    max_preview_cost: float = _f(5e7, "budget of a skeleton preview in validate", gt=0)
    max_table_mb: float = _f(64.0, "a layout's table size budget, MB (cells x headings)", gt=0)
    table_cache_mb: int = _f(256, "skeleton tables kept in memory, MB", ge=1)
    log_level: Literal["debug", "info", "warning", "error"] = _f("info", "service log level")
    log_format: Literal["text", "json"] = _f("text", "service log lines")
    commit_interval: float = _f(0.05, "seconds the event log gathers before a commit", gt=0)
    max_room_log_mb: float = _f(
        64.0, "MB of game events and property changes a room's log keeps in full", gt=0
    )
    log_retention_days: float = _f(
        0.0, "days a closed room's record and log are kept; 0: kept for good", ge=0
    )

    @field_validator("api_keys", "cors_origins", mode="before")
    @classmethod
    def _comma_separated(cls, value: Any) -> Any:
        if isinstance(value, str):
            return tuple(part.strip() for part in value.split(",") if part.strip())
        return value

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Settings from ``env`` (the process environment when None), then ``overrides``
        (CLI flags; None means not given)."""
        given = {k: v for k, v in overrides.items() if v is not None}
        source = os.environ if env is None else env
        # An empty variable means unset (compose passes ${X:-} through as ""), not "".
        values: dict[str, Any] = {
            name: source[PREFIX + name.upper()]
            for name in cls.model_fields
            if source.get(PREFIX + name.upper(), "") != ""
        }
        # model_validate: exactly these values, no second look at os.environ.
        return cls.model_validate({**values, **given})


def settings_table() -> str:
    """The README's table: every setting, its variable, default and meaning."""
    rows = ["| variable | default | what |", "|---|---|---|"]
    for name, field in Settings.model_fields.items():
        default = field.default
        if default in ((), None):
            shown = "none"
        elif isinstance(default, float) and not default.is_integer():
            shown = f"`{default:.4g}`"
        else:
            shown = f"`{default}`"
        rows.append(f"| `{PREFIX}{name.upper()}` | {shown} | {field.description} |")
    return "\n".join(rows)
