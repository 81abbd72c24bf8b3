"""The contact kernel compiled: one loop per pose over the edges and reflex corners.

:func:`rdw_core.contact.contact_distance_reference` is the same computation in numpy, over
arrays of shape (poses, edges); it stays the reference this kernel is tested against. The
numpy form allocates a dozen temporaries of that shape per call, which made it most of the
controller's time at a common reset; here each pose's edges are visited once, in registers.
The formulas and their order of operations are the reference's, so the two agree to the
last bit on the paths tested (tests/test_contact_kernel.py).

Compiled by numba on first use and cached beside this file (or in ``NUMBA_CACHE_DIR``), so
a process pays the compile (about a second) only when no cache is there yet; where no
cache folder is writable at all, each process compiles in memory instead.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rdw_core.compiled import njit
from rdw_core.params import FloatArray

# rdw_core/tolerances.py's values, written here again (a test holds the two equal): numba
# compiles constants into the kernel and keys its disk cache on this file alone, so an
# edit there would otherwise leave the cached kernel on the old values.
TINY_CURVATURE = 1e-12
AT_START = 1e-9

_TWO_PI = 2.0 * math.pi


@njit(inline="always")
def _arc_length(k: float, qx: float, qy: float) -> float:
    if abs(qx) <= AT_START and abs(qy) <= AT_START:
        return 0.0  # the pose itself, a rounding's width behind: not a whole turn later
    ak = abs(k)
    if ak > TINY_CURVATURE:
        phi = math.atan2(ak * qx, 1.0 - k * qy) % _TWO_PI
        return phi / ak
    return qx if qx >= 0.0 else math.inf


@njit(nogil=True)
def contact_lengths(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    curvature: FloatArray,
    group: Any,
    edge_ax: FloatArray,
    edge_ay: FloatArray,
    edge_dx: FloatArray,
    edge_dy: FloatArray,
    edge_nx: FloatArray,
    edge_ny: FloatArray,
    edge_len2: FloatArray,
    edge_count: Any,
    reflex_x: FloatArray,
    reflex_y: FloatArray,
    reflex_count: Any,
    b: float,
) -> tuple[FloatArray, Any]:
    """Per pose: the first arc length where a reset is due, and whether it is due at once.

    Geometry arrays are ``(G, E)`` and ``(G, R)``, pose ``i`` in room ``group[i]`` using its
    first ``edge_count[g]`` edges and ``reflex_count[g]`` corners.
    """
    n = x.shape[0]
    out = np.empty(n)
    due = np.zeros(n, dtype=np.bool_)
    bb = b * b
    for i in range(n):
        g = group[i]
        k = curvature[i]
        c = math.cos(heading[i])
        s = math.sin(heading[i])
        px = x[i]
        py = y[i]
        abs_k = abs(k)
        curved = abs_k > TINY_CURVATURE
        inv = 1.0 / abs_k if curved else 0.0
        side = inv if k >= 0.0 else -inv
        best = math.inf
        hit_due = False
        for j in range(edge_count[g]):
            rx = edge_ax[g, j] - px
            ry = edge_ay[g, j] - py
            ex = rx * c + ry * s
            ey = ry * c - rx * s
            dx = edge_dx[g, j] * c + edge_dy[g, j] * s
            dy = edge_dy[g, j] * c - edge_dx[g, j] * s
            nx = edge_nx[g, j] * c + edge_ny[g, j] * s
            ny = edge_ny[g, j] * c - edge_nx[g, j] * s
            len2 = edge_len2[g, j]
            start_band = -(ex * nx + ey * ny)
            start_foot = -(ex * dx + ey * dy) / len2
            if start_band >= -1e-12 and start_band <= b and 0.0 <= start_foot <= 1.0 and nx < 0.0:
                hit_due = True
            # Entry through the inner offset segment (the reference's one root).
            ox = ex + b * nx
            oy = ey + b * ny
            qa = k * len2
            qb = k * (2.0 * (ox * dx + oy * dy)) - 2.0 * dy
            qc = k * (ox * ox + oy * oy) - 2.0 * oy
            disc = qb * qb - (4.0 * k) * len2 * qc
            if disc >= 0.0:
                root = math.sqrt(disc)
                half = -0.5 * (qb + root) if qb >= 0.0 else -0.5 * (qb - root)
                u = half / qa if qb >= 0.0 else qc / half
                if 0.0 <= u <= 1.0:
                    best = min(best, _arc_length(k, ox + u * dx, oy + u * dy))
            # Turning back toward the edge while inside its band.
            if curved:
                tx = inv * nx
                ty = side + inv * ny
                band = (tx - ex) * nx + (ty - ey) * ny
                foot = ((tx - ex) * dx + (ty - ey) * dy) / len2
                if 0.0 <= band <= b and 0.0 <= foot <= 1.0:
                    best = min(best, _arc_length(k, tx, ty))
        for j in range(reflex_count[g]):
            rx = reflex_x[g, j] - px
            ry = reflex_y[g, j] - py
            vx = rx * c + ry * s
            vy = ry * c - rx * s
            wx = k * vx
            wy = k * vy - 1.0
            wn = math.hypot(wx, wy)
            h = (vx * wx + vy * wy - 0.5 * k * (vx * vx + vy * vy - bb)) / wn
            m2 = bb - h * h
            if m2 >= 0.0:
                m = math.sqrt(m2)
                qx = vx - (h * wx - m * wy) / wn
                qy = vy - (h * wy + m * wx) / wn
                best = min(best, _arc_length(k, qx, qy))
            if vx * vx + vy * vy <= bb and vx > 0.0:
                hit_due = True
        out[i] = best
        due[i] = hit_due
    return out, due


def compile_now() -> None:
    """Compile (or load from the cache) the kernel before the first real query: a service
    calls this at start so that no player's reset waits for the compiler."""
    one = np.zeros(1)
    geo = np.zeros((1, 1))
    count = np.ones(1, dtype=np.intp)
    contact_lengths(
        one, one, one, one, np.zeros(1, dtype=np.intp),
        geo, geo, geo + 1.0, geo, geo, geo + 1.0, geo + 1.0, count, geo, geo, count, 0.1,
    )  # fmt: skip
