"""The simulated user (Azmandian et al. 2015, as in OpenRDW), for arrays of users.

RandomTurn path: turn in place toward the waypoint at ``turn_rate`` until facing it within
1 degree, then walk at the virtual speed; a waypoint is reached within 0.05 m and the next
one is drawn 2..8 m away, -180..180 degrees off the heading. Redirection maps the virtual
step onto a physical arc of constant curvature, shortened by the translation gain.

The simulator steps ``(trials, users)`` arrays with these functions and the bot headsets
step their one user with the same ones, so both walk the same model. Pure and seeded: the
caller owns the :class:`numpy.random.Generator` and the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdw_core.boundary import Clearance
from rdw_core.params import FloatArray
from rdw_sim.errors import InvalidSetupError

BoolArray = npt.NDArray[np.bool_]
PhaseArray = npt.NDArray[np.int8]

FACING_TOLERANCE = math.radians(1.0)  # walk only when facing the waypoint within 1 degree
WAYPOINT_REACHED = 0.05  # m
TURN, WALK = 0, 1  # a walker's own phases (the simulator adds its reset phases after these)


def wrap(angle: FloatArray) -> FloatArray:
    """Angles mapped into ``[-pi, pi)``."""
    return np.asarray(np.remainder(angle + np.pi, 2 * np.pi) - np.pi)


def random_turn_target(
    rng: np.random.Generator, x: float, y: float, heading: float
) -> tuple[float, float]:
    """OpenRDW's RandomTurn: the next waypoint 2..8 m away, -180..180 degrees off heading."""
    dist = float(rng.uniform(2.0, 8.0))
    turn = float(rng.uniform(-math.pi, math.pi))
    return x + dist * math.cos(heading + turn), y + dist * math.sin(heading + turn)


def random_start(
    rng: np.random.Generator, clearance: Clearance, margin: float, tries: int = 100_000
) -> tuple[float, float, float]:
    """A physical start pose: uniform in the room at least ``margin`` from every wall,
    facing a uniform random way."""
    minx, miny, maxx, maxy = clearance.region.bounds
    for _ in range(tries):
        x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        if (
            clearance.inside(x, y)
            and clearance.wall_distance(np.array([x]), np.array([y]))[0] > margin
        ):
            return float(x), float(y), float(rng.uniform(-math.pi, math.pi))
    raise InvalidSetupError(f"no start {margin} m clear of the walls in {tries} tries")


@dataclass(frozen=True)
class WalkStep:
    """A step of the path model: each user's own rotation ``rot`` (rad) and virtual
    advance ``adv`` (m), and who starts walking or reaches their waypoint by it."""

    rot: FloatArray
    adv: FloatArray
    started: BoolArray
    reached: BoolArray


def plan_step(
    phase: PhaseArray,
    vx: FloatArray,
    vy: FloatArray,
    vh: FloatArray,
    tx: FloatArray,
    ty: FloatArray,
    moving: BoolArray,
    speed: FloatArray | float,
    turn_rate: float,
    dt: float,
) -> WalkStep:
    """The users' own motion this step (``moving`` ones only); sets drifted walkers back to
    TURN in ``phase``. Apply the phase changes with :func:`finish_step` after moving."""
    bearing = wrap(np.arctan2(ty - vy, tx - vx) - vh)
    # A walker that no longer faces its waypoint within 1 degree stops and turns again.
    drifted = moving & (phase == WALK) & (np.abs(bearing) > FACING_TOLERANCE)
    phase[drifted] = TURN
    turning = moving & (phase == TURN)
    rot = np.where(turning, np.clip(bearing, -turn_rate * dt, turn_rate * dt), 0.0)
    walking = moving & (phase == WALK)
    to_go = np.hypot(tx - vx, ty - vy)
    adv = np.where(walking, np.minimum(speed * dt, to_go), 0.0)
    return WalkStep(
        rot,
        adv,
        started=turning & (np.abs(bearing - rot) <= FACING_TOLERANCE),
        reached=walking & (to_go - adv <= WAYPOINT_REACHED),
    )


