"""The engine's own work on every step, compiled: the walk, its redirection and the reset rule.

:mod:`rdw_sim.walker`'s array functions (``plan_step``, ``move_on_arc``, ``move_virtual``,
``finish_step``) and :func:`rdw_core.boundary.reset_due` stay the reference; these loops do
the same arithmetic in the same order, element by element, so the two agree to the last bit
(tests/test_step_kernel.py, and the committed sweep, which reproduces). In numpy a step was
some forty calls on ``(trials, users)`` arrays, and for one trial their cost per call was
nearly all of a step's; here it is three calls.

The trigonometry is the C library's, as :mod:`rdw_core.libm`'s ufuncs are: numba compiles
``math.sin`` and the others to scalar calls of it (without Intel's SVML runtime, which the
project does not install). numba costs half a second to import: the engine imports this
module when a simulation starts, so the service's process, which imports rdw_sim's walker and
geometry, never loads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from rdw_core.boundary import Clearance
from rdw_core.compiled import njit
from rdw_core.params import FloatArray

# rdw_sim.walker's and rdw_core's values, written here again (tests/test_step_kernel.py
# holds them equal): numba compiles constants into the loops and keys its disk cache on
# this file alone, so an edit there would otherwise leave the cached loops on old values.
TURN, WALK, RESET_TURN, RESET_WAIT = 0, 1, 2, 3
FACING_TOLERANCE = math.radians(1.0)
WAYPOINT_REACHED = 0.05
TINY_CURVATURE = 1e-12
COS_VERTEX_RULE = math.cos(math.radians(89.0))
ORIENTATION_ERROR = (3.0 + 16.0 * 2.0**-53) * 2.0**-53
_PI, _TWO_PI = math.pi, 2.0 * math.pi

# What the reset rule answers per pose; UNDECIDED is a point within rounding of an edge's
# line, where only an exact predicate (shapely's) can say whether it is inside.
NOT_DUE, DUE, UNDECIDED = 0, 1, 2

IntArray = npt.NDArray[np.int64]


@njit(inline="always")
def _wrap(angle: float) -> float:
    # np.remainder and Python's float % agree (fmod, then the divisor's sign; a zero gets
    # the divisor's sign), and numba compiles % as Python's.
    return (angle + _PI) % _TWO_PI - _PI


@njit(inline="always")
def _minimum(a: float, b: float) -> float:
    return a if (a < b or a != a) else b  # np.minimum: a NaN wins, a tie (+0, -0) gives b


@njit(inline="always")
def _maximum(a: float, b: float) -> float:
    return a if (a > b or a != a) else b  # np.maximum: a NaN wins, a tie (+0, -0) gives b


@njit(inline="always")
def _clip(value: float, lo: float, hi: float) -> float:
    # Each compiled module keeps its own small helpers, as its own constants: numba keys a
    # cached loop on the loop's file alone, so a helper imported from elsewhere and edited
    # there would leave the cached loop on its old code. rdw_sim.walker.clip: a NaN stays.
    return float(_minimum(_maximum(value, lo), hi))


@njit(nogil=True)
def plan(
    live: Any,
    phase: Any,
    vx: FloatArray,
    vy: FloatArray,
    vh: FloatArray,
    tx: FloatArray,
    ty: FloatArray,
    speed: FloatArray,
    turn_rate: float,
    dt: float,
) -> tuple[Any, FloatArray, FloatArray, Any, Any, int]:
    """:func:`rdw_sim.walker.plan_step` for the users of live trials not in a reset: gives
    ``moving``, ``rot``, ``adv``, ``started``, ``reached`` and how many started or reached
    (most steps, none), and sets drifted walkers back to TURN in ``phase``."""
    rows, n = phase.shape
    moving = np.zeros((rows, n), dtype=np.bool_)
    rot = np.zeros((rows, n))
    adv = np.zeros((rows, n))
    started = np.zeros((rows, n), dtype=np.bool_)
    reached = np.zeros((rows, n), dtype=np.bool_)
    limit = turn_rate * dt
    events = 0
    for t in range(rows):
        for j in range(n):
            if not (live[t] and phase[t, j] <= WALK):
                continue
            moving[t, j] = True
            dx, dy = tx[t, j] - vx[t, j], ty[t, j] - vy[t, j]
            bearing = _wrap(math.atan2(dy, dx) - vh[t, j])
            if phase[t, j] == WALK and abs(bearing) > FACING_TOLERANCE:
                phase[t, j] = TURN  # drifted: stop and turn again
            if phase[t, j] == TURN:
                r = _clip(bearing, -limit, limit)
                rot[t, j] = r
                if abs(bearing - r) <= FACING_TOLERANCE:
                    started[t, j] = True
                    events += 1
            else:
                to_go = math.hypot(dx, dy)
                step = speed[j] * dt
                a = _minimum(step, to_go)
                adv[t, j] = a
                if to_go - a <= WAYPOINT_REACHED:
                    reached[t, j] = True
                    events += 1
    return moving, rot, adv, started, reached, events


@njit(nogil=True)
def move_planned(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    kappa: FloatArray,
    gain: FloatArray,
    rot_gain: FloatArray,
    rot: FloatArray,
    adv: FloatArray,
    injected: FloatArray,
) -> FloatArray:
    """A planning method's physical step, in place: each user's segment arc of curvature
    ``kappa`` for ``adv / gain`` metres, and their own turn under rotation gain
    ``rot_gain``; gives the physical metres."""
    rows, n = px.shape
    s_all = np.empty((rows, n))
    for t in range(rows):
        for j in range(n):
            s = adv[t, j] / gain[t, j]
            k, h = kappa[t, j], ph[t, j]
            h2 = h + k * s
            if abs(k) > TINY_CURVATURE:
                px[t, j] = px[t, j] + (math.sin(h2) - math.sin(h)) / k
                py[t, j] = py[t, j] + -(math.cos(h2) - math.cos(h)) / k
            else:
                px[t, j] = px[t, j] + s * math.cos(h)
                py[t, j] = py[t, j] + s * math.sin(h)
            physical_turn = rot[t, j] / rot_gain[t, j]
            ph[t, j] = h2 + physical_turn
            injected[t, j] = injected[t, j] + (abs(k * s) + abs(physical_turn - rot[t, j]))
            s_all[t, j] = s
    return s_all


@njit(nogil=True)
def move_steered(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    steer: FloatArray,
    gain: FloatArray,
    moving: Any,
    gain_lo: float,
    gain_hi: float,
    rot: FloatArray,
    adv: FloatArray,
    injected: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """A steering method's physical step, in place: straight ahead for ``adv / gain``
    metres (the gain clipped), then the own turn plus ``steer`` (of moving users only);
    gives the physical metres and the clipped gains."""
    rows, n = px.shape
    s_all = np.empty((rows, n))
    g_all = np.empty((rows, n))
    for t in range(rows):
        for j in range(n):
            turn = steer[t, j] if moving[t, j] else 0.0
            g = _clip(gain[t, j], gain_lo, gain_hi)
            s = adv[t, j] / g
            h = ph[t, j]
            px[t, j] = px[t, j] + s * math.cos(h)
            py[t, j] = py[t, j] + s * math.sin(h)
            ph[t, j] = h + (rot[t, j] + turn)
            injected[t, j] = injected[t, j] + abs(turn)
            s_all[t, j] = s
            g_all[t, j] = g
    return s_all, g_all


@njit(nogil=True)
def move_virtually(
    vx: FloatArray,
    vy: FloatArray,
    vh: FloatArray,
    phase: Any,
    rot: FloatArray,
    adv: FloatArray,
    s: FloatArray,
    gain: FloatArray,
    started: Any,
    reached: Any,
    virtual: FloatArray,
    physical: FloatArray,
    gain_weighted: FloatArray,
) -> None:
    """:func:`rdw_sim.walker.move_virtual` and :func:`~rdw_sim.walker.finish_step`, and the
    trial's distances, in place."""
    rows, n = vx.shape
    for t in range(rows):
        for j in range(n):
            h = vh[t, j] + rot[t, j]
            a = adv[t, j]
            vx[t, j] = vx[t, j] + a * math.cos(h)
            vy[t, j] = vy[t, j] + a * math.sin(h)
            vh[t, j] = h
            virtual[t, j] = virtual[t, j] + a
            physical[t, j] = physical[t, j] + s[t, j]
            gain_weighted[t, j] = gain_weighted[t, j] + a * gain[t, j]
            if started[t, j]:
                phase[t, j] = WALK
            if reached[t, j]:
                phase[t, j] = TURN


