"""Poses in: the physical and virtual pose of a player, their targets and walk segments.

A segment starts when a player with a target faces it (within ``facing_tolerance``) and
walks (at ``walking_speed`` or faster); it ends at the target, at a new target, or at a
common reset. A pose also checks the reset rule, a little ahead of the player.
"""

from __future__ import annotations

import math

import shapely

from rdw_core.boundary import Clearance
from rdw_core.controller import Decision
from rdw_sim.walker import random_turn_target
from server.errors import ErrorCode, ProtocolError
from server.room import resets, views
from server.room.effects import DecideSegment, DecideTurn, Effect, Log, Send
from server.room.plausibility import Verdict, judge, planar_distance
from server.room.protocol import Pose
from server.room.state import Phase, Player, RoomState

LUNGE_M = 1.0  # a refused pose this close that is due a reset is believed (see on_pose)


def on_pose(room: RoomState, player: Player, pose: Pose, now: float) -> list[Effect]:
    m = player.motion
    if pose.seq <= m.seq:
        raise ProtocolError(
            ErrorCode.SEQ_BACKWARDS, f"pose seq {pose.seq} is not after the last one ({m.seq})"
        )
    px, py, ph = pose.physical.x, pose.physical.y, pose.physical.heading
    space = player.table.space
    clearance = space.clearance(room.params.buffer)
    inside = clearance.inside_one(px, py)
    if not inside:
        gap = shapely.distance(space.walkable, shapely.Point(px, py))
        if gap > room.config.pose_tolerance:
            raise ProtocolError(
                ErrorCode.POSE_OUTSIDE_SPACE,
                f"physical position ({px:.2f}, {py:.2f}) is {gap:.2f} m outside the space",
            )
    virt = (pose.virtual.x, pose.virtual.y, pose.virtual.heading)
    verdict, refusal = judge(m, room.config, room.params.gain_t_max, (px, py, ph), virt, now)
    m.seq = pose.seq
    if verdict is Verdict.REFUSED:
        lunge = math.hypot(px - m.phys[0], py - m.phys[1]) <= LUNGE_M
        if not (lunge and room.reset is None and clearance.reset_due_one(px, py, ph, inside)):
            if refusal is not None:
                raise refusal
            return []
        # Refused, but a quick lunge that puts the player at a wall: safety first, reset
        # from there (a far teleport to a wall is not believed, or anyone could force resets).
        # Its virtual part is believed only as far as such a step goes under the largest
        # translation gain: else any virtual jump could ride along on a step to a wall. A
        # virtual pose kept where it was is also what the next pose is judged against, so
        # that pose cannot carry the jump either.
        verdict = Verdict.JUMP
        if planar_distance(virt, m.reported_virt) > LUNGE_M * room.params.gain_t_max:
            virt = m.virt
    jump = verdict is Verdict.JUMP
    dt = now - m.last_time if m.has_pose else 0.0
    if jump:
        # Taken as the new origin of motion, counting none of the jump (and the virtual
        # pose stays frozen during a reset).
        m.phys_velocity = (0.0, 0.0)
        m.phys, dt = (px, py, ph), 0.0
        if player.phase is not Phase.RESETTING:
            m.virt = virt
    _track_physical(player, (px, py, ph), dt)
    if player.phase is not Phase.RESETTING:  # else the virtual pose stays frozen
        _track_virtual(player, virt, dt)
    m.reported_virt = virt
    player.head, player.hands = pose.head, pose.hands
    m.has_pose = True
    m.last_time = now
    effects: list[Effect] = []
    if now - m.last_log >= 1.0 / room.config.pose_log_hz:
        m.last_log = now
        data = {"seq": pose.seq, "physical": [px, py, ph], "virtual": list(m.virt)}
        effects.append(Log("pose", player.player_id, data))
    if player.phase is Phase.RESETTING:
        return effects
    if not jump:  # a jump reaches no target
        effects += _check_target(room, player, now)
    if room.reset is None and _due(player, clearance, inside):
        effects += resets.start(room, player, now)
    elif player.phase is Phase.IDLE and _starts_segment(room, player):
        effects += _start_segment(room, player, now)
    elif player.phase is Phase.IDLE and player.turn_asked != player.turn:
        effects += _plan_turn(room, player)
    return effects


def _plan_turn(room: RoomState, player: Player) -> list[Effect]:
    """Ask for the rotation gain of the turn toward a new target, once per target, from
    the first pose the player sends while standing (methods that plan turns only)."""
    player.turn_asked = player.turn
    if not room.method.plans_turns or player.target is None:
        return []
    vx, vy, vh = player.motion.virt
    bearing = math.atan2(player.target[1] - vy, player.target[0] - vx)
    turn = math.remainder(bearing - vh, 2 * math.pi)
    return [DecideTurn(player.player_id, player.turn, player.user_state(), turn, room.method)]


