"""Service settings: defaults, then ``FAIRWALK_*`` environment variables, then CLI flags."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any


@dataclass(frozen=True, kw_only=True)
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    data_dir: Path = Path("data")
    # Access: "role:key" entries (roles: server, read). None configured: the service is
    # open, which `serve` allows on loopback only unless told `insecure`.
    api_keys: tuple[str, ...] = ()
    insecure: bool = False
    # Browser origins allowed to open WebSockets and call the API (besides the page's own).
    cors_origins: tuple[str, ...] = ()
    public_url: str | None = None  # base for ws_url in seat replies; derived from the request
    # Quotas.
    max_rooms: int = 256
    max_rooms_per_key: int = 64
    max_spectators: int = 8
    max_body: int = 2 * 1024 * 1024
    # Room life cycle (seconds).
    seat_ttl: float = 15.0
    hello_timeout: float = 5.0
    reconnect_grace: float = 30.0
    reset_timeout: float = 20.0
    empty_room_ttl: float = 60.0
    pose_log_hz: float = 5.0
    # Plausibility of poses: a person walks, runs a little, and turns.
    max_walk_speed: float = 3.0
    max_turn_rate: float = 4 * math.pi
    reset_heading_tolerance: float = math.radians(20.0)
    # WebSocket limits.
    max_frame: int = 16 * 1024
    max_messages_per_second: float = 240.0
    outgoing_queue: int = 256
    ping_interval: float = 5.0
    ping_timeout: float = 10.0
    tick_interval: float = 0.1
    world_tick: float = 0.1  # the longest the world loop sleeps (it wakes when one is due)
    # Worker processes: decisions under a deadline, table builds under a cost budget.
    decision_workers: int = 2
    decision_deadline: float = 0.15
    decision_timeout: float = 10.0
    build_workers: int = 1
    build_timeout: float = 900.0
    max_pending_builds: int = 4
    max_build_cost: float = 2e9
    max_preview_cost: float = 5e7
    # The service log: level, and "text" or "json" lines.
    log_level: str = "info"
    log_format: str = "text"
    # The event log commits at least this often, whatever the load.
    commit_interval: float = 0.05

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None, **overrides: Any) -> Settings:
        env = dict(os.environ if env is None else env)
        values: dict[str, Any] = {}
        for f in fields(cls):
            key = f"FAIRWALK_{f.name.upper()}"
            if key in env:
                values[f.name] = _convert(f.name, env[key])
        values.update({k: v for k, v in overrides.items() if v is not None})
        if "data_dir" in values:
            values["data_dir"] = Path(values["data_dir"])
        return replace(cls(), **values)


def _convert(name: str, raw: str) -> Any:
    default = getattr(Settings(), name)
    if name in ("cors_origins", "api_keys"):
        return tuple(o.strip() for o in raw.split(",") if o.strip())
    if name == "data_dir":
        return Path(raw)
    if isinstance(default, bool):
        return raw.lower() in ("1", "true", "yes")
    if isinstance(default, int):
        return int(raw)
    if isinstance(default, float):
        return float(raw)
    return raw or None
