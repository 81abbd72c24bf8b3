"""Redirection methods behind one interface: per-step gains and a reset heading.

Conventions (settled once, here): every method returns the *physical* effect of
redirection. ``steer`` gives, per walking or turning user, the extra rotation of the
physical heading on this step (positive turns left, counter-clockwise) and the
translation gain ``g_t = virtual / physical``. A user steered "toward the centre" turns
physically toward it. Gains are clamped to the limits by the engine.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from rdw_core.params import FloatArray

IndexArray = npt.NDArray[np.intp]

if TYPE_CHECKING:
    from rdw_core.sim.engine import Batch

DEG = math.pi / 180.0

METHODS = ("none", "s2c", "s2o", "zigzag", "thomas-apf", "messinger-apf", "dapf", "bottleneck")


class Method:
    """Base: no redirection, reset to gradient (R2G)."""

    name = "none"
    per_step = False  # True: gains recomputed every step; False: held per segment

    def setup(self, batch: Batch) -> None:
        self.prev_steer = np.zeros(batch.shape)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        return np.zeros(batch.shape), np.ones(batch.shape)

    def reset_headings(self, batch: Batch, trials: IndexArray) -> FloatArray:
        """Headings ``(len(trials), n)`` every user of those trials turns to."""
        return r2g(batch, trials)

    # Constant-gain methods (the paper's) override these two.
    def segment_start(self, batch: Batch, t: int, j: int) -> tuple[float, float]:
        return 0.0, 1.0

    def common_reset(self, batch: Batch, t: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(headings, curvatures, gains), each ``(n,)``, for trial ``t``."""
        h = self.reset_headings(batch, np.array([t]))[0]
        return h, np.zeros_like(h), np.ones_like(h)


# -- shared pieces ----------------------------------------------------------------------


