"""Sec. 3.2: where a user can be sent so that they arrive exactly ``T`` seconds after a reset.

From ``p`` the user may face any heading. A point at displacement ``s``:

- ``S_near <= s <= S_max`` (``S_near = vT / g_max``, ``S_max = vT / g_min``): walk straight
  with ``g_t = vT / s``;
- ``S_min <= s < S_near`` (``S_min = 2R sin(S_near / 2R)``): walk an arc of length
  ``S_near`` at ``g_max`` whose radius ``R'`` solves ``2R' sin(S_near / 2R') = s``.

Each candidate path must stay clear of a reset for its whole length; arcs are tried on the
left, then on the right.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from rdw_core import libm
from rdw_core.boundary import Clearance, ClearanceStack
from rdw_core.contact import contact_distance, traced
from rdw_core.params import ControllerParams, FloatArray
from rdw_core.space import PhysicalSpace

BoolArray = npt.NDArray[np.bool_]

ITERATIONS = 12  # Newton steps of the half-angle solve


@dataclass(frozen=True)
class Reach:
    """Per query point ``(M,)``: whether it is reachable at time ``T`` and how.

    ``heading`` is the reset heading, ``curvature`` the signed curvature and ``gain`` the
    translation gain to hold for the segment; they are ``nan`` where ``reachable`` is False.
    """

    reachable: BoolArray
    heading: FloatArray
    curvature: FloatArray
    gain: FloatArray


def solve_half_angle(ratio: FloatArray, upper: FloatArray | float) -> FloatArray:
    """Solve ``sin(x) / x = ratio`` for ``x`` in ``(0, upper]``, elementwise.

    ``sin(x) / x`` falls monotonically on ``(0, pi]`` (``upper`` must be at most ``pi``), so
    Newton's method from the series guess ``sqrt(6 (1 - ratio))``, kept inside a shrinking
    bracket, converges in a handful of steps; bisection takes over where Newton would leave
    the bracket.
    """
    ratio = np.asarray(ratio, dtype=np.float64)
    hi = np.broadcast_to(np.asarray(upper, dtype=np.float64), ratio.shape)
    # Imported here, not at the top: numba costs half a second to import.
    from rdw_core.reach_kernel import half_angles

    flat = half_angles(np.ascontiguousarray(ratio).ravel(), np.ascontiguousarray(hi).ravel())
    return np.asarray(flat.reshape(ratio.shape))


def solve_half_angle_reference(ratio: FloatArray, upper: FloatArray | float) -> FloatArray:
    """:func:`solve_half_angle` in numpy, over whole arrays: the reference the compiled
    loop (:mod:`rdw_core.reach_kernel`) is tested against.

    ``sin(x) / x`` falls monotonically on ``(0, pi]`` (``upper`` must be at most ``pi``), so
    Newton's method from the series guess ``sqrt(6 (1 - ratio))``, kept inside a shrinking
    bracket, converges in a handful of steps; bisection takes over where Newton would leave
    the bracket.
    """
    ratio = np.asarray(ratio, dtype=np.float64)
    lo = np.zeros_like(ratio)
    hi = np.broadcast_to(np.asarray(upper, dtype=np.float64), ratio.shape).copy()
    x = np.clip(np.sqrt(6.0 * np.clip(1.0 - ratio, 0.0, None)), 1e-9, hi)
    for _ in range(ITERATIONS):
        sx, cx = libm.sin(x), libm.cos(x)
        f = sx / x - ratio
        lo = np.where(f > 0, x, lo)  # sinc(x) still above ratio: the root lies further out
        hi = np.where(f > 0, hi, x)
        slope = (x * cx - sx) / (x * x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = x - f / slope
        inside = (step >= lo) & (step <= hi)
        x = np.where(inside, step, 0.5 * (lo + hi))
    return np.asarray(x)


def displacement_window(
    duration: FloatArray, speed: FloatArray, params: ControllerParams
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(S_near, S_min, S_max, x_max)`` for time ``duration`` at virtual ``speed``: a point
    can be reached only at a displacement in ``[S_min, S_max]``. ``x_max`` is the largest
    half-angle an arc may turn (at most ``pi``, where the chord stops shrinking)."""
    s_near = speed * duration / params.gain_t_max
    s_max = speed * duration / params.gain_t_min
    x_max = np.minimum(s_near / (2.0 * params.min_radius), np.pi)
    s_min = s_near * libm.sinc(x_max / np.pi)
    return s_near, s_min, s_max, x_max


