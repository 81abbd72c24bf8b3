"""What the pure room asks its shell to do: send, log, decide, close."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rdw_core.controller import UserState


@dataclass(frozen=True)
class Send:
    """Send ``message`` to each connected player in ``to``."""

    to: tuple[str, ...]
    message: dict[str, Any]


@dataclass(frozen=True)
class Log:
    """Append an event to the room's durable log."""

    kind: str
    player_id: str | None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DecideReset:
    """Run the controller for common reset ``reset_id`` (off the event loop)."""

    reset_id: int
    users: tuple[UserState, ...]


@dataclass(frozen=True)
class DecideSegment:
    """Run the controller for a player's new walk segment (off the event loop)."""

    player_id: str
    segment: int
    user: UserState


@dataclass(frozen=True)
class Close:
    """Close a player's connection."""

    player_id: str
    code: int
    reason: str


Effect = Send | Log | DecideReset | DecideSegment | Close
