"""Common resets: start, decisions, reset_done, resume (or time out).

The locomotion fairness constraint: from the moment any player is due a reset until every
player has reported ``reset_done`` (or the reset times out), no player's virtual position
advances (:mod:`~server.room.motion` ignores virtual motion while resetting).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from rdw_core.boundary import Clearance
from rdw_core.contact import contact_distance_reference
from rdw_core.controller import Decision
from rdw_core.skeleton import SkeletonTable
from server.errors import ErrorCode, ProtocolError
from server.room import views
from server.room.effects import DecideReset, Effect, Log, Send
from server.room.messages import XY, Reset, ResetCause, Resume
from server.room.methods import neutral_decision
from server.room.state import Lifecycle, OpenReset, Phase, Player, RoomState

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
        # A player who is away cannot turn: they count as done, so nobody waits for them.
        p.reset_done = p.excused = p.lifecycle is Lifecycle.DROPPED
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
    """The controller's decisions: headings go out, gains wait for the resume.

    Decisions that come after the fallback went out (:func:`fall_back`) only set the
    gains of players still in that reset: their heading has been sent already.
    """
    reset = room.reset
    if reset is None or reset.reset_id != reset_id:
        return []
    if reset.decided:
        return _late(room, reset_id, decisions)
    reset.decided = True
    effects: list[Effect] = []
    cause = ResetCause(player_id=reset.cause)
    for d in decisions:
        player = room.players.get(d.user_id)
        if player is None:
            continue
        x, y, h = player.motion.phys
        d = _not_due(player.table.space.clearance(room.params.buffer), x, y, d)
        player.segment.pending = d
        player.segment.destination = d.destination
        reset.messages[d.user_id] = Reset(
            reset_id=reset_id,
            heading=d.reset_heading if d.reset_heading is not None else h,
            virtual_heading=walk_off_heading(player),
            position=XY(x=x, y=y),
            cause=cause,
            server_time=now,
        )
        effects.append(Log("decision", d.user_id, views.decision_data(reset_id, d)))
    # One fan-out after every decision is ready, so all players hear it together.
    effects += [Send((pid,), m) for pid, m in reset.messages.items()]
    effects.append(Log("reset", reset.cause, {"reset_id": reset_id}))
    return effects + maybe_resume(room, now)


def _not_due(clearance: Clearance, x: float, y: float, d: Decision) -> Decision:
    """``d``, unless its heading is due where the player stands: that heading would start
    the next reset at the first step (where every way is due but one the rule lets pass, a
    round room's wall). The nearest heading that is not due goes out instead, with neutral
    gains, which were planned for the other heading; as the simulator does."""
    if d.reset_heading is None:
        return d
    if not clearance.reset_due_one(x, y, d.reset_heading):
        return d
    heading = clearance.heading_not_due(x, y, d.reset_heading)
    return replace(d, reset_heading=heading, curvature=0.0, translation_gain=1.0, destination=None)


def fall_back(room: RoomState, reset_id: int, now: float) -> list[Effect]:
    """The controller missed the reset's deadline: send every player a safe heading now.

    The safe heading is the best heading of the skeleton cell nearest the player: the
    direction with the longest walk before a wall, read from the table, no search. Gains
    stay neutral unless the controller's late decisions arrive before the resume.
    """
    reset = room.reset
    if reset is None or reset.reset_id != reset_id or reset.decided:
        return []
    decisions = [
        neutral_decision(p.player_id, safe_heading(p.table, room.params.buffer, *p.motion.phys[:2]))
        for p in room.players.values()
        if p.phase is Phase.RESETTING and not p.reset_done
    ]
    effects = apply_decisions(room, reset_id, decisions, now)
    reset.fell_back = True
    return [Log("reset_fallback", reset.cause, {"reset_id": reset_id}), *effects]


def _late(room: RoomState, reset_id: int, decisions: Sequence[Decision]) -> list[Effect]:
    """Late gains count only where the controller's heading is the one the player was
    sent (within the tolerance): they were planned for that heading."""
    effects: list[Effect] = []
    sent = room.reset.messages if room.reset else {}
    for d in decisions:
        player = room.players.get(d.user_id)
        if player is None or player.phase is not Phase.RESETTING or d.user_id not in sent:
            continue
        if d.reset_heading is not None:
            off = abs(math.remainder(d.reset_heading - sent[d.user_id].heading, 2 * math.pi))
            if off > room.config.reset_heading_tolerance:
                continue
        player.segment.pending = replace(d, reset_heading=None)
        player.segment.destination = d.destination
        data = {**views.decision_data(reset_id, d), "late": True}
        effects.append(Log("decision", d.user_id, data))
    return effects


def safe_heading(table: SkeletonTable, buffer: float, x: float, y: float) -> float:
    """The table's heading with the longest straight walk from ``(x, y)``: one contact
    query per heading (the fallback walks straight, with neutral gains).

    Traced in numpy: a few dozen paths cost well under a millisecond there, and the room
    server's own process then never loads the compiled kernel (its workers do)."""
    headings = table.headings
    lengths = contact_distance_reference(
        table.space.clearance(buffer), x, y, headings, np.zeros_like(headings)
    )
    if lengths.max() > 0:
        return float(headings[int(np.argmax(lengths))])
    return table.space.clearance(buffer).inward_heading(x, y)  # nowhere clear: walk back in


def on_reset_done(room: RoomState, player: Player, reset_id: int, now: float) -> list[Effect]:
    """``reset_done`` counts for the reset in progress, once its message went to the
    player and their last pose faces the heading it gave (within the room's tolerance)."""
    reset = room.reset
    if reset is None or reset.reset_id != reset_id:
        raise ProtocolError(ErrorCode.UNKNOWN_RESET, f"reset {reset_id} is not open")
    sent = reset.messages.get(player.player_id)
    if sent is None:
        raise ProtocolError(
            ErrorCode.RESET_NOT_SENT, f"reset {reset_id} has not been sent to you yet"
        )
    if player.reset_done:
        return []
    tolerance = room.config.reset_heading_tolerance
    off = abs(math.remainder(player.motion.phys[2] - sent.heading, 2 * math.pi))
    if off > tolerance:
        raise ProtocolError(
            ErrorCode.NOT_FACING,
            f"turn to heading {sent.heading:.2f} rad first: your last pose is "
            f"{math.degrees(off):.0f} deg away (tolerance {math.degrees(tolerance):.0f})",
        )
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
    resetting = [p for p in room.players.values() if p.phase is Phase.RESETTING]
    if any(not p.reset_done for p in resetting) and not timed_out:
        return []
    room.reset = None
    room.common_resets += 1
    # Who did not turn: still turning at a time-out, or away (they count as done).
    missing = [p.player_id for p in resetting if not p.reset_done or p.excused]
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
            effects += _walk_on(p, reset.reset_id, reset.messages.get(p.player_id), now)
    return effects


def walk_off_heading(p: Player) -> float:
    """The virtual heading a player leaves a reset with: facing their target (their own
    turn toward it done during the reset), or as they stood when they have none."""
    vx, vy, vh = p.motion.virt
    if p.target is None:
        return vh
    return math.atan2(p.target[1] - vy, p.target[0] - vx)


def _walk_on(p: Player, reset_id: int, sent: Reset | None, now: float) -> list[Effect]:
    """A player leaves the reset into a new segment with the gains decided for it, facing
    their target virtually (the reset message said so)."""
    # A player away during the resume is told on their return that they missed it.
    p.missed_reset = None if p.connected else reset_id
    p.excused = False
    s = p.segment
    d, s.pending = s.pending, None
    if sent is not None:  # the server's frozen virtual pose turns as the player was told
        vx, vy, _ = p.motion.virt
        p.motion.virt = (vx, vy, sent.virtual_heading)
    p.phase = Phase.WALKING
    s.number += 1
    s.started = now
    s.distance = 0.0
    s.curvature = d.curvature if d else 0.0
    s.translation = d.translation_gain if d else 1.0
    s.rotation = 1.0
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
