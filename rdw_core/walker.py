"""The simulated user (Azmandian et al. 2015, as in OpenRDW): RandomTurn targets, turn,
then walk, with redirection gains mapping virtual motion onto physical motion.

Pure and seeded: the caller owns the :class:`numpy.random.Generator` and the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FACING_TOLERANCE = math.radians(1.0)  # walk only when facing the waypoint within 1 degree
WAYPOINT_REACHED = 0.05  # m


def random_turn_target(
    rng: np.random.Generator, x: float, y: float, heading: float
) -> tuple[float, float]:
    """OpenRDW's RandomTurn: the next waypoint 2..8 m away, -180..180 degrees off heading."""
    dist = float(rng.uniform(2.0, 8.0))
    turn = float(rng.uniform(-math.pi, math.pi))
    return x + dist * math.cos(heading + turn), y + dist * math.sin(heading + turn)


def turn_toward(heading: float, goal: float, max_turn: float) -> float:
    """``heading`` turned toward ``goal`` by at most ``max_turn`` radians (shortest way)."""
    diff = math.remainder(goal - heading, 2 * math.pi)
    return heading + max(-max_turn, min(max_turn, diff))


@dataclass
class Body:
    """A user's physical pose in the room and virtual pose in the world."""

    px: float
    py: float
    ph: float
    vx: float
    vy: float
    vh: float

    def walk(self, distance: float, curvature: float, translation_gain: float) -> None:
        """Walk ``distance`` virtual metres straight ahead in the world.

        Physically the user covers ``distance / g_t`` along an arc of signed
        ``curvature``: the virtual path is straight while the physical one bends.
        """
        self.vx += distance * math.cos(self.vh)
        self.vy += distance * math.sin(self.vh)
        s = distance / translation_gain
        if abs(curvature) < 1e-12:
            self.px += s * math.cos(self.ph)
            self.py += s * math.sin(self.ph)
        else:
            h2 = self.ph + curvature * s
            self.px += (math.sin(h2) - math.sin(self.ph)) / curvature
            self.py -= (math.cos(h2) - math.cos(self.ph)) / curvature
            self.ph = h2

    def turn(self, angle: float) -> None:
        """Turn in place; rotation gain 1: the virtual heading turns by the same angle."""
        self.ph += angle
        self.vh += angle


@dataclass
class Walker:
    """Steps a :class:`Body` toward its target: turn until facing it, then walk.

    Returns from :meth:`step` whether the target was reached on this step.
    """

    speed: float = 1.0
    turn_rate: float = math.pi / 2

    def step(
        self,
        body: Body,
        target: tuple[float, float],
        dt: float,
        curvature: float,
        translation_gain: float,
    ) -> bool:
        tx, ty = target
        dist = math.hypot(tx - body.vx, ty - body.vy)
        if dist <= WAYPOINT_REACHED:
            return True
        bearing = math.atan2(ty - body.vy, tx - body.vx)
        off = math.remainder(bearing - body.vh, 2 * math.pi)
        if abs(off) > FACING_TOLERANCE:
            body.turn(max(-self.turn_rate * dt, min(self.turn_rate * dt, off)))
            return False
        body.walk(min(self.speed * dt, dist), curvature, translation_gain)
        return math.hypot(tx - body.vx, ty - body.vy) <= WAYPOINT_REACHED