def thomas_force(batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Negative gradient of sum 1/d over the nearest point of every edge (Thomas et al.)."""
    rx, ry, d = batch.geo.nearest(x, y)
    d3 = np.maximum(d, 1e-3) ** 3
    return (rx / d3).sum(axis=-1), (ry / d3).sum(axis=-1)


def r2g(batch: Batch, trials: IndexArray) -> FloatArray:
    """Reset to gradient: face the APF force; if that points into the nearest wall, face
    the wall's inward normal."""
    x, y = batch.px[trials], batch.py[trials]
    fx, fy = thomas_force(batch, x, y)
    _, _, d = batch.geo.nearest(x, y)
    k = np.argmin(d, axis=-1)[..., None]
    nx = np.take_along_axis(np.broadcast_to(batch.geo.nx, d.shape), k, axis=-1)[..., 0]
    ny = np.take_along_axis(np.broadcast_to(batch.geo.ny, d.shape), k, axis=-1)[..., 0]
    into_wall = fx * nx + fy * ny < 0
    hx = np.where(into_wall, nx, fx)
    hy = np.where(into_wall, ny, fy)
    return np.asarray(np.arctan2(hy, hx))


def steering_rate(
    batch: Batch,
    bearing: FloatArray,
    target_dist: FloatArray,
    dt: float,
    prev: FloatArray,
    rotation_gains: tuple[float, float] = (0.2, 0.49),
) -> FloatArray:
    """OpenRDW's steer-to rule: the physical rotation this step toward a bearing.

    ``bearing`` is the signed angle from the physical heading to the steering direction.
    The larger of the curvature part (|dp| / R, at most 15 deg/s) and the rotation part
    (a share of the user's own turning, at most 30 deg/s) is applied, damped near the
    target and when nearly aligned, then smoothed.
    """
    step = batch.step_distance  # physical metres walked this step
    curv = np.minimum(step / batch.params.min_radius, 15 * DEG * dt)
    turning = batch.turn_step  # the user's own physical rotation this step (signed)
    with_target = np.sign(turning) == np.sign(bearing)
    rot = np.abs(turning) * np.where(with_target, rotation_gains[1], rotation_gains[0])
    rot = np.minimum(rot, 30 * DEG * dt)
    amount = np.maximum(curv, rot)
    moving = (step / dt > 0.2) | (np.abs(turning) / dt > 1.5 * DEG)
    amount = np.where(moving, amount, 0.0)
    ab = np.abs(bearing)
    amount = np.where(ab < 45 * DEG, amount * np.sin(np.pi / 2 * ab / (45 * DEG)), amount)
    amount = np.where(target_dist < 1.25, amount * target_dist / 1.25, amount)
    new = np.sign(bearing) * np.minimum(amount, ab)
    return np.asarray(0.875 * prev + 0.125 * new)


def bearing_to(batch: Batch, tx: FloatArray, ty: FloatArray) -> tuple[FloatArray, FloatArray]:
    dx, dy = tx - batch.px, ty - batch.py
    bearing = np.remainder(np.arctan2(dy, dx) - batch.ph + np.pi, 2 * np.pi) - np.pi
    return bearing, np.hypot(dx, dy)


# -- steer-to methods -------------------------------------------------------------------


class S2C(Method):
    """Steer to centre, with a temporary target 4 m off at 90 degrees when the centre is
    behind (bearing of 160 degrees or more)."""

    name = "s2c"
    per_step = True

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        cx, cy = batch.geo.centre[:, 0], batch.geo.centre[:, 1]
        bearing, dist = bearing_to(
            batch, np.broadcast_to(cx, batch.shape), np.broadcast_to(cy, batch.shape)
        )
        behind = np.abs(bearing) >= 160 * DEG
        if behind.any():
            side = np.where(bearing >= 0, 1.0, -1.0) * np.pi / 2
            tx = batch.px + 4.0 * np.cos(batch.ph + side)
            ty = batch.py + 4.0 * np.sin(batch.ph + side)
            b2, d2 = bearing_to(batch, tx, ty)
            bearing = np.where(behind, b2, bearing)
            dist = np.where(behind, d2, dist)
        self.prev_steer = steering_rate(batch, bearing, dist, dt, self.prev_steer)
        return self.prev_steer, np.ones(batch.shape)


class S2O(Method):
    """Steer to orbit: the tangent point of a circle around the centre (radius 5 m, or a
    fifth of the shorter side in rooms under 10 m) with the smaller turn."""

    name = "s2o"
    per_step = True

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        cx, cy = batch.geo.centre[:, 0], batch.geo.centre[:, 1]
        short = batch.geo.size.min(axis=1)
        radius = np.where(short <= 10.0, short / 5.0, 5.0)
        dx, dy = batch.px - cx, batch.py - cy
        d = np.maximum(np.hypot(dx, dy), 1e-9)
        base = np.arctan2(dy, dx)
        # Tangent points from outside; from inside, a point on the orbit 60 deg ahead.
        half = np.arccos(np.clip(radius / d, -1.0, 1.0))
        inside = d <= radius
        best_b = np.full(batch.shape, np.inf)
        best_t = np.zeros((2, *batch.shape))
        for sign in (1.0, -1.0):
            ang = np.where(inside, base + sign * np.pi / 3, base + sign * half)
            tx, ty = cx + radius * np.cos(ang), cy + radius * np.sin(ang)
            b, _ = bearing_to(batch, tx, ty)
            better = np.abs(b) < np.abs(best_b)
            best_b = np.where(better, b, best_b)
            best_t = np.where(better, np.stack([tx, ty]), best_t)
        _, dist = bearing_to(batch, best_t[0], best_t[1])
        self.prev_steer = steering_rate(batch, best_b, np.maximum(dist, 1.25), dt, self.prev_steer)
        return self.prev_steer, np.ones(batch.shape)


class ZigZag(Method):
    """Two physical waypoints on the room's long axis, a quarter of its length from each
    end; the user is steered to one until within 1 m, then to the other."""

    name = "zigzag"
    per_step = True

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        c, size = batch.geo.centre, batch.geo.size
        along_x = size[:, 0] >= size[:, 1]
        off = np.where(along_x, size[:, 0], size[:, 1]) / 4
        self.points = np.stack(
            [
                np.stack(
                    [c[:, 0] - np.where(along_x, off, 0), c[:, 1] - np.where(along_x, 0, off)], -1
                ),
                np.stack(
                    [c[:, 0] + np.where(along_x, off, 0), c[:, 1] + np.where(along_x, 0, off)], -1
                ),
            ]
        )  # (2, n, 2)
        self.which = np.zeros(batch.shape, dtype=np.intp)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        pts = self.points[self.which, np.arange(batch.shape[1])]  # (T, n, 2)
        bearing, dist = bearing_to(batch, pts[..., 0], pts[..., 1])
        self.which = np.where(dist < 1.0, 1 - self.which, self.which)
        self.prev_steer = steering_rate(batch, bearing, np.maximum(dist, 1.25), dt, self.prev_steer)
        return self.prev_steer, np.ones(batch.shape)


# -- artificial potential fields --------------------------------------------------------


class ThomasAPF(Method):
    """Thomas et al.: steer along the negative gradient of sum 1/d; faster translation gain
    when walking against it; reset along the force."""

    name = "thomas-apf"
    per_step = True

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        return thomas_force(batch, x, y)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        fx, fy = self.force(batch, batch.px, batch.py)
        bearing = np.remainder(np.arctan2(fy, fx) - batch.ph + np.pi, 2 * np.pi) - np.pi
        self.prev_steer = steering_rate(
            batch, bearing, np.full(batch.shape, 10.0), dt, self.prev_steer
        )
        against = fx * np.cos(batch.ph) + fy * np.sin(batch.ph) < 0
        return self.prev_steer, np.where(against, batch.params.gain_t_max, 1.0)

    def reset_headings(self, batch: Batch, trials: IndexArray) -> FloatArray:
        fx, fy = self.force(batch, batch.px[trials], batch.py[trials])
        return np.asarray(np.arctan2(fy, fx))


class MessingerAPF(ThomasAPF):
    """Messinger et al.: edges cut into pieces of at most 1 m; each piece facing the user
    pushes with C L d / |d|^lambda (C = 0.00897, lambda = 2.656)."""

    name = "messinger-apf"
    C = 0.00897
    LAMBDA = 2.656

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        geo = batch.geo
        cx, cy, nx, ny, ln = [], [], [], [], []
        for j in range(batch.shape[1]):
            pcx, pcy, pnx, pny, pl = [], [], [], [], []
            real = geo.ax[j] < 1e5
            for ax, ay, dx, dy, nnx, nny, length in zip(
                geo.ax[j][real],
                geo.ay[j][real],
                geo.dx[j][real],
                geo.dy[j][real],
                geo.nx[j][real],
                geo.ny[j][real],
                geo.length[j][real],
                strict=True,
            ):
                k = max(1, math.ceil(length))
                for i in range(k):
                    f = (i + 0.5) / k
                    pcx.append(ax + f * dx)
                    pcy.append(ay + f * dy)
                    pnx.append(nnx)
                    pny.append(nny)
                    pl.append(length / k)
            cx.append(pcx)
            cy.append(pcy)
            nx.append(pnx)
            ny.append(pny)
            ln.append(pl)
        width = max(len(c) for c in cx)

        def pad(rows: list[list[float]], fill: float) -> FloatArray:
            return np.array([r + [fill] * (width - len(r)) for r in rows])

        self.pcx, self.pcy = pad(cx, 1e6), pad(cy, 1e6)
        self.pnx, self.pny = pad(nx, 0.0), pad(ny, 1.0)
        self.plen = pad(ln, 0.0)

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        dx = x[..., None] - self.pcx
        dy = y[..., None] - self.pcy
        d = np.maximum(np.hypot(dx, dy), 1e-3)
        facing = dx * self.pnx + dy * self.pny > 0
        mag = np.where(facing, self.C * self.plen / d**self.LAMBDA, 0.0)
        return (mag * dx / d).sum(axis=-1), (mag * dy / d).sum(axis=-1)


class DAPF(MessingerAPF):
    """Dong et al.'s dynamic APF, reduced to what separate rooms leave: Messinger's wall
    forces plus a pull toward the best point ahead (score 2 x distance to the boundary
    minus distance to the centre). Other users are in other rooms, so they exert nothing."""

    name = "dapf"
    PULL = 0.05

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        grid = []
        for j, space in enumerate(batch.geo.spaces):
            minx, miny, maxx, maxy = space.walkable.bounds
            gx, gy = np.meshgrid(np.linspace(minx, maxx, 15), np.linspace(miny, maxy, 15))
            xs, ys = gx.ravel(), gy.ravel()
            c = batch.geo.clearances[j]
            keep = c.inside(xs, ys)
            xs, ys = xs[keep], ys[keep]
            dist = c.wall_distance(xs, ys)
            score = 2 * dist - np.hypot(xs - batch.geo.centre[j, 0], ys - batch.geo.centre[j, 1])
            grid.append((xs, ys, score))
        width = max(len(g[0]) for g in grid)
        self.gx = np.array(
            [np.pad(g[0], (0, width - len(g[0])), constant_values=1e6) for g in grid]
        )
        self.gy = np.array(
            [np.pad(g[1], (0, width - len(g[1])), constant_values=1e6) for g in grid]
        )
        self.gs = np.array(
            [np.pad(g[2], (0, width - len(g[2])), constant_values=-np.inf) for g in grid]
        )

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        fx, fy = super().force(batch, x, y)
        if x.shape != batch.shape:
            return fx, fy  # at a reset: the walls alone
        dx = self.gx - x[..., None]
        dy = self.gy - y[..., None]
        ahead = dx * np.cos(batch.ph)[..., None] + dy * np.sin(batch.ph)[..., None] > 0
        k = np.argmax(np.where(ahead, self.gs, -np.inf), axis=-1)[..., None]
        tx = np.take_along_axis(dx, k, -1)[..., 0]
        ty = np.take_along_axis(dy, k, -1)[..., 0]
        d = np.maximum(np.hypot(tx, ty), 1e-6)
        return fx + self.PULL * tx / d, fy + self.PULL * ty / d


# -- the paper's controller -------------------------------------------------------------


class Bottleneck(Method):
    """Xu et al.: constant gains per segment from the multi-user controller."""

    name = "bottleneck"
    per_step = False

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        from rdw_core.controller import MultiUserController
        from rdw_core.skeleton import SkeletonTable

        self.controller = MultiUserController(batch.params)
        self.tables = [SkeletonTable.build(s, batch.params) for s in batch.geo.spaces]

    def _user(self, batch: Batch, t: int, j: int) -> Any:
        from rdw_core.controller import UserState

        return UserState(
            user_id=str(j),
            table=self.tables[j],
            x=float(batch.px[t, j]),
            y=float(batch.py[t, j]),
            heading=float(batch.ph[t, j]),
            speed=float(batch.speed[j]),
            remaining_distance=float(batch.remaining(t, j)),
        )

    def segment_start(self, batch: Batch, t: int, j: int) -> tuple[float, float]:
        d = self.controller.on_segment_start(self._user(batch, t, j))
        return d.curvature, d.translation_gain

    def common_reset(self, batch: Batch, t: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        users = [self._user(batch, t, j) for j in range(batch.shape[1])]
        decisions = self.controller.on_common_reset(users)
        h = np.array(
            [
                d.reset_heading if d.reset_heading is not None else batch.ph[t, j]
                for j, d in enumerate(decisions)
            ]
        )
        return (
            h,
            np.array([d.curvature for d in decisions]),
            np.array([d.translation_gain for d in decisions]),
        )


def make_method(name: str) -> Method:
    classes: dict[str, type[Method]] = {
        "none": Method,
        "s2c": S2C,
        "s2o": S2O,
        "zigzag": ZigZag,
        "thomas-apf": ThomasAPF,
        "messinger-apf": MessingerAPF,
        "dapf": DAPF,
        "bottleneck": Bottleneck,
    }
    if name not in classes:
        raise ValueError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return classes[name]()
