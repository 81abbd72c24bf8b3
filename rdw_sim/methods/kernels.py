"""The comparison methods' compiled loops: the steer-to rule and its S2C and S2O targets,
DAPF's rectangle search and SRL's layers.

The steering loops do the arithmetic of their numpy reference in :mod:`rdw_sim.methods.
steer_to` in the same order, element by element (the C library's trigonometry, as
:mod:`rdw_core.libm`'s), so the two agree to the last bit; tests/test_baselines.py holds
them to each other. A single trial's step in numpy was a few dozen calls on arrays of one
element, nearly all of it numpy's cost per call.

Apart from the methods that use them, and imported by those on first use (numba costs
half a second to import, which processes that never run DAPF or SRL should not pay).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from rdw_core.compiled import njit
from rdw_core.params import FloatArray

IndexArray = npt.NDArray[np.intp]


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


_PI, _TWO_PI = math.pi, 2.0 * math.pi
_DEGREES, _RADIANS = 180.0 / math.pi, math.pi / 180.0  # np.degrees and np.radians multiply
WALKING_SPEED = 0.2  # rdw_sim.methods.forces' values (a test holds them equal)
ROTATING_RATE = 15.0 * math.pi / 180.0
WALK = 1


@njit(inline="always")
def _signed_bearing(vx: float, vy: float, heading: float) -> float:
    if vx == 0 and vy == 0:
        return 0.0  # Unity's Vector3.Angle of a zero vector
    return (math.atan2(vy, vx) - heading + _PI) % _TWO_PI - _PI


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
    # there would leave the cached loop on its old code. np.clip with scalar bounds: a NaN
    # stays NaN, and a value equal to a bound (+0 at -0, say) is kept as it is.
    return lo if value < lo else (hi if value > hi else value)


@njit(nogil=True)
def steer_to(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    turn_step: FloatArray,
    walk_advance: FloatArray,
    live: Any,
    phase: Any,
    last_rotation: FloatArray,
    tx: FloatArray,
    ty: FloatArray,
    gain_r_min: float,
    gain_r_max: float,
    min_radius: float,
    dt: float,
) -> FloatArray:
    """:meth:`rdw_sim.methods.steer_to.SteerTo.steer` toward targets ``(tx, ty)``: the
    physical rotation, with ``last_rotation`` updated in place for moving users."""
    rows, n = px.shape
    out = np.empty((rows, n))
    k_hi = 1.0 / min_radius
    for t in range(rows):
        for j in range(n):
            dx, dy = tx[t, j] - px[t, j], ty[t, j] - py[t, j]
            bearing = _signed_bearing(dx, dy, ph[t, j])
            dist = math.hypot(dx, dy)
            steer_dir = 1.0 if bearing > 0 else -1.0
            turn = -(turn_step[t, j] * _DEGREES)
            if turn * steer_dir < 0:
                r = abs(turn * gain_r_min - 1.0)
            else:
                r = abs(turn * gain_r_max - 1.0)
            proposed = steer_dir * r
            off = abs(bearing) * _DEGREES
            if off <= 45.0:
                proposed = proposed * math.sin(90.0 * off / 45.0 * _RADIANS)
            if dist <= 1.25:
                proposed = proposed * dist / 1.25
            final = 0.875 * last_rotation[t, j] + 0.125 * proposed
            if live[t] and phase[t, j] <= WALK:
                last_rotation[t, j] = final
            step = walk_advance[t, j]
            by_curvature = 0.0
            if step / dt > WALKING_SPEED:
                by_curvature = _clip(steer_dir / min_radius, -k_hi, k_hi) * step
            g = _clip(1.0 + final / _maximum(0.001, turn), gain_r_min, gain_r_max)
            by_rotation = 0.0
            if abs(turn_step[t, j]) / dt >= ROTATING_RATE:
                by_rotation = turn_step[t, j] * (1.0 / g - 1.0)
            out[t, j] = by_rotation if abs(by_rotation) > abs(by_curvature) else by_curvature
    return out


@njit(nogil=True)
def s2c_targets(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    live: Any,
    phase: Any,
    cx: FloatArray,
    cy: FloatArray,
    has_temp: Any,
    temp_x: FloatArray,
    temp_y: FloatArray,
    behind: float,
    temp_distance: float,
) -> tuple[FloatArray, FloatArray]:
    """:meth:`rdw_sim.methods.steer_to.S2C.pick_target`, the temporary targets updated in
    place; ``cx`` and ``cy`` are ``(n,)``."""
    rows, n = px.shape
    out_x, out_y = np.empty((rows, n)), np.empty((rows, n))
    for t in range(rows):
        for j in range(n):
            x, y, h = px[t, j], py[t, j], ph[t, j]
            bearing = _signed_bearing(cx[j] - x, cy[j] - y, h)
            is_behind = abs(bearing) >= behind
            moving = live[t] and phase[t, j] <= WALK
            side = (1.0 if bearing > 0 else -1.0) * (_PI / 2)
            if moving and is_behind and not has_temp[t, j]:
                temp_x[t, j] = x + temp_distance * math.cos(h + side)
                temp_y[t, j] = y + temp_distance * math.sin(h + side)
            if moving:
                has_temp[t, j] = is_behind
            use = is_behind and has_temp[t, j]
            out_x[t, j] = temp_x[t, j] if use else cx[j]
            out_y[t, j] = temp_y[t, j] if use else cy[j]
    return out_x, out_y


@njit(nogil=True)
def s2o_targets(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    radius: FloatArray,
    inside_angle: float,
) -> tuple[FloatArray, FloatArray]:
    """:meth:`rdw_sim.methods.steer_to.S2O.pick_target`; ``cx``, ``cy`` and ``radius`` are
    ``(n,)``."""
    rows, n = px.shape
    out_x, out_y = np.empty((rows, n)), np.empty((rows, n))
    for t in range(rows):
        for j in range(n):
            x, y, h, rad = px[t, j], py[t, j], ph[t, j], radius[j]
            ox, oy = x - cx[j], y - cy[j]
            d = math.hypot(ox, oy)
            safe = d if d > 0 else 1.0
            ux, uy = ox / safe, oy / safe
            alpha = inside_angle if d < rad else math.acos(_clip(rad / safe, -1.0, 1.0))
            c, s = math.cos(-alpha), math.sin(-alpha)
            x1 = cx[j] + rad * (c * ux - s * uy)
            y1 = cy[j] + rad * (s * ux + c * uy)
            off1 = abs(_signed_bearing(x1 - x, y1 - y, h))
            c, s = math.cos(alpha), math.sin(alpha)
            x2 = cx[j] + rad * (c * ux - s * uy)
            y2 = cy[j] + rad * (s * ux + c * uy)
            off2 = abs(_signed_bearing(x2 - x, y2 - y, h))
            first = off1 <= off2
            out_x[t, j] = x1 if first else x2
            out_y[t, j] = y1 if first else y2
    return out_x, out_y


_TINY = 1e-12  # rdw_sim.methods.forces' floor of a squared distance


@njit(inline="always")
def _pairwise_sum(a: FloatArray, n: int) -> float:
    """numpy's ``add.reduce`` of ``a[:n]``, in its order: from the identity 0.0 (so eight
    or more -0.0 terms give +0.0), then pairwise, eight accumulators in blocks of at most
    128 (numpy/_core/src/umath/loops_utils.h.src), so that a sum here has the bits of the
    numpy it replaces."""
    return float(0.0 + _pairwise(a, n))


@njit()
def _pairwise(a: FloatArray, n: int) -> float:
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
        r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
        i = 8
        while i < n - (n % 8):
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[i]
            i += 1
        return float(res)
    half = n // 2
    half -= half % 8
    return float(_pairwise(a, half) + _pairwise(a[half:], n - half))


@njit(inline="always")
def _from_nearest(
    x: float, y: float, ax: float, ay: float, dx: float, dy: float, len2: float
) -> tuple[float, float, float]:
    # rdw_sim.methods.forces.Edges.from_nearest for one point and one edge.
    px, py = x - ax, y - ay
    u = _clip((px * dx + py * dy) / len2, 0.0, 1.0)
    rx, ry = px - u * dx, py - u * dy
    return rx, ry, math.sqrt(rx * rx + ry * ry)


@njit(inline="always")
def _normalised(fx: float, fy: float) -> tuple[float, float]:
    norm = math.hypot(fx, fy)
    safe = norm if norm > 0 else 1.0
    return fx / safe, fy / safe


@njit(nogil=True)
def thomas_force(
    x: FloatArray, y: FloatArray, walls: FloatArray, wall_valid: Any,
    obstacles: FloatArray, obstacle_valid: Any, ring_valid: Any, any_obstacle: bool,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:func:`rdw_sim.methods.forces.thomas_force` at points ``(rows, n)``. ``walls`` is
    ``(n, W, 7)`` (``ax, ay, dx, dy, len2, left_x, left_y`` of each padded edge),
    ``obstacles`` ``(n, P, K, 7)``; the sums run over the padded edges and rings, as
    numpy's do, and over the obstacles of every slot where any slot has one."""
    rows, n = x.shape
    w, p, k = walls.shape[1], obstacles.shape[1], obstacles.shape[2]
    out_x, out_y = np.empty((rows, n)), np.empty((rows, n))
    terms_x, terms_y = np.empty(max(w, p)), np.empty(max(w, p))
    for t in range(rows):
        for j in range(n):
            px, py = x[t, j], y[t, j]
            for e in range(w):
                g = walls[j, e]
                rx, ry, d = _from_nearest(px, py, g[0], g[1], g[2], g[3], g[4])
                inner = wall_valid[j, e] and rx * g[5] + ry * g[6] > 0
                inv = 1.0 / _maximum(d * d, _TINY) if inner else 0.0
                terms_x[e], terms_y[e] = rx * inv, ry * inv
            fx, fy = _pairwise_sum(terms_x, w), _pairwise_sum(terms_y, w)
            if any_obstacle:
                for r in range(p):
                    best, bx, by, bd = math.inf, 0.0, 0.0, 0.0
                    first = True
                    for e in range(k):
                        g = obstacles[j, r, e]
                        rx, ry, d = _from_nearest(px, py, g[0], g[1], g[2], g[3], g[4])
                        key = d if obstacle_valid[j, r, e] else math.inf
                        if first or key < best:  # np.argmin: the first of equals
                            best, bx, by, bd, first = key, rx, ry, d, False
                    inv = 1.0 / _maximum(bd * bd, _TINY) if ring_valid[j, r] else 0.0
                    terms_x[r], terms_y[r] = bx * inv, by * inv
                fx = fx + _pairwise_sum(terms_x, p)
                fy = fy + _pairwise_sum(terms_y, p)
            out_x[t, j], out_y[t, j] = _normalised(fx, fy)
    return out_x, out_y