def reachable(
    space: PhysicalSpace,
    origin: Any,
    duration: float,
    speed: float,
    params: ControllerParams,
    points: Any,
) -> Reach:
    """Which of ``points`` ``(M, 2)`` the user at ``origin`` can reach at time ``duration``.

    ``speed`` is the user's virtual walking speed in m/s.
    """
    q = np.asarray(points, dtype=np.float64).reshape(1, -1, 2)
    o = np.asarray(origin, dtype=np.float64).reshape(1, 2)
    r = reachable_many(
        space.clearance(params.buffer), o, np.array([duration]), np.array([speed]), params, q
    )
    return Reach(r.reachable[0], r.heading[0], r.curvature[0], r.gain[0])


def reachable_many(
    clearance: Clearance | ClearanceStack,
    origins: FloatArray,
    durations: FloatArray,
    speeds: FloatArray,
    params: ControllerParams,
    points: FloatArray,
) -> Reach:
    """:func:`reachable` for ``G`` users at once: ``origins`` ``(G, 2)``, ``durations`` and
    ``speeds`` ``(G,)``, ``points`` ``(G, M, 2)``; the result's arrays are ``(G, M)``.

    With a :class:`ClearanceStack`, user ``g`` lives in the stack's space ``g``. The exact
    solver runs compiled (:mod:`rdw_core.reach_kernel`), the paper's discrete one in numpy.
    """
    if params.reach_solver != "exact":
        return reachable_many_reference(clearance, origins, durations, speeds, params, points)
    g = points.shape[0]
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(g, 2)
    if isinstance(clearance, ClearanceStack):
        group = np.arange(g, dtype=np.intp)
    else:
        group = np.zeros(g, dtype=np.intp)
    inside = np.asarray(clearance.inside(origins[:, 0:1], origins[:, 1:2])).reshape(g)
    from rdw_core.reach_kernel import reach_candidates, reach_results  # numba: on first use

    kind, s, chord, half, s_near, gain_vt, px, py, ph, pk, pg = reach_candidates(
        origins,
        np.ascontiguousarray(durations, dtype=np.float64).reshape(g),
        np.ascontiguousarray(speeds, dtype=np.float64).reshape(g),
        np.ascontiguousarray(points, dtype=np.float64),
        group, params.gain_t_min, params.gain_t_max, params.min_radius,
    )  # fmt: skip
    hit, due = traced(clearance, px, py, ph, pk, pg)
    ok, heading, curvature, gain = reach_results(
        kind, s, chord, half, s_near, gain_vt, hit, due,
        np.ascontiguousarray(inside, dtype=np.bool_), params.gain_t_max,
    )  # fmt: skip
    return Reach(ok, heading, curvature, gain)