def finish_step(phase: PhaseArray, step: WalkStep) -> None:
    """Facing the waypoint starts a segment; reaching it, a turn."""
    phase[step.started] = WALK
    phase[step.reached] = TURN


def move_virtual(
    vx: FloatArray, vy: FloatArray, vh: FloatArray, step: WalkStep
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The virtual pose after ``step``: turn, then advance straight ahead."""
    vh = vh + step.rot
    return vx + step.adv * np.cos(vh), vy + step.adv * np.sin(vh), vh


def move_on_arc(
    px: FloatArray, py: FloatArray, ph: FloatArray, s: FloatArray, curvature: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The physical pose after ``s`` metres along an arc of signed ``curvature``."""
    bent = np.abs(curvature) > 1e-12
    h2 = ph + curvature * s
    safe_k = np.where(bent, curvature, 1.0)
    x = px + np.where(bent, (np.sin(h2) - np.sin(ph)) / safe_k, s * np.cos(ph))
    y = py + np.where(bent, -(np.cos(h2) - np.cos(ph)) / safe_k, s * np.sin(ph))
    return x, y, h2


def turn_toward(
    heading: FloatArray, goal: FloatArray, max_turn: float
) -> tuple[FloatArray, FloatArray]:
    """``heading`` turned toward ``goal`` by at most ``max_turn`` (the shortest way), and
    the angle still to turn afterwards."""
    diff = wrap(goal - heading)
    turn = np.clip(diff, -max_turn, max_turn)
    return heading + turn, diff - turn


class Walker:
    """One user on the same model, stepped in real time (the bot headsets use it).

    Holds a physical pose ``(px, py, ph)`` and a virtual one ``(vx, vy, vh)``; each
    :meth:`step` is one step of :func:`plan_step` and the moves, on arrays of one user.
    """

    def __init__(
        self,
        physical: tuple[float, float, float],
        *,
        speed: float = 1.0,
        turn_rate: float = math.pi / 2,
    ) -> None:
        px, py, ph = physical
        self._p = np.array([[px], [py], [ph]], dtype=np.float64)
        self._v = np.array([[0.0], [0.0], [ph]], dtype=np.float64)
        self._phase = np.full(1, TURN, dtype=np.int8)
        self._moving = np.ones(1, dtype=bool)
        self.speed = speed
        self.turn_rate = turn_rate

    @property
    def physical(self) -> tuple[float, float, float]:
        return float(self._p[0, 0]), float(self._p[1, 0]), float(self._p[2, 0])

    @property
    def virtual(self) -> tuple[float, float, float]:
        return float(self._v[0, 0]), float(self._v[1, 0]), float(self._v[2, 0])

    def step(
        self,
        target: tuple[float, float],
        dt: float,
        curvature: float,
        translation_gain: float,
        rotation_gain: float = 1.0,
    ) -> bool:
        """Turn toward ``target`` or walk to it with the given gains (a turn of ``r``
        virtually is one of ``r / rotation_gain`` physically); True once reached."""
        vx, vy, vh = self._v
        w = plan_step(
            self._phase, vx, vy, vh, np.array([target[0]]), np.array([target[1]]),
            self._moving, self.speed, self.turn_rate, dt,
        )  # fmt: skip
        px, py, h2 = move_on_arc(
            self._p[0], self._p[1], self._p[2], w.adv / translation_gain, np.array([curvature])
        )
        self._p = np.stack([px, py, h2 + w.rot / rotation_gain])
        self._v = np.stack(move_virtual(vx, vy, vh, w))
        finish_step(self._phase, w)
        return bool(w.reached[0])

    def face_virtually(self, heading: float) -> None:
        """Set the virtual heading (a reset that folds in the turn to the waypoint)."""
        self._v[2] = heading

    def turn_physically(self, goal: float, max_turn: float) -> float:
        """Turn in place toward ``goal`` (the virtual pose stays); the angle left."""
        heading, left = turn_toward(self._p[2], np.array([goal]), max_turn)
        self._p[2] = heading
        return float(left[0])
