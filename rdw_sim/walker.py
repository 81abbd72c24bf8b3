"""The simulated user (Azmandian et al. 2015, as in OpenRDW), for arrays of users.

RandomTurn path: turn in place toward the waypoint at ``turn_rate`` until facing it within
1 degree, then walk at the virtual speed; a waypoint is reached within 0.05 m and the next
one is drawn 2..8 m away, -180..180 degrees off the heading. Redirection maps the virtual
step onto a physical arc of constant curvature, shortened by the translation gain.

The simulator steps ``(trials, users)`` arrays with these functions; the bot headsets step
their one user with :class:`Walker`, the same model on floats (a test holds the two to
each other step by step). Pure and seeded: the caller owns the
:class:`numpy.random.Generator` and the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdw_core import libm
from rdw_core.boundary import Clearance
from rdw_core.params import FloatArray
from rdw_core.tolerances import TINY_CURVATURE
from rdw_sim.errors import InvalidSetupError

BoolArray = npt.NDArray[np.bool_]
PhaseArray = npt.NDArray[np.int8]

FACING_TOLERANCE = math.radians(1.0)  # walk only when facing the waypoint within 1 degree
WAYPOINT_REACHED = 0.05  # m
TURN, WALK = 0, 1  # a walker's own phases (the simulator adds its reset phases after these)


def wrap(angle: FloatArray) -> FloatArray:
    """Angles mapped into ``[-pi, pi)``."""
    return np.asarray(np.remainder(angle + np.pi, 2 * np.pi) - np.pi)


def clip(value: FloatArray, lo: float, hi: float) -> FloatArray:
    """``np.clip(value, lo, hi)`` for bounds other than zero, without its Python-level
    wrapper, which cost more than the clipping on every step of a single trial. (With a
    bound of zero the two can differ in the sign of a zero result.)"""
    return np.asarray(np.minimum(np.maximum(value, lo), hi))


def some(mask: BoolArray) -> bool:
    """``mask.any()``, at a third of its cost on the small arrays of a single trial (the
    method goes through Python; ``count_nonzero`` does not)."""
    return bool(np.count_nonzero(mask))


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
    facing a uniform random way.

    Where no point is that far from the walls (a corridor a little wider than twice the
    buffer), the margin is halfway between the buffer and the deepest point instead: the
    user still starts clear of the buffer, and is due a reset only once they walk. Where
    even that floor is too thin to be drawn at random, the deepest point itself."""
    deepest = clearance.deepest()
    if deepest <= margin:
        margin = (clearance.buffer + deepest) / 2
    minx, miny, maxx, maxy = clearance.region.bounds
    for _ in range(tries):
        x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        if (
            clearance.inside(x, y)
            and clearance.wall_distance(np.array([x]), np.array([y]))[0] > margin
        ):
            return float(x), float(y), float(rng.uniform(-math.pi, math.pi))
    if deepest > clearance.buffer:  # a floor clear of the buffer, too thin to hit at random
        x, y = clearance.deepest_point()
        return x, y, float(rng.uniform(-math.pi, math.pi))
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
    dx, dy = tx - vx, ty - vy
    bearing = wrap(libm.arctan2(dy, dx) - vh)
    # A walker that no longer faces its waypoint within 1 degree stops and turns again.
    was_walking = moving & (phase == WALK)
    drifted = was_walking & (np.abs(bearing) > FACING_TOLERANCE)
    phase[drifted] = TURN
    turning = moving & (phase == TURN)
    rot = np.where(turning, clip(bearing, -turn_rate * dt, turn_rate * dt), 0.0)
    walking = was_walking & ~drifted
    to_go = np.hypot(dx, dy)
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
    return vx + step.adv * libm.cos(vh), vy + step.adv * libm.sin(vh), vh


