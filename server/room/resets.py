"""Common resets: start, decisions, reset_done, resume (or time out).

The locomotion fairness constraint: from the moment any player is due a reset until every
player has reported ``reset_done`` (or the reset times out), no player's virtual position
advances (:mod:`~server.room.motion` ignores virtual motion while resetting).
"""

from __future__ import annotations

from collections.abc import Sequence

from rdw_core.controller import Decision
from server.errors import ErrorCode, ProtocolError
from server.room import views
from server.room.effects import DecideReset, Effect, Log, Send
from server.room.messages import XY, Reset, ResetCause, Resume
from server.room.state import OpenReset, Phase, Player, RoomState

TIMELINE_LENGTH = 50


def start(room: RoomState, cause: Player, now: float) -> list[Effect]:
    rid = room.next_reset
    room.next_reset += 1
    room.reset = OpenReset(rid, cause.player_id, now)
    room.timeline.append(
        {
            "reset_id": rid,
            "cause": cause.player_id,
            "reason": "boundary",
            "started": now,
            "resumed": None,
            "missing": [],
        }
    )
    del room.timeline[:-TIMELINE_LENGTH]
    cause.resets_triggered += 1
    for p in room.players.values():
        if p.seated:
            end_segment(room, p, now)
            p.phase = Phase.RESETTING
        p.reset_done = False
    users = tuple(p.user_state() for p in room.players.values())
    return [
        Log(
            "reset_triggered",
            cause.player_id,
            {"reset_id": rid, "physical": list(cause.motion.phys)},
        ),
        DecideReset(rid, users, room.method),
    ]


def apply_decisions(
    room: RoomState, reset_id: int, decisions: Sequence[Decision], now: float
) -> list[Effect]:
    reset = room.reset
    if reset is None or reset.reset_id != reset_id or reset.decided:
        return []
    reset.decided = True
    effects: list[Effect] = []
    cause = ResetCause(player_id=reset.cause)
    for d in decisions:
        player = room.players.get(d.user_id)
        if player is None:
            continue
        player.segment.pending = d
        player.segment.destination = d.destination
        x, y, h = player.motion.phys
        reset.messages[d.user_id] = Reset(
            reset_id=reset_id,
            heading=d.reset_heading if d.reset_heading is not None else h,
            position=XY(x=x, y=y),
            cause=cause,
            server_time=now,
        )
        effects.append(Log("decision", d.user_id, views.decision_data(reset_id, d)))
    # One fan-out after every decision is ready, so all players hear it together.
    effects += [Send((pid,), m) for pid, m in reset.messages.items()]
    effects.append(Log("reset", reset.cause, {"reset_id": reset_id}))
    return effects


def on_reset_done(room: RoomState, player: Player, reset_id: int, now: float) -> list[Effect]:
    if room.reset is None or room.reset.reset_id != reset_id:
        raise ProtocolError(ErrorCode.UNKNOWN_RESET, f"reset {reset_id} is not open")
    player.reset_done = True
    done = Log("reset_done", player.player_id, {"reset_id": reset_id})
    return [done, *maybe_resume(room, now)]


def time_out(room: RoomState, now: float) -> list[Effect]:
    if room.reset and now - room.reset.started > room.config.reset_timeout:
        return maybe_resume(room, now, timed_out=True)
    return []


def maybe_resume(room: RoomState, now: float, *, timed_out: bool = False) -> list[Effect]:
    """Resume everyone once every resetting player is done (or the reset timed out)."""
    reset = room.reset
    if reset is None or not reset.decided:
        return []
    waiting = [p for p in room.players.values() if p.phase is Phase.RESETTING and not p.reset_done]
    if waiting and not timed_out:
        return []
    room.reset = None
    room.common_resets += 1
    missing = [p.player_id for p in waiting]
    for entry in room.timeline:
        if entry["reset_id"] == reset.reset_id:
            entry["resumed"] = now
            entry["missing"] = missing
    effects: list[Effect] = [
        Send(
            tuple(room.players), Resume(reset_id=reset.reset_id, server_time=now, missing=missing)
        ),
        Log("resume", None, {"reset_id": reset.reset_id, "missing": missing}),
    ]
    for p in room.players.values():
        if p.phase is Phase.RESETTING:
            effects += _walk_on(p, reset.reset_id, now)
    return effects


def _walk_on(p: Player, reset_id: int, now: float) -> list[Effect]:
    """A player leaves the reset into a new segment with the gains decided for it."""
    if not p.reset_done:
        p.missed_reset = reset_id if not p.connected else None
    s = p.segment
    d, s.pending = s.pending, None
    p.phase = Phase.WALKING
    s.number += 1
    s.started = now
    s.distance = 0.0
    s.curvature = d.curvature if d else 0.0
    s.translation = d.translation_gain if d else 1.0
    msg = views.gains(p)
    return [Send((p.player_id,), msg), Log("gains", p.player_id, msg.model_dump())]


def end_segment(room: RoomState, player: Player, now: float) -> None:
    """Close the current walk segment; its mean speed becomes the speed estimate."""
    if player.phase is Phase.WALKING:
        s = player.segment
        elapsed = now - s.started
        if elapsed > 1.0 and s.distance > 1.0:
            lo, hi = room.config.speed_limits
            player.motion.speed = min(hi, max(lo, s.distance / elapsed))
        player.phase = Phase.IDLE