def apply_turn_decision(room: RoomState, player_id: str, turn: int, gain: float) -> list[Effect]:
    player = room.players.get(player_id)
    if player is None or player.turn != turn or player.phase is not Phase.IDLE:
        return []  # a new target, a segment or a reset came first
    lo, hi = room.params.gain_r_min, room.params.gain_r_max
    s = player.segment
    s.curvature, s.translation, s.rotation = 0.0, 1.0, min(hi, max(lo, gain))
    msg = views.gains(player)
    return [Send((player_id,), msg), Log("gains", player_id, msg.model_dump())]


def _track_physical(player: Player, phys: tuple[float, float, float], dt: float) -> None:
    m = player.motion
    if m.has_pose and dt > 1e-3:
        m.interval = 0.9 * m.interval + 0.1 * min(dt, 0.5)
        a = min(1.0, dt / 0.1)  # smooth over about 0.1 s whatever the pose rate
        ox, oy, _ = m.phys
        vx, vy = (phys[0] - ox) / dt, (phys[1] - oy) / dt
        m.phys_velocity = (
            (1 - a) * m.phys_velocity[0] + a * vx,
            (1 - a) * m.phys_velocity[1] + a * vy,
        )
    m.phys = phys


def _track_virtual(player: Player, virt: tuple[float, float, float], dt: float) -> None:
    m = player.motion
    step = math.hypot(virt[0] - m.virt[0], virt[1] - m.virt[1]) if m.has_pose else 0.0
    if dt > 1e-3:
        a = min(1.0, dt / 0.1)
        m.virt_speed = (1 - a) * m.virt_speed + a * step / dt
    m.virt = virt
    player.virtual_distance += step
    if player.phase is Phase.WALKING:
        player.segment.distance += step


def _due(player: Player, clearance: Clearance, inside: bool) -> bool:
    """Due now, or within the time a reset message needs to reach the player."""
    m = player.motion
    x, y, h = m.phys
    if clearance.reset_due_one(x, y, h, inside):
        return True
    # Half the round trip for the reset to arrive, plus one pose interval of lateness.
    lead = min(0.5, player.rtt / 2 + m.interval)
    vx, vy = m.phys_velocity
    if vx == 0.0 and vy == 0.0:
        return False
    return clearance.reset_due_one(x + vx * lead, y + vy * lead, h)


def _starts_segment(room: RoomState, player: Player) -> bool:
    if player.target is None or player.motion.virt_speed < room.config.walking_speed:
        return False
    vx, vy, vh = player.motion.virt
    bearing = math.atan2(player.target[1] - vy, player.target[0] - vx)
    off = abs(math.remainder(bearing - vh, 2 * math.pi))
    return off <= room.config.facing_tolerance


def _start_segment(room: RoomState, player: Player, now: float) -> list[Effect]:
    player.phase = Phase.WALKING
    s = player.segment
    s.number += 1
    s.started = now
    s.distance = 0.0
    effects: list[Effect] = []
    if s.rotation != 1.0:  # the turn's rotation gain ends with the turn
        s.rotation = 1.0
        effects.append(Send((player.player_id,), views.gains(player)))
    effects.append(DecideSegment(player.player_id, s.number, player.user_state(), room.method))
    return effects


def apply_segment_decision(
    room: RoomState, player_id: str, segment: int, decision: Decision
) -> list[Effect]:
    player = room.players.get(player_id)
    if player is None or player.segment.number != segment or player.phase is not Phase.WALKING:
        return []  # superseded by a reset or a new target while it was computed
    s = player.segment
    s.curvature = decision.curvature
    s.translation = decision.translation_gain
    s.rotation = 1.0
    s.destination = decision.destination
    msg = views.gains(player)
    return [Send((player_id,), msg), Log("gains", player_id, msg.model_dump())]


def _check_target(room: RoomState, player: Player, now: float) -> list[Effect]:
    if player.target is None:
        return []
    vx, vy, vh = player.motion.virt
    if math.hypot(player.target[0] - vx, player.target[1] - vy) > room.config.target_reached:
        return []
    effects: list[Effect] = [
        Log("target_reached", player.player_id, {"target": list(player.target)})
    ]
    resets.end_segment(room, player, now)
    player.target = None
    if room.target_mode == "random":
        player.target = random_turn_target(room.rng, vx, vy, vh)
        player.turn += 1
        effects.append(Send((player.player_id,), views.target(player)))
        effects.append(Log("target", player.player_id, {"target": list(player.target)}))
    return effects


def on_target(
    room: RoomState, player: Player, target: tuple[float, float], now: float
) -> list[Effect]:
    if room.target_mode != "client":
        raise ProtocolError(ErrorCode.TARGET_NOT_ALLOWED, "this room sets targets itself")
    player.target = target
    player.turn += 1
    if player.phase is Phase.WALKING:
        resets.end_segment(room, player, now)
    return [Log("target", player.player_id, {"target": list(target)})]
