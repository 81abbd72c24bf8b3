"""What the pure room asks its shell to do: send, log, decide, close."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rdw_core.controller import Decision, UserState
from server.room.messages import ServerMessage
from server.room.methods import RoomMethod


@dataclass(frozen=True)
class Send:
    """Send ``message`` to each connected player in ``to``."""

    to: tuple[str, ...]
    message: ServerMessage


@dataclass(frozen=True)
class Log:
    """Append an event to the room's durable log."""

    kind: str
    player_id: str | None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DecideReset:
    """Run the room's method for common reset ``reset_id``; the shell runs :meth:`run`
    off the event loop and hands the result to ``Room.apply_reset_decisions``."""

    reset_id: int
    users: tuple[UserState, ...]
    method: RoomMethod

    def run(self) -> list[Decision]:
        return self.method.on_common_reset(self.users)


@dataclass(frozen=True)
class DecideSegment:
    """Run the room's method for a player's new walk segment (off the event loop); the
    result goes to ``Room.apply_segment_decision``."""

    player_id: str
    segment: int
    user: UserState
    method: RoomMethod

    def run(self) -> Decision:
        return self.method.on_segment_start(self.user)


@dataclass(frozen=True)
class DecideTurn:
    """Ask the room's method for the rotation gain of a player's turn toward new target
    number ``turn`` (off the event loop); the result goes to ``Room.apply_turn_decision``."""

    player_id: str
    turn: int
    user: UserState
    virtual_turn: float
    method: RoomMethod

    def run(self) -> float:
        return self.method.on_turn_start(self.user, self.virtual_turn)


@dataclass(frozen=True)
class Close:
    """Close a player's connection."""

    player_id: str
    code: int
    reason: str


Effect = Send | Log | DecideReset | DecideSegment | DecideTurn | Close