@njit(nogil=True)
def apf_steer(
    ph: FloatArray, turn_step: FloatArray, walk_advance: FloatArray, fx: FloatArray,
    fy: FloatArray, gain_t_max: float, gain_r_min: float, gain_r_max: float,
    min_radius: float, dt: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:func:`rdw_sim.methods.forces.apf_steer` by the force directions ``(fx, fy)``: the
    physical rotation and the translation gain."""
    rows, n = ph.shape
    out, gains = np.empty((rows, n)), np.empty((rows, n))
    k_hi = 1.0 / min_radius
    for t in range(rows):
        for j in range(n):
            h, turn = ph[t, j], turn_step[t, j]
            steer_dir = 1.0 if _signed_bearing(fx[t, j], fy[t, j], h) > 0 else -1.0
            g_t = gain_t_max if fx[t, j] * math.cos(h) + fy[t, j] * math.sin(h) < 0 else 1.0
            g_r = _clip(gain_r_min if turn * steer_dir > 0 else gain_r_max, gain_r_min, gain_r_max)
            by_rotation = turn * (1.0 / g_r - 1.0) if abs(turn) / dt >= ROTATING_RATE else 0.0
            step = walk_advance[t, j] / g_t
            by_curvature = 0.0
            if step / dt > WALKING_SPEED:
                by_curvature = _clip(steer_dir / min_radius, -k_hi, k_hi) * step
            out[t, j] = by_curvature if abs(by_curvature) > abs(by_rotation) else by_rotation
            gains[t, j] = g_t
    return out, gains


@njit(inline="always")
def _nearest_one(
    px: float, py: float, walls: FloatArray, wall_valid: Any, edges: FloatArray,
    edge_valid: Any, any_obstacle: bool,
) -> tuple[float, float, float]:  # fmt: skip
    # rdw_sim.methods.forces.nearest_obstacle_point for one point: np.argmin over the walls
    # and then the obstacles' edges, invalid ones at infinity, the first of equals.
    best, bx, by, bd = math.inf, 0.0, 0.0, 0.0
    first = True
    for e in range(walls.shape[0]):
        g = walls[e]
        rx, ry, d = _from_nearest(px, py, g[0], g[1], g[2], g[3], g[4])
        key = d if wall_valid[e] else math.inf
        if first or key < best:
            best, bx, by, bd, first = key, rx, ry, d, False
    if any_obstacle:
        for e in range(edges.shape[0]):
            g = edges[e]
            rx, ry, d = _from_nearest(px, py, g[0], g[1], g[2], g[3], g[4])
            key = d if edge_valid[e] else math.inf
            if key < best:
                best, bx, by, bd = key, rx, ry, d
    return bx, by, bd


@njit(nogil=True)
def r2g_headings(
    x: FloatArray, y: FloatArray, heading: FloatArray, triggered: Any, fx: FloatArray,
    fy: FloatArray, walls: FloatArray, wall_valid: Any, edges: FloatArray, edge_valid: Any,
    any_obstacle: bool, buffer: float,
) -> FloatArray:  # fmt: skip
    """:func:`rdw_sim.methods.forces.r2g_headings` at points ``(rows, n)``."""
    rows, n = x.shape
    out = np.empty((rows, n))
    for t in range(rows):
        for j in range(n):
            rx, ry, d = _nearest_one(
                x[t, j], y[t, j], walls[j], wall_valid[j], edges[j], edge_valid[j],
                any_obstacle,
            )  # fmt: skip
            nx, ny = _normalised(rx, ry)
            f_x, f_y = fx[t, j], fy[t, j]
            flip = (triggered[t, j] or d <= buffer) and nx * f_x + ny * f_y <= 0
            hx, hy = (nx, ny) if flip else (f_x, f_y)
            out[t, j] = heading[t, j] if hx == 0 and hy == 0 else math.atan2(hy, hx)
    return out


@njit(nogil=True)
def messinger_force(
    x: FloatArray, y: FloatArray, pieces: FloatArray, c: float, lam: float
) -> tuple[FloatArray, FloatArray]:
    """:meth:`rdw_sim.methods.apf.MessingerAPF.force` at points ``(rows, n)``; ``pieces``
    ``(n, M, 5)`` are each slot's padded ``cx, cy, nx, ny, length``."""
    rows, n = x.shape
    m = pieces.shape[1]
    out_x, out_y = np.empty((rows, n)), np.empty((rows, n))
    terms_x, terms_y = np.empty(m), np.empty(m)
    for t in range(rows):
        for j in range(n):
            for i in range(m):
                g = pieces[j, i]
                dx, dy = x[t, j] - g[0], y[t, j] - g[1]
                d = _maximum(math.hypot(dx, dy), 1e-6)
                mag = c * g[4] / math.pow(d, lam) if dx * g[2] + dy * g[3] > 0 else 0.0
                terms_x[i], terms_y[i] = mag * dx / d, mag * dy / d
            out_x[t, j], out_y[t, j] = _normalised(
                _pairwise_sum(terms_x, m), _pairwise_sum(terms_y, m)
            )
    return out_x, out_y


@njit(nogil=True)
def messinger_steer(
    px: FloatArray, py: FloatArray, ph: FloatArray, turn_step: FloatArray,
    walk_advance: FloatArray, fx: FloatArray, fy: FloatArray, walls: FloatArray,
    wall_valid: Any, edges: FloatArray, edge_valid: Any, any_obstacle: bool,
    gain_r_min: float, gain_r_max: float, min_radius: float, max_rate: float, dt: float,
) -> FloatArray:  # fmt: skip
    """:meth:`rdw_sim.methods.apf.MessingerAPF.steer` by the force directions
    ``(fx, fy)``: the physical rotation."""
    rows, n = px.shape
    out = np.empty((rows, n))
    k_hi = 1.0 / min_radius
    for t in range(rows):
        for j in range(n):
            h, turn, step = ph[t, j], turn_step[t, j], walk_advance[t, j]
            steer_dir = 1.0 if _signed_bearing(fx[t, j], fy[t, j], h) > 0 else -1.0
            rate = step / dt / min_radius * _DEGREES
            _, _, m = _nearest_one(
                px[t, j], py[t, j], walls[j], wall_valid[j], edges[j], edge_valid[j],
                any_obstacle,
            )  # fmt: skip
            near = 1.0 - m / min_radius
            if m < min_radius:
                rate = (1.0 - near) * rate + near * max_rate
            curvature = steer_dir * (rate * _RADIANS) * dt / _maximum(0.001, step)
            by_curvature = 0.0
            if step / dt > WALKING_SPEED:
                by_curvature = _clip(curvature, -k_hi, k_hi) * step
            g_r = _clip(gain_r_min if turn * steer_dir > 0 else gain_r_max, gain_r_min, gain_r_max)
            by_rotation = turn * (1.0 / g_r - 1.0) if abs(turn) / dt >= ROTATING_RATE else 0.0
            out[t, j] = by_rotation if abs(by_rotation) > abs(by_curvature) else by_curvature
    return out


@njit(inline="always")
def _finite_or_zero(v: float) -> float:
    return 0.0 if v != v else v  # NaN made 0 (ZigZagRedirector.cs:176-181)


@njit(nogil=True)
def zigzag_steer(
    px: FloatArray, py: FloatArray, ph: FloatArray, vx: FloatArray, vy: FloatArray,
    vh: FloatArray, tx: FloatArray, ty: FloatArray, turn_step: FloatArray,
    walk_advance: FloatArray, live: Any, phase: Any, real: FloatArray, to_first: Any,
    goal_x: FloatArray, goal_y: FloatArray, prev_x: FloatArray, prev_y: FloatArray,
    gain_t_min: float, gain_t_max: float, gain_r_min: float, gain_r_max: float,
    min_radius: float, near_distance: float, dt: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:meth:`rdw_sim.methods.steer_to.ZigZag.steer`, its memory (``to_first``, the goals
    and previous waypoints) updated in place: the physical rotation and translation gain."""
    rows, n = px.shape
    out, gains = np.empty((rows, n)), np.empty((rows, n))
    k_hi = 1.0 / min_radius
    per_metre = 180.0 / math.pi / min_radius
    one_degree = math.radians(1.0)
    for t in range(rows):
        for j in range(n):
            moving = live[t] and phase[t, j] <= WALK
            if moving and (tx[t, j] != goal_x[t, j] or ty[t, j] != goal_y[t, j]):
                prev_x[t, j], prev_y[t, j] = goal_x[t, j], goal_y[t, j]
                goal_x[t, j], goal_y[t, j] = tx[t, j], ty[t, j]
                to_first[t, j] = not to_first[t, j]
            which = 0 if to_first[t, j] else 1
            rx, ry = real[which, j, 0], real[which, j, 1]
            to_vx, to_vy = tx[t, j] - vx[t, j], ty[t, j] - vy[t, j]
            to_rx, to_ry = rx - px[t, j], ry - py[t, j]
            b_virtual = _signed_bearing(to_vx, to_vy, vh[t, j])
            b_real = _signed_bearing(to_rx, to_ry, ph[t, j])
            angle_to_real = -(b_real * _DEGREES)
            angle_to_virtual = -(b_virtual * _DEGREES)
            required = -(((b_virtual - b_real + _PI) % _TWO_PI - _PI) * _DEGREES)
            dist_real = math.hypot(to_rx, to_ry)
            min_translation = math.hypot(to_vx, to_vy) / gain_t_max
            sign = 1.0 if required >= 0 else -1.0
            by_rotation_deg = sign * _minimum(
                abs(required), abs(angle_to_virtual * (gain_r_min - 1.0))
            )
            remaining = required - by_rotation_deg
            by_curvature_deg = sign * _minimum(min_translation * per_metre, abs(2 * remaining))
            rot = vh[t, j] - ph[t, j]
            c, s = math.cos(rot), math.sin(rot)
            wx = vx[t, j] + c * to_rx - s * to_ry
            wy = vy[t, j] + s * to_rx + c * to_ry
            required_translation = math.hypot(wx - tx[t, j], wy - ty[t, j])
            near = dist_real < near_distance
            g_c = 0.0 if near else by_curvature_deg / min_translation
            g_r = 0.0
            if not (near or abs(angle_to_real) < one_degree):
                g_r = by_rotation_deg / abs(angle_to_virtual)
            g_t = 0.0 if near else required_translation / dist_real
            ex, ey = tx[t, j] - wx, ty[t, j] - wy
            e = math.hypot(ex, ey)
            cos_walk = 1.0
            if walk_advance[t, j] > 0 and e > 0:
                cos_walk = (math.cos(vh[t, j]) * ex + math.sin(vh[t, j]) * ey) / e
            g_t = cos_walk * abs(g_t)
            g_r = g_r * (1.0 if -(turn_step[t, j] * _DEGREES) >= 0 else -1.0)
            g_t = _minimum(g_t, gain_t_max - 1) if g_t > 0 else _maximum(g_t, gain_t_min - 1)
            g_r = _minimum(g_r, gain_r_max - 1) if g_r > 0 else _maximum(g_r, gain_r_min - 1)
            if math.hypot(vx[t, j] - prev_x[t, j], vy[t, j] - prev_y[t, j]) < near_distance:
                g_t = 0.0
            g_t, g_r, g_c = _finite_or_zero(g_t), _finite_or_zero(g_r), _finite_or_zero(g_c)
            gain = _clip(g_t + 1.0, gain_t_min, gain_t_max)
            turn = turn_step[t, j]
            g = _clip(g_r + 1.0, gain_r_min, gain_r_max)
            by_rotation = turn * (1.0 / g - 1.0) if abs(turn) / dt >= ROTATING_RATE else 0.0
            step = walk_advance[t, j] / gain
            by_curvature = 0.0
            if step / dt > WALKING_SPEED:
                by_curvature = _clip(g_c * _RADIANS, -k_hi, k_hi) * step
            out[t, j] = by_curvature if abs(by_curvature) > abs(by_rotation) else by_rotation
            gains[t, j] = gain
    return out, gains


@njit(nogil=True)
def dapf_force(
    x: FloatArray, y: FloatArray, walls: FloatArray, wall_valid: Any, any_wall: bool,
    edges: FloatArray, edge_valid: Any, any_obstacle: bool, corner_x: FloatArray,
    corner_y: FloatArray, corners: IndexArray, centre_y: FloatArray, columns: int,
    b1: float, b2: float, pull_share: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:meth:`rdw_sim.methods.apf.DAPF.force` at points ``(rows, n)``: the wall force, the
    steering target's pull, and their sum's direction."""
    rows, n = x.shape
    best, pair, up_b, down_b = widest_rectangles(corner_x, corner_y, corners, x, y)
    out_x, out_y = np.empty((rows, n)), np.empty((rows, n))
    w, m = walls.shape[1], edges.shape[1]
    terms_x, terms_y = np.empty(max(w, m)), np.empty(max(w, m))
    for t in range(rows):
        for j in range(n):
            px, py = x[t, j], y[t, j]
            fx, fy = 0.0, 0.0  # np.zeros, then each kind of edge added (:64-114)
            for rows_of, valid, count, sign, present in (
                (walls[j], wall_valid[j], w, 1.0, any_wall),
                (edges[j], edge_valid[j], m, -1.0, any_obstacle),
            ):
                if not present:
                    continue
                for e in range(count):
                    g = rows_of[e]
                    rx, ry, d = _from_nearest(px, py, g[0], g[1], g[2], g[3], g[4])
                    inner = valid[e] and sign * (rx * g[5] + ry * g[6]) > 0
                    inv = 1.0 / _maximum(d * d, 1e-12) if inner else 0.0
                    terms_x[e], terms_y[e] = rx * inv, ry * inv
                fx = fx + _pairwise_sum(terms_x, count)
                fy = fy + _pairwise_sum(terms_y, count)
            # The steering target (:167-318).
            x_lo, x_hi = corner_x[j, pair[t, j, 0]], corner_x[j, pair[t, j, 1]]
            found = (
                best[t, j] >= 0
                and math.floor(x_hi - x_lo + 1e-9) >= 1
                and math.floor(up_b[t, j] - down_b[t, j] + 1e-9) >= 1
            )
            ux, uy = 0.0, 0.0
            if found:
                cols = math.floor(up_b[t, j] - down_b[t, j] + 1e-9)
                start_x, start_y = px + down_b[t, j], py + (x_lo - px)
                top, jb = -math.inf, 0
                for col in range(columns):
                    score = -math.inf
                    if col < cols:
                        cx = start_x + 0.5 + col
                        d1 = math.inf
                        for e in range(w):
                            g = walls[j, e]
                            d1 = _minimum(d1, _from_nearest(cx, centre_y[j], g[0], g[1], g[2],
                                                       g[3], g[4])[2])  # fmt: skip
                        score = b1 * d1 - b2 * math.hypot(0.5 + col, 0.5)
                    if col == 0 or score > top:  # np.argmax: the first best
                        top, jb = score, col
                ux, uy = _normalised(start_x + 0.5 + jb - px, start_y + 0.5 - py)
            else:
                ux, uy = _normalised((px - px) * 0.0, (py - py) * 0.0)
            pull = pull_share * math.hypot(fx, fy)
            out_x[t, j], out_y[t, j] = _normalised(fx + ux * pull, fy + uy * pull)
    return out_x, out_y


@njit(nogil=True)
def gains_steer(
    turn_step: FloatArray, walk_advance: FloatArray, gains: FloatArray, gain_r_min: float,
    gain_r_max: float, min_radius: float, dt: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:meth:`rdw_sim.methods.srl.SRL.steer` by the held ``gains`` ``(rows, n, 3)``
    (``g_t, g_r``, curvature): the physical rotation and the translation gain."""
    rows, n = turn_step.shape
    out, g_t = np.empty((rows, n)), np.empty((rows, n))
    k_hi = 1.0 / min_radius
    for t in range(rows):
        for j in range(n):
            turn = turn_step[t, j]
            g_t[t, j] = gains[t, j, 0]
            g = _clip(gains[t, j, 1], gain_r_min, gain_r_max)
            by_rotation = turn * (1.0 / g - 1.0) if abs(turn) / dt >= ROTATING_RATE else 0.0
            step = walk_advance[t, j] / gains[t, j, 0]
            by_curvature = 0.0
            if step / dt > WALKING_SPEED:
                by_curvature = _clip(gains[t, j, 2], -k_hi, k_hi) * step
            out[t, j] = by_curvature if abs(by_curvature) > abs(by_rotation) else by_rotation
    return out, g_t
