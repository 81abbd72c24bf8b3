"""What a bot counts while it plays (its protocol, clients.sim_client.bot, and its
connection, clients.sim_client.connection, both add to it)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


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
