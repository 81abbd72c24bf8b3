"""The comparison methods' compiled loops: DAPF's rectangle search and SRL's layers.

Apart from the methods that use them, and imported by those on first use (numba costs
half a second to import, which processes that never run DAPF or SRL should not pay).
"""

from __future__ import annotations

import math

import numpy as np

from rdw_core.compiled import njit
from rdw_core.params import FloatArray
from rdw_sim.methods.base import IndexArray


@njit(nogil=True)
def widest_rectangles(
    corner_x: FloatArray, corner_y: FloatArray, corners: IndexArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, IndexArray, FloatArray, FloatArray]:
    """DAPF's rectangle search (DynamicAPF_Redirector.cs:227-287) for points ``(rows, n)``.

    User ``u``'s room has ``corners[u]`` corners, sorted by x, in ``corner_x[u]`` and
    ``corner_y[u]``. Over pairs ``l < r`` that straddle the point in x (``x_l <= x <=
    x_r``), ``up`` and ``down`` are the nearest y offsets at or above and below it among
    corners ``l..r``; the pair with both has area ``(up - down) (x_r - x_l)``, and the
    largest wins, the last of equals in the order of ``(l, r)``.

    Gives the area (-1 where no pair has both), ``l``, ``r`` and their ``up`` and ``down``.
    A pass over ``r`` per ``l`` keeps the running nearest ones, so no V x V table is built.
    """
    rows, n = x.shape
    best = np.full((rows, n), -1.0)
    pair = np.zeros((rows, n, 2), dtype=np.int64)
    up_best = np.full((rows, n), np.inf)
    down_best = np.full((rows, n), -np.inf)
    for t in range(rows):
        for u in range(n):
            px, py = x[t, u], y[t, u]
            if math.isnan(px) or math.isnan(py):
                continue  # no pair straddles it (the reference's comparisons all fail)
            for lo in range(corners[u]):
                if corner_x[u, lo] - px > 0:
                    break  # sorted by x: no later corner lies left of the point
                up, down = np.inf, -np.inf
                for hi in range(lo, corners[u]):
                    dy = corner_y[u, hi] - py
                    if dy >= 0:
                        up = min(up, dy)
                    else:
                        down = max(down, dy)
                    if hi == lo or corner_x[u, hi] - px < 0:
                        continue
                    if up < np.inf and down > -np.inf:
                        area = (up - down) * (corner_x[u, hi] - corner_x[u, lo])
                        if area >= best[t, u]:
                            best[t, u] = area
                            pair[t, u, 0], pair[t, u, 1] = lo, hi
                            up_best[t, u], down_best[t, u] = up, down
    return best, pair, up_best, down_best


@njit()
def tanh_layer(h: FloatArray, w: FloatArray, b: FloatArray) -> FloatArray:
    """``tanh(h @ w + b)`` for ``h`` (rows, in), each sum taken in the order of ``in``.

    Not numpy's ``@``: BLAS picks its kernel, and with it the order of the sums, by the CPU,
    and one bit of difference in an action changes the trial (see rdw_core/libm.py).
    """
    rows, n_in = h.shape
    n_out = w.shape[1]
    out = np.empty((rows, n_out))
    for r in range(rows):
        for j in range(n_out):
            acc = 0.0
            for i in range(n_in):
                acc += h[r, i] * w[i, j]
            out[r, j] = math.tanh(acc + b[j])
    return out
