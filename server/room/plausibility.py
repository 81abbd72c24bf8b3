"""Whether a pose is one a person makes: no teleports, no spins.

Each player has an allowance of distance and of turn that grows with the server time since
their last pose at the walking and turning limits, and each accepted pose spends its step.
What is left over carries to the next pose only up to ``CARRY`` seconds' worth: poses
bunched by the network pass, and so does a pose after a stall of any length (the gap
itself counts in full), but standing still does not save up a teleport. Tracking noise is
forgiven once (the allowance may go ``NOISE`` below zero), not on every pose, so many small
steps cannot outrun the limit. Only server time counts: a forged client clock gains nothing.

A refused pose is not applied and counts for nothing. When the headset goes on reporting a
consistent new track for ``REANCHOR_AFTER`` seconds, tracking re-centred: the pose is taken
as a jump (the new origin of motion, counting no distance and reaching no target).
"""

from __future__ import annotations

import enum
import math

from server.errors import ErrorCode, ProtocolError
from server.room.state import Motion, RoomConfig

CARRY = 0.1  # seconds of unused allowance a pose passes on (enough for a bunch of poses)
NOISE_M = 0.05
NOISE_RAD = math.radians(5.0)
REANCHOR_AFTER = 1.0
TRACK_SLACK_M = 0.3  # how far a refused pose may stray from the run of refused poses

Pose3 = tuple[float, float, float]


class Verdict(enum.Enum):
    OK = "ok"
    REFUSED = "refused"  # silently: the run of refused poses was already told
    JUMP = "jump"


def judge(
    m: Motion, cfg: RoomConfig, gain: float, phys: Pose3, virt: Pose3, now: float
) -> tuple[Verdict, ProtocolError | None]:
    """Judge a pose against the last accepted one; a refusal that starts a run of them
    comes with the error to tell the player."""
    walk, turn = cfg.max_walk_speed, cfg.max_turn_rate
    if not m.has_pose:
        m.walk_allowance = m.turn_allowance = 0.0
        m.refilled, m.refused_since = now, None
        return Verdict.OK, None
    elapsed = max(0.0, now - m.refilled)
    m.refilled = now
    m.walk_allowance = min(walk * CARRY, m.walk_allowance) + walk * elapsed
    m.turn_allowance = min(turn * CARRY, m.turn_allowance) + turn * elapsed
    step = max(planar_distance(phys, m.phys), planar_distance(virt, m.reported_virt) / gain)
    spin = abs(math.remainder(phys[2] - m.phys[2], 2 * math.pi))
    if step <= m.walk_allowance + NOISE_M and spin <= m.turn_allowance + NOISE_RAD:
        m.walk_allowance -= step
        m.turn_allowance -= spin
        m.refused_since = None
        return Verdict.OK, None
    told = m.refused_since is not None
    last = m.refused_last
    consistent = (
        told
        and last is not None
        and planar_distance(phys, last[0]) <= walk * (now - last[1]) + TRACK_SLACK_M
    )
    m.refused_last = (phys, now)
    if not consistent:
        m.refused_since = now
        if told:
            return Verdict.REFUSED, None
        return Verdict.REFUSED, ProtocolError(
            ErrorCode.IMPLAUSIBLE_POSE,
            f"pose {step:.2f} m / {math.degrees(spin):.0f} deg from the last one is faster "
            f"than {walk:g} m/s / {math.degrees(turn):.0f} deg/s: not applied",
        )
    assert m.refused_since is not None
    if now - m.refused_since < REANCHOR_AFTER:
        return Verdict.REFUSED, None
    m.refused_since = None
    m.walk_allowance = m.turn_allowance = 0.0
    return Verdict.JUMP, None


def planar_distance(a: Pose3, b: Pose3) -> float:
    """Metres between two poses' positions (their headings aside)."""
    return math.hypot(a[0] - b[0], a[1] - b[1])
