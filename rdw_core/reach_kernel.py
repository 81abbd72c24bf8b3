"""Sec. 3.2 compiled: which points a user can reach at time ``T``, and the half-angle solve.

:func:`rdw_core.reach.reachable_many_reference` and
:func:`~rdw_core.reach.solve_half_angle_reference` are the same computations in numpy over
whole arrays; they stay the references these loops are tested against, bit for bit
(tests/test_reach.py). In numpy a query was some sixty calls on arrays of a few dozen
elements (each of the solve's twelve iterations ten of them), most of the controller's
time at a common reset after the contact kernel's own.

Compiled by numba on first use and cached, as :mod:`rdw_core.contact_kernel` is.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rdw_core.compiled import njit
from rdw_core.params import FloatArray

ITERATIONS = 12  # rdw_core.reach's (a test holds the two equal)
_TWO_PI = 2.0 * math.pi


@njit(inline="always")
def _maximum(a: float, b: float) -> float:
    return a if (a > b or a != a) else b  # np.maximum: a NaN wins, a tie (+0, -0) gives b


@njit(inline="always")
def _minimum(a: float, b: float) -> float:
    return a if (a < b or a != a) else b  # np.minimum: a NaN wins, a tie (+0, -0) gives b


@njit(nogil=True)
def half_angles(ratio: FloatArray, upper: FloatArray) -> FloatArray:
    """``x`` in ``(0, upper]`` with ``sin(x) / x = ratio``, for flat arrays of one length."""
    out = np.empty(ratio.shape[0])
    for i in range(ratio.shape[0]):
        out[i] = _half_angle(ratio[i], upper[i])
    return out


@njit(inline="always")
def _half_angle(r: float, hi: float) -> float:
    lo = 0.0
    x = _minimum(_maximum(math.sqrt(6.0 * _maximum(1.0 - r, 0.0)), 1e-9), hi)
    for _ in range(ITERATIONS):
        sx, cx = math.sin(x), math.cos(x)
        f = sx / x - r
        if f > 0:
            lo = x  # sinc(x) still above ratio: the root lies further out
        else:
            hi = x
        slope = (x * cx - sx) / (x * x)
        step = x - f / slope
        x = step if (step >= lo and step <= hi) else 0.5 * (lo + hi)
    return float(x)


@njit(inline="always")
def _sinc(z: float) -> float:
    # rdw_core.libm.sinc (numpy's formula): sin(pi z) / (pi z), eps at 0.
    y = math.pi * z
    if y == 0:
        y = 2.220446049250313e-16
    return math.sin(y) / y


@njit(nogil=True)
def reach_candidates(
    origins: FloatArray, durations: FloatArray, speeds: FloatArray, points: FloatArray,
    group: Any, gain_t_min: float, gain_t_max: float, min_radius: float,
) -> tuple[Any, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
           FloatArray, FloatArray, FloatArray, Any]:  # fmt: skip
    """The first half of :func:`rdw_core.reach.reachable_many_reference` with the exact
    solver, per point: ``origins`` ``(G, 2)``, ``durations`` and ``speeds`` ``(G,)``,
    ``points`` ``(G, M, 2)``, user ``g`` in room ``group[g]``. Gives each point's kind (0
    out of reach, 1 a straight walk, 2 an arc), displacement, chord direction and half
    angle, each user's ``S_near`` and ``v T``, and the candidate paths to trace (straight,
    then the arc on the left and on the right), as the contact kernel takes them.

    The tracing is the caller's (:func:`rdw_core.contact_kernel.contact_lengths`), not
    called from here: numba keys a cached loop on its own file alone, so a loop calling
    into another file's would keep that one's old code after an edit there."""
    g_n, m_n = points.shape[0], points.shape[1]
    s = np.empty((g_n, m_n))
    chord = np.empty((g_n, m_n))
    half = np.zeros((g_n, m_n))
    kind = np.zeros((g_n, m_n), dtype=np.int8)
    s_near = np.empty(g_n)
    gain_vt = np.empty(g_n)
    paths = 0
    for g in range(g_n):
        t, v = durations[g], speeds[g]
        valid = math.isfinite(t) and t > 0 and math.isfinite(v) and v > 0
        if not valid:
            t, v = 0.0, 1.0
        near = v * t / gain_t_max
        far = v * t / gain_t_min
        x_max = _minimum(near / (2.0 * min_radius), math.pi)
        closest = near * _sinc(x_max / math.pi)
        s_near[g], gain_vt[g] = near, v * t
        for m in range(m_n):
            dx, dy = points[g, m, 0] - origins[g, 0], points[g, m, 1] - origins[g, 1]
            d = math.hypot(dx, dy)
            s[g, m], chord[g, m] = d, math.atan2(dy, dx)
            if not (valid and d > 0):
                continue
            if near <= d <= far:
                kind[g, m] = 1
                paths += 1
            elif closest <= d < near:
                kind[g, m] = 2
                paths += 2
                half[g, m] = _half_angle(d / near, x_max)
    px, py, ph, pk = np.empty(paths), np.empty(paths), np.empty(paths), np.empty(paths)
    pg = np.empty(paths, dtype=np.intp)
    i = 0
    for g in range(g_n):
        for m in range(m_n):
            if kind[g, m] == 0:
                continue
            for side in range(1 if kind[g, m] == 1 else 2):
                px[i], py[i], pg[i] = origins[g, 0], origins[g, 1], group[g]
                if kind[g, m] == 1:
                    ph[i], pk[i] = chord[g, m], 0.0
                else:
                    k = 2.0 * half[g, m] / s_near[g]
                    ph[i] = chord[g, m] - half[g, m] if side == 0 else chord[g, m] + half[g, m]
                    pk[i] = k if side == 0 else -k
                i += 1
    return kind, s, chord, half, s_near, gain_vt, px, py, ph, pk, pg


@njit(nogil=True)
def reach_results(
    kind: Any, s: FloatArray, chord: FloatArray, half: FloatArray, s_near: FloatArray,
    gain_vt: FloatArray, hit: FloatArray, due: Any, inside: Any, gain_t_max: float,
) -> tuple[Any, FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """The second half: with each candidate's traced ``hit`` length and ``due`` flag (in
    :func:`reach_candidates`' order) and the origins' ``inside`` test, the first of
    straight, left and right arc that stays clear. Gives reachable, heading (in ``[0, 2
    pi)``), curvature and gain ``(G, M)``."""
    g_n, m_n = s.shape
    ok = np.zeros((g_n, m_n), dtype=np.bool_)
    heading = np.full((g_n, m_n), np.nan)
    curvature = np.full((g_n, m_n), np.nan)
    gain = np.full((g_n, m_n), np.nan)
    i = 0
    for g in range(g_n):
        for m in range(m_n):
            if kind[g, m] == 0:
                continue
            if kind[g, m] == 1:
                length = 0.0 if due[i] or not inside[g] else hit[i]
                i += 1
                if length >= s[g, m]:
                    ok[g, m] = True
                    heading[g, m] = chord[g, m] % _TWO_PI
                    curvature[g, m] = 0.0
                    gain[g, m] = gain_vt[g] / s[g, m]
                continue
            k = 2.0 * half[g, m] / s_near[g]
            for side in range(2):
                length = 0.0 if due[i] or not inside[g] else hit[i]
                i += 1
                if not ok[g, m] and length >= s_near[g]:
                    ok[g, m] = True
                    turn = chord[g, m] - half[g, m] if side == 0 else chord[g, m] + half[g, m]
                    heading[g, m] = turn % _TWO_PI
                    curvature[g, m] = k if side == 0 else -k
                    gain[g, m] = gain_t_max
    return ok, heading, curvature, gain


def compile_now() -> None:
    """Compile (or load from the cache) both loops for the types the controller gives them,
    before the first real query: a service's decision workers call this at start (as they
    do :func:`rdw_core.contact_kernel.compile_now`), so no player's reset waits for it."""
    one, pair = np.zeros(1), np.zeros((1, 2))
    kind, s, chord, half, s_near, gain_vt, *_ = reach_candidates(
        pair, one + 1.0, one + 1.0, np.zeros((1, 1, 2)), np.zeros(1, dtype=np.intp),
        0.86, 1.26, 7.5,
    )  # fmt: skip
    reach_results(
        kind, s, chord, half, s_near, gain_vt, np.zeros(0), np.zeros(0, dtype=np.bool_),
        np.ones(1, dtype=np.bool_), 1.26,
    )  # fmt: skip
    half_angles(one + 0.5, one + 1.0)
