"""Artificial potential fields: Thomas et al., Messinger et al., and Dong et al.'s DAPF."""

from __future__ import annotations

import math

import numpy as np

from rdw_core.params import FloatArray
from rdw_sim.batch import Batch
from rdw_sim.methods.base import IndexArray, SteeringMethod
from rdw_sim.methods.forces import pad_points, pad_rows, steering_rate, wall_force


class ThomasAPF(SteeringMethod):
    """Thomas et al.: steer along the negative gradient of sum 1/d; faster translation gain
    when walking against it; reset along the force."""

    name = "thomas-apf"

    def force(
        self, batch: Batch, x: FloatArray, y: FloatArray, *, at_reset: bool
    ) -> tuple[FloatArray, FloatArray]:
        """The force at points ``(..., n)``; ``at_reset`` for the poses of resetting trials."""
        return wall_force(batch.geo, x, y)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        fx, fy = self.force(batch, batch.px, batch.py, at_reset=False)
        bearing = np.remainder(np.arctan2(fy, fx) - batch.ph + np.pi, 2 * np.pi) - np.pi
        self.prev_steer = steering_rate(
            batch, bearing, np.full(batch.shape, 10.0), dt, self.prev_steer
        )
        against = fx * np.cos(batch.ph) + fy * np.sin(batch.ph) < 0
        return self.prev_steer, np.where(against, batch.params.gain_t_max, 1.0)

    def reset_headings(self, batch: Batch, trials: IndexArray) -> FloatArray:
        fx, fy = self.force(batch, batch.px[trials], batch.py[trials], at_reset=True)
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
        pieces: list[tuple[list[float], ...]] = []
        for j in range(batch.shape[1]):
            rows: tuple[list[float], ...] = ([], [], [], [], [])
            real = geo.valid[j]
            for ax, ay, dx, dy, nnx, nny, length in zip(
                geo.ax[j][real], geo.ay[j][real], geo.dx[j][real], geo.dy[j][real],
                geo.nx[j][real], geo.ny[j][real], geo.length[j][real], strict=True,
            ):  # fmt: skip
                k = max(1, math.ceil(length))
                for i in range(k):
                    f = (i + 0.5) / k
                    for row, v in zip(
                        rows, (ax + f * dx, ay + f * dy, nnx, nny, length / k), strict=True
                    ):
                        row.append(v)
            pieces.append(rows)

        def column(c: int) -> list[FloatArray]:
            return [np.array(p[c]) for p in pieces]

        # Padding pieces have no length, so they push with exactly nothing.
        self.pcx, self.pcy = pad_points(column(0)), pad_points(column(1))
        self.pnx, self.pny = pad_rows(column(2), 0.0), pad_rows(column(3), 1.0)
        self.plen = pad_rows(column(4), 0.0)

    def force(
        self, batch: Batch, x: FloatArray, y: FloatArray, *, at_reset: bool
    ) -> tuple[FloatArray, FloatArray]:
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
        self.gx = pad_points([g[0] for g in grid])
        self.gy = pad_points([g[1] for g in grid])
        self.gs = pad_rows([g[2] for g in grid], -np.inf)  # padding is never the best

    def force(
        self, batch: Batch, x: FloatArray, y: FloatArray, *, at_reset: bool
    ) -> tuple[FloatArray, FloatArray]:
        fx, fy = super().force(batch, x, y, at_reset=at_reset)
        if at_reset:
            return fx, fy  # the walls alone: nothing is ahead of a user turning in place
        dx = self.gx - x[..., None]
        dy = self.gy - y[..., None]
        ahead = dx * np.cos(batch.ph)[..., None] + dy * np.sin(batch.ph)[..., None] > 0
        k = np.argmax(np.where(ahead, self.gs, -np.inf), axis=-1)[..., None]
        tx = np.take_along_axis(dx, k, -1)[..., 0]
        ty = np.take_along_axis(dy, k, -1)[..., 0]
        d = np.maximum(np.hypot(tx, ty), 1e-6)
        return fx + self.PULL * tx / d, fy + self.PULL * ty / d