def move_on_arc(
    px: FloatArray, py: FloatArray, ph: FloatArray, s: FloatArray, curvature: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The physical pose after ``s`` metres along an arc of signed ``curvature``."""
    bent = np.abs(curvature) > TINY_CURVATURE
    h2 = ph + curvature * s
    # Where every arc bends, or none does, one branch gives the same numbers as both.
    if np.count_nonzero(bent) == bent.size:
        return (
            px + (libm.sin(h2) - libm.sin(ph)) / curvature,
            py + -(libm.cos(h2) - libm.cos(ph)) / curvature,
            h2,
        )
    if not some(bent):
        return px + s * libm.cos(ph), py + s * libm.sin(ph), h2
    safe_k = np.where(bent, curvature, 1.0)
    x = px + np.where(bent, (libm.sin(h2) - libm.sin(ph)) / safe_k, s * libm.cos(ph))
    y = py + np.where(bent, -(libm.cos(h2) - libm.cos(ph)) / safe_k, s * libm.sin(ph))
    return x, y, h2


def turn_toward(
    heading: FloatArray, goal: FloatArray, max_turn: float
) -> tuple[FloatArray, FloatArray]:
    """``heading`` turned toward ``goal`` by at most ``max_turn`` (the shortest way), and
    the angle still to turn afterwards."""
    diff = wrap(goal - heading)
    turn = clip(diff, -max_turn, max_turn)
    return heading + turn, diff - turn


class Walker:
    """One user on the same model, stepped in real time (the bot headsets use it).

    Holds a physical pose ``(px, py, ph)`` and a virtual one ``(vx, vy, vh)``. Each
    :meth:`step` is :func:`plan_step`, the moves and :func:`finish_step` for one user,
    written with ``math`` on floats: a load test runs hundreds of these at 90 Hz, and on
    arrays of one element numpy's cost per call was a quarter of a bot's CPU. A test holds
    it to the array functions step by step.
    """

    def __init__(
        self,
        physical: tuple[float, float, float],
        *,
        speed: float = 1.0,
        turn_rate: float = math.pi / 2,
    ) -> None:
        self.px, self.py, self.ph = (float(v) for v in physical)
        self.vx, self.vy, self.vh = 0.0, 0.0, self.ph
        self.phase = TURN
        self.speed = speed
        self.turn_rate = turn_rate

    @property
    def physical(self) -> tuple[float, float, float]:
        return self.px, self.py, self.ph

    @property
    def virtual(self) -> tuple[float, float, float]:
        return self.vx, self.vy, self.vh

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
        tx, ty = target
        vx, vy, vh = self.vx, self.vy, self.vh
        bearing = _wrap(math.atan2(ty - vy, tx - vx) - vh)
        if self.phase == WALK and abs(bearing) > FACING_TOLERANCE:
            self.phase = TURN  # drifted off the waypoint: stop and turn again
        rot = adv = 0.0
        started = reached = False
        if self.phase == TURN:
            limit = self.turn_rate * dt
            rot = min(max(bearing, -limit), limit)
            started = abs(bearing - rot) <= FACING_TOLERANCE
        else:
            to_go = math.hypot(tx - vx, ty - vy)
            adv = min(self.speed * dt, to_go)
            reached = to_go - adv <= WAYPOINT_REACHED
        s = adv / translation_gain
        ph = self.ph
        h2 = ph + curvature * s
        if abs(curvature) > TINY_CURVATURE:
            self.px += (math.sin(h2) - math.sin(ph)) / curvature
            self.py += -(math.cos(h2) - math.cos(ph)) / curvature
        else:
            self.px += s * math.cos(ph)
            self.py += s * math.sin(ph)
        self.ph = h2 + rot / rotation_gain
        self.vh = vh + rot
        self.vx = vx + adv * math.cos(self.vh)
        self.vy = vy + adv * math.sin(self.vh)
        if started:
            self.phase = WALK
        if reached:
            self.phase = TURN
        return reached

    def face_virtually(self, heading: float) -> None:
        """Set the virtual heading (a reset that folds in the turn to the waypoint)."""
        self.vh = float(heading)

    def turn_physically(self, goal: float, max_turn: float) -> float:
        """Turn in place toward ``goal`` (the virtual pose stays); the angle left."""
        diff = _wrap(goal - self.ph)
        turn = min(max(diff, -max_turn), max_turn)
        self.ph += turn
        return diff - turn


def _wrap(angle: float) -> float:
    """:func:`wrap` for one angle."""
    return (angle + math.pi) % (2 * math.pi) - math.pi
