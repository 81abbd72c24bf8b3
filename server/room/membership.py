"""Seats and connections: reserve, connect, reconnect, drop, leave, expire."""

from __future__ import annotations

import hmac

from rdw_core.skeleton import SkeletonTable
from rdw_sim.walker import random_turn_target
from server.errors import CloseCode, ErrorCode, ProtocolError, RoomError
from server.room import resets, views
from server.room.effects import Close, Effect, Log, Send
from server.room.messages import PlayerLeft, Resume
from server.room.state import Lifecycle, Phase, Player, RoomState

EXPIRED_TOKENS_KEPT = 64


def reserve_seat(
    room: RoomState,
    player_id: str,
    name: str,
    space_id: str,
    table: SkeletonTable,
    now: float,
    speed: float | None = None,
) -> list[Effect]:
    if room.closed:
        raise RoomError("the room is closed")
    if len(room.players) >= room.max_players:
        raise RoomError(f"the room is full ({room.max_players} players)")
    player = Player(
        player_id=player_id,
        name=name,
        space_id=space_id,
        table=table,
        reconnect_token=room.tokens(),
        reserved_until=now + room.config.seat_ttl,
    )
    player.motion.speed = speed or room.config.default_speed
    # Start in the middle of the room until the first pose arrives.
    cx, cy = table.space.walkable.representative_point().coords[0]
    player.motion.phys = (cx, cy, 0.0)
    room.players[player_id] = player
    return [Log("seat", player_id, {"name": name, "space_id": space_id})]


def connect(room: RoomState, player_id: str, nonce: str, now: float) -> list[Effect]:
    """Redeem a seat (the caller has checked the token's signature and expiry)."""
    _open(room)
    player = room.players.get(player_id)
    if player is None:
        raise ProtocolError(ErrorCode.BAD_TOKEN, "the seat no longer exists")
    if nonce in player.used_nonces or player.seated:
        raise ProtocolError(ErrorCode.TOKEN_REUSED, "the seat token was already used")
    player.used_nonces.add(nonce)
    return _attach(room, player, now, rejoin=False)


def reconnect(room: RoomState, token: str, now: float) -> tuple[str, list[Effect]]:
    _open(room)
    wanted = token.encode()
    for player in room.players.values():
        if player.seated and hmac.compare_digest(player.reconnect_token.encode(), wanted):
            effects: list[Effect] = []
            replaced = player.connected
            if replaced:
                effects.append(Close(player.player_id, CloseCode.REPLACED, "replaced"))
            # The others never saw a replaced socket go: telling them it joined again would
            # let one token flood their queues with player_joined, a frame a reconnect.
            attached = _attach(room, player, now, rejoin=True, announce=not replaced)
            return player.player_id, effects + attached
    for expired in room.expired_tokens:
        if hmac.compare_digest(expired.encode(), wanted):
            raise ProtocolError(
                ErrorCode.TOKEN_EXPIRED,
                f"the seat was given up after {room.config.reconnect_grace:g} s away; "
                "reserve a new one",
            )
    raise ProtocolError(ErrorCode.BAD_TOKEN, "unknown reconnect token")


def _open(room: RoomState) -> None:
    if room.closed:
        raise ProtocolError(ErrorCode.ROOM_CLOSED, "the room was closed")


def _attach(
    room: RoomState, player: Player, now: float, *, rejoin: bool, announce: bool = True
) -> list[Effect]:
    pid = player.player_id
    if player.lifecycle is Lifecycle.RESERVED:
        player.phase = Phase.RESETTING if room.reset else Phase.IDLE
        if room.reset and pid not in room.reset.messages:
            player.reset_done = True  # seated after the reset began: nothing to turn for
    player.lifecycle = Lifecycle.CONNECTED
    player.dropped_at = None
    room.last_synced = ()  # the next world frame goes out whatever the sequence numbers
    if rejoin:
        # The headset may have moved while away, and a new connection counts its poses
        # afresh: the first pose starts a new track.
        player.motion.has_pose = False
        player.motion.seq = -1
    if player.excused and room.reset and pid in room.reset.messages:
        # Back while the reset is still open: they turn like everyone else after all.
        player.reset_done = player.excused = False
    effects: list[Effect] = [Send((pid,), views.welcome(room, player, now))]
    if announce:
        effects.append(Send(room.others(pid), views.player_joined(player)))
    effects.append(Log("rejoin" if rejoin else "join", pid, {"name": player.name}))
    # A resume missed while away comes first, then the reset open now (if any).
    if player.missed_reset is not None:
        missed = Resume(
            reset_id=player.missed_reset,
            server_time=now,
            missing=[pid],
            missed=True,
            virtual_heading=player.motion.virt[2],
        )
        effects.append(Send((pid,), missed))
        player.missed_reset = None
    if room.reset and not player.reset_done and pid in room.reset.messages:
        effects.append(Send((pid,), room.reset.messages[pid]))
    if room.target_mode == "random":
        if player.target is None:
            # The first target, so the first walk segment (and its gains) can start.
            player.target = random_turn_target(room.rng, *player.motion.virt)
            player.turn += 1
            effects.append(Log("target", pid, {"target": list(player.target)}))
        effects.append(Send((pid,), views.target(player)))
    if player.phase is Phase.WALKING:
        effects.append(Send((pid,), views.gains(player)))
    return effects


def disconnect(room: RoomState, player_id: str, now: float) -> list[Effect]:
    player = room.players.get(player_id)
    if player is None or not player.connected:
        return []
    player.lifecycle = Lifecycle.DROPPED
    player.dropped_at = now
    effects: list[Effect] = [Log("drop", player_id, {})]
    if player.phase is Phase.RESETTING and not player.reset_done:
        # Nobody waits for a player who is gone: the others resume as soon as they are
        # done, and this player hears what they missed when they come back.
        player.reset_done = player.excused = True
        effects += resets.maybe_resume(room, now)
    return effects


def leave(room: RoomState, player_id: str, reason: str, now: float) -> list[Effect]:
    player = room.players.pop(player_id, None)
    if player is None:
        return []
    if reason == "timeout":  # so a late reconnect hears why, not just "unknown"
        room.expired_tokens.append(player.reconnect_token)
        del room.expired_tokens[:-EXPIRED_TOKENS_KEPT]
    effects: list[Effect] = [
        Send(room.others(player_id), PlayerLeft(player_id=player_id, reason=reason)),
        Log("leave", player_id, {"reason": reason}),
    ]
    if player.connected:
        effects.append(Close(player_id, CloseCode.NORMAL, reason))
    return effects + resets.maybe_resume(room, now)


def expire(room: RoomState, now: float) -> list[Effect]:
    """Seats nobody took within their time, and dropped players past the grace, leave."""
    effects: list[Effect] = []
    for p in list(room.players.values()):
        if p.lifecycle is Lifecycle.RESERVED and now > p.reserved_until:
            effects += leave(room, p.player_id, "seat_expired", now)
        elif (
            p.lifecycle is Lifecycle.DROPPED
            and p.dropped_at is not None
            and now - p.dropped_at > room.config.reconnect_grace
        ):
            effects += leave(room, p.player_id, "timeout", now)
    return effects