def reachable_many_reference(
    clearance: Clearance | ClearanceStack,
    origins: FloatArray,
    durations: FloatArray,
    speeds: FloatArray,
    params: ControllerParams,
    points: FloatArray,
) -> Reach:
    """:func:`reachable_many` in numpy, over whole arrays: the reference the compiled loop
    is tested against, and the discrete solver's path."""
    g, m = points.shape[0], points.shape[1]
    t = np.asarray(durations, dtype=np.float64).reshape(g, 1)
    v = np.asarray(speeds, dtype=np.float64).reshape(g, 1)
    valid = np.isfinite(t) & (t > 0) & np.isfinite(v) & (v > 0)
    t = np.where(valid, t, 0.0)
    v = np.where(valid, v, 1.0)
    px = origins[:, 0:1]
    py = origins[:, 1:2]
    dx = points[..., 0] - px
    dy = points[..., 1] - py
    s = np.hypot(dx, dy)
    chord_dir = libm.arctan2(dy, dx)
    s_near, s_min, s_max, x_max = displacement_window(t, v, params)

    live = valid & (s > 0)
    straight = live & (s >= s_near) & (s <= s_max)
    arc = live & (s >= s_min) & (s < s_near)

    with np.errstate(divide="ignore", invalid="ignore"):
        if params.reach_solver == "exact":
            half = solve_half_angle_reference(np.where(arc, s / s_near, 1.0), x_max)
        else:
            half = _discrete_half_angle(s, s_near, params)
        curv = np.where(arc, 2.0 * half / s_near, 0.0)  # 1/R' with R' = S_near / (2x)
        straight_gain = v * t / s

    heading = np.concatenate([chord_dir, chord_dir - half, chord_dir + half], axis=1)
    kappa = np.concatenate([np.zeros_like(curv), curv, -curv], axis=1)
    arc_len = np.broadcast_to(s_near, s.shape)
    length = np.concatenate([s, arc_len, arc_len], axis=1)
    viable = np.concatenate([straight, arc, arc], axis=1)
    clear = _stays_clear(clearance, px, py, heading, kappa, length, viable)
    ok_straight = straight & clear[:, :m]
    ok_left = arc & clear[:, m : 2 * m]
    ok_right = arc & clear[:, 2 * m :] & ~ok_left
    ok = ok_straight | ok_left | ok_right

    nan = np.nan
    out_heading = np.select(
        [ok_straight, ok_left, ok_right], [chord_dir, chord_dir - half, chord_dir + half], nan
    )
    out_curv = np.select([ok_straight, ok_left, ok_right], [0.0, curv, -curv], nan)
    out_gain = np.select(
        [ok_straight, ok_left | ok_right], [straight_gain, np.full_like(s, params.gain_t_max)], nan
    )
    return Reach(ok, np.mod(out_heading, 2 * np.pi), out_curv, out_gain)


def _stays_clear(
    clearance: Clearance | ClearanceStack,
    px: FloatArray,
    py: FloatArray,
    heading: FloatArray,
    kappa: FloatArray,
    length: FloatArray,
    viable: BoolArray,
) -> BoolArray:
    """Which candidate paths ``(G, C)`` go their whole ``length`` before a reset is due.

    Only the ``viable`` candidates are traced, packed to the left.
    """
    width = int(viable.sum(axis=1).max())
    clear = np.zeros_like(viable)
    if width:
        order = np.argsort(~viable, axis=1, kind="stable")[:, :width]
        traced = np.take_along_axis(viable, order, axis=1)
        hit = contact_distance(
            clearance,
            px,
            py,
            np.take_along_axis(heading, order, axis=1),
            np.where(traced, np.take_along_axis(kappa, order, axis=1), 0.0),
        )
        np.put_along_axis(
            clear, order, traced & (hit >= np.take_along_axis(length, order, axis=1)), axis=1
        )
    return clear


def _discrete_half_angle(s: FloatArray, s_near: FloatArray, params: ControllerParams) -> FloatArray:
    """The paper's approximation: the candidate radius ``r_i`` whose chord is closest to ``s``.

    ``s`` is ``(G, M)`` and ``s_near`` ``(G, 1)``; radii bent past half a turn are skipped.
    """
    radii = np.unique(1.0 / np.abs(params.curvatures[:-1]))
    halves = s_near[..., None] / (2.0 * radii)  # (G, 1, K)
    chords = np.where(halves <= np.pi, s_near[..., None] * libm.sinc(halves / np.pi), np.inf)
    pick = np.argmin(np.abs(chords - s[..., None]), axis=-1)
    return np.asarray(
        np.take_along_axis(
            np.broadcast_to(halves, s.shape + halves.shape[-1:]), pick[..., None], axis=-1
        )[..., 0]
    )