@dataclass(frozen=True)
class SlotRules:
    """The reset rule's geometry of ``n`` user slots, padded to one shape: each slot's
    edges ``(n, E, 7)`` as ``ax, ay, dx, dy, nx, ny, len2``, their two ends ``(n, E, 4)``
    as the rings give them, and its rule corners ``(n, W, 2)``, with the counts."""

    edges: FloatArray
    ends: FloatArray
    edge_count: IntArray
    rules: FloatArray
    rule_count: IntArray
    buffer: float

    @classmethod
    def of(cls, clearances: tuple[Clearance, ...]) -> SlotRules:
        n = len(clearances)
        e = max(len(c.edge_a) for c in clearances)
        w = max(1, max(len(c.rule_vertices) for c in clearances))
        edges, ends, rules = np.zeros((n, e, 7)), np.zeros((n, e, 4)), np.zeros((n, w, 2))
        for j, c in enumerate(clearances):
            m = len(c.edge_a)
            edges[j, :m] = np.column_stack([c.edge_a, c.edge_d, c.edge_n, c.edge_len2])
            ends[j, :m] = c.edge_ends
            rules[j, : len(c.rule_vertices)] = c.rule_vertices
        return cls(
            edges, ends,
            np.array([len(c.edge_a) for c in clearances], dtype=np.int64),
            rules,
            np.array([len(c.rule_vertices) for c in clearances], dtype=np.int64),
            clearances[0].buffer,
        )  # fmt: skip

    @property
    def arrays(self) -> tuple[FloatArray, FloatArray, IntArray, FloatArray, IntArray]:
        """The arrays in the order :func:`reset_rule` takes them."""
        return self.edges, self.ends, self.edge_count, self.rules, self.rule_count


