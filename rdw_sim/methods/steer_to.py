"""Steer-to methods (Razzaque; Hodgson and Bachmann): S2C, S2O and ZigZag."""

from __future__ import annotations

import numpy as np

from rdw_core.params import FloatArray
from rdw_sim.batch import Batch
from rdw_sim.methods.base import SteeringMethod
from rdw_sim.methods.forces import DEG, bearing_to, steering_rate


class S2C(SteeringMethod):
    """Steer to centre, with a temporary target 4 m off at 90 degrees when the centre is
    behind (bearing of 160 degrees or more)."""

    name = "s2c"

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


class S2O(SteeringMethod):
    """Steer to orbit: the tangent point of a circle around the centre (radius 5 m, or a
    fifth of the shorter side in rooms under 10 m) with the smaller turn."""

    name = "s2o"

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


class ZigZag(SteeringMethod):
    """Two physical waypoints on the room's long axis, a quarter of its length from each
    end; the user is steered to one until within 1 m, then to the other."""

    name = "zigzag"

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
