"""A room as a pure state machine: ``(message, now)`` in, effects out.

No sockets, no clock, no threads, no randomness of its own: the shell passes ``now``
(server time in seconds), a seed and a source of reconnect tokens, and carries out the
returned :mod:`server.room.effects`. Controller runs come back through
:meth:`Room.apply_reset_decisions` and :meth:`Room.apply_segment_decision`, so the shell
can run them off the event loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rdw_core.controller import Decision
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_sim.seeding import np_random
from server.errors import CloseCode, ErrorCode, ProtocolError, RoomError
from server.room import membership, motion, resets, views, world
from server.room.effects import Close, Effect, Log, Send
from server.room.messages import Error, Pong
from server.room.methods import make_room_method
from server.room.protocol import (
    Bye,
    ClientMessage,
    Event,
    Ping,
    Pose,
    ResetDone,
    SetProps,
    Target,
)
from server.room.state import OpenReset, Phase, Player, RoomConfig, RoomState

TARGET_MODES = ("client", "random")
MAX_PLAYERS = 64


class Room:
    """One game session: seats, players, segments and synchronised resets."""

    def __init__(
        self,
        room_id: str,
        *,
        tokens: Callable[[], str],
        method: str = "bottleneck",
        max_players: int = 4,
        target_mode: str = "client",
        params: ControllerParams | None = None,
        config: RoomConfig | None = None,
        seed: int = 0,
    ) -> None:
        if target_mode not in TARGET_MODES:
            raise RoomError("target_mode must be 'client' or 'random'")
        if not 1 <= max_players <= MAX_PLAYERS:
            raise RoomError(f"max_players must be between 1 and {MAX_PLAYERS}")
        params = params or ControllerParams()
        self.seed = seed
        self.state = RoomState(
            room_id=room_id,
            method=make_room_method(method, params),
            max_players=max_players,
            target_mode=target_mode,
            params=params,
            config=config or RoomConfig(),
            rng=np_random(seed),
            tokens=tokens,
        )

    # -- what the shell and the API read ------------------------------------------------

    @property
    def room_id(self) -> str:
        return self.state.room_id

    @property
    def params(self) -> ControllerParams:
        return self.state.params

    @property
    def method(self) -> str:
        return self.state.method.name

    @property
    def players(self) -> dict[str, Player]:
        return self.state.players

    @property
    def reset(self) -> OpenReset | None:
        return self.state.reset

    @property
    def common_resets(self) -> int:
        return self.state.common_resets

    @property
    def closed(self) -> bool:
        return self.state.closed

    def snapshot(self) -> dict[str, Any]:
        return views.snapshot(self.state)

    # -- seats and connections -----------------------------------------------------------

    def reserve_seat(
        self,
        player_id: str,
        name: str,
        space_id: str,
        table: SkeletonTable,
        now: float,
        speed: float | None = None,
    ) -> list[Effect]:
        return membership.reserve_seat(self.state, player_id, name, space_id, table, now, speed)

    def begin_reservation(self) -> None:
        """A seat is being prepared (its table may take a while): the room is not empty."""
        self.state.reserving += 1

    def end_reservation(self) -> None:
        self.state.reserving -= 1

    def wants_turn(self, player_id: str, turn: int) -> bool:
        """Whether a turn decision would still be used (no new target, segment or reset)."""
        p = self.state.players.get(player_id)
        return p is not None and p.turn == turn and p.phase is Phase.IDLE

    def apply_turn_decision(self, player_id: str, turn: int, gain: float) -> list[Effect]:
        return motion.apply_turn_decision(self.state, player_id, turn, gain)

    def wants_segment(self, player_id: str, segment: int) -> bool:
        """Whether a segment decision would still be used (not superseded meanwhile)."""
        p = self.state.players.get(player_id)
        return p is not None and p.segment.number == segment and p.phase is Phase.WALKING

    def connect(self, player_id: str, nonce: str, now: float) -> list[Effect]:
        return membership.connect(self.state, player_id, nonce, now)

    def reconnect(self, token: str, now: float) -> tuple[str, list[Effect]]:
        return membership.reconnect(self.state, token, now)

    def disconnect(self, player_id: str, now: float) -> list[Effect]:
        return membership.disconnect(self.state, player_id, now)

    def leave(self, player_id: str, reason: str, now: float) -> list[Effect]:
        return membership.leave(self.state, player_id, reason, now)

    # -- messages ------------------------------------------------------------------------

    def handle(self, player_id: str, message: ClientMessage, now: float) -> list[Effect]:
        """Apply one message from a connected player."""
        player = self.state.players.get(player_id)
        if player is None or not player.connected:
            return []
        try:
            match message:
                case Pose():
                    return motion.on_pose(self.state, player, message, now)
                case Ping(t=t, rtt=rtt):
                    if rtt is not None:
                        player.rtt = 0.8 * player.rtt + 0.2 * rtt
                    return [Send((player_id,), Pong(t=t, server_time=now))]
                case ResetDone(reset_id=rid):
                    return resets.on_reset_done(self.state, player, rid, now)
                case Target(x=x, y=y):
                    return motion.on_target(self.state, player, (x, y), now)
                case Bye():
                    return self.leave(player_id, "bye", now)
                case Event():
                    return world.on_event(self.state, player, message, now)
                case SetProps():
                    return world.on_set_props(self.state, player, message, now)
                case _:
                    raise ProtocolError(ErrorCode.INVALID_MESSAGE, "hello was already accepted")
        except ProtocolError as exc:
            return [Send((player_id,), Error(code=exc.code, message=exc.message))]

    def apply_reset_decisions(
        self, reset_id: int, decisions: Sequence[Decision], now: float
    ) -> list[Effect]:
        return resets.apply_decisions(self.state, reset_id, decisions, now)

    def fall_back(self, reset_id: int, now: float) -> list[Effect]:
        """The reset's decisions missed their deadline: send safe headings now."""
        return resets.fall_back(self.state, reset_id, now)

    def apply_segment_decision(
        self, player_id: str, segment: int, decision: Decision, now: float
    ) -> list[Effect]:
        del now  # the gains apply from whenever they arrive
        return motion.apply_segment_decision(self.state, player_id, segment, decision)

    # -- time ----------------------------------------------------------------------------

    def tick(self, now: float) -> list[Effect]:
        """Expire seats and dropped players, time out a reset that cannot finish, and
        close the room once it has been empty for ``empty_ttl``."""
        effects = membership.expire(self.state, now) + resets.time_out(self.state, now)
        state = self.state
        if state.players or state.closed or state.reserving:
            state.empty_since = None
        elif state.empty_since is None:
            state.empty_since = now
        elif now - state.empty_since > state.config.empty_ttl:
            effects += self.close(now, "empty")
        return effects

    def reset_started(self, reset_id: int) -> float | None:
        """When common reset ``reset_id`` started, while the timeline still holds it."""
        for entry in self.state.timeline:
            if entry["reset_id"] == reset_id:
                started: float = entry["started"]
                return started
        return None

    @property
    def next_sync(self) -> float:
        """When the next world snapshot is due (server time)."""
        return self.state.next_sync

    def sync(self, now: float) -> list[Effect]:
        """The shared world: a ``world`` snapshot to each player when one is due."""
        return world.sync(self.state, now)

    def close(self, now: float, reason: str = "room_closed") -> list[Effect]:
        del now
        self.state.closed = True
        effects: list[Effect] = [Log("room_closed", None, {"reason": reason})]
        for pid, p in self.state.players.items():
            if p.connected:
                bye = Error(code=ErrorCode.ROOM_CLOSED, message="the room was closed")
                effects += [Send((pid,), bye), Close(pid, CloseCode.ROOM_CLOSED, reason)]
        return effects