@njit(nogil=True)
def reset_rule(
    x: FloatArray,
    y: FloatArray,
    h: FloatArray,
    moving: Any,
    edges: FloatArray,
    ends: FloatArray,
    edge_count: IntArray,
    rules: FloatArray,
    rule_count: IntArray,
    buffer: float,
) -> tuple[Any, int]:
    """:meth:`rdw_core.boundary.Clearance.reset_due_one` for the ``moving`` ones of poses
    ``(rows, n)``, user ``j`` in slot ``j``'s room: DUE, NOT_DUE (and every other user), or
    UNDECIDED where only the inside test is left and the point lies within rounding of an
    edge's line; and how many are not NOT_DUE (most steps, none)."""
    rows, n = x.shape
    out = np.zeros((rows, n), dtype=np.int8)
    count = 0
    for t in range(rows):
        for j in range(n):
            if not moving[t, j]:
                continue
            out[t, j] = code = _due_one(
                x[t, j], y[t, j], h[t, j], edges[j], ends[j], edge_count[j], rules[j],
                rule_count[j], buffer,
            )  # fmt: skip
            if code != NOT_DUE:
                count += 1
    return out, count


@njit(nogil=True)
def turn_in_place(
    ph: FloatArray, goal: FloatArray, phase: Any, in_reset: Any, max_turn: float
) -> tuple[Any, int]:
    """Users in RESET_TURN turn toward ``goal`` by at most ``max_turn``, in place, as
    :func:`rdw_sim.walker.turn_toward`, and wait once within 1e-9 rad of it; gives the
    trials whose users all wait (their reset is over), and how many."""
    rows, n = ph.shape
    over = np.zeros(rows, dtype=np.bool_)
    count = 0
    for t in range(rows):
        if not in_reset[t]:
            continue
        waiting = True
        for j in range(n):
            if phase[t, j] == RESET_TURN:
                diff = _wrap(goal[t, j] - ph[t, j])
                turn = _clip(diff, -max_turn, max_turn)
                ph[t, j] = ph[t, j] + turn
                if abs(diff - turn) <= 1e-9:
                    phase[t, j] = RESET_WAIT
            waiting = waiting and phase[t, j] == RESET_WAIT
        if waiting:
            over[t] = True
            count += 1
    return over, count


@njit(nogil=True)
def finishing(live: Any, in_reset: Any, virtual: FloatArray, distance: float) -> tuple[Any, int]:
    """Live trials out of a reset in which every user has walked more than ``distance``
    virtual metres, and how many."""
    rows, n = virtual.shape
    done = np.zeros(rows, dtype=np.bool_)
    count = 0
    for t in range(rows):
        if live[t] and not in_reset[t]:
            beyond = True
            for j in range(n):
                beyond = beyond and virtual[t, j] > distance
            if beyond:
                done[t] = True
                count += 1
    return done, count


@njit(inline="always")
def _due_one(
    x: float,
    y: float,
    heading: float,
    edges: FloatArray,
    ends: FloatArray,
    edge_count: int,
    rules: FloatArray,
    rule_count: int,
    b: float,
) -> int:
    hx, hy = math.cos(heading), math.sin(heading)
    for i in range(edge_count):
        px, py = x - edges[i, 0], y - edges[i, 1]
        nx, ny = edges[i, 4], edges[i, 5]
        dist = px * nx + py * ny
        if -1e-9 <= dist <= b and hx * nx + hy * ny < 0.0:
            u = (px * edges[i, 2] + py * edges[i, 3]) / edges[i, 6]
            if 0.0 <= u <= 1.0:
                return DUE
    for i in range(rule_count):
        vx, vy = rules[i, 0] - x, rules[i, 1] - y
        r = math.sqrt(vx * vx + vy * vy)
        if r <= b and (vx * hx + vy * hy) / _maximum(r, 1e-12) > COS_VERTEX_RULE:
            return DUE
    # Inside: even-odd crossings of a ray toward +x, as Clearance.inside_one counts them.
    crossings = False
    for i in range(edge_count):
        ax, ay, bx, by = ends[i, 0], ends[i, 1], ends[i, 2], ends[i, 3]
        if ay == y and ax == x:
            return NOT_DUE  # a vertex
        if (ay > y) != (by > y):
            left, right = (bx - ax) * (y - ay), (by - ay) * (x - ax)
            side = left - right
            if abs(side) <= ORIENTATION_ERROR * (abs(left) + abs(right)):
                return UNDECIDED
            if (side > 0.0) == (by > ay):
                crossings = not crossings
        elif ay == y == by and min(ax, bx) <= x <= max(ax, bx):
            return NOT_DUE  # on a horizontal edge
    return NOT_DUE if crossings else DUE
