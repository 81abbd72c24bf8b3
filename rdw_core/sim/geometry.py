"""Per-user room geometry padded into arrays, for (trials, users) batches."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from rdw_core.boundary import VERTEX_RULE_DEG
from rdw_core.params import FloatArray
from rdw_core.space import PhysicalSpace

_FAR = 1e6
_COS_VERTEX = float(np.cos(np.radians(VERTEX_RULE_DEG)))


class SlotGeometry:
    """Edges of each user slot's room, padded to ``(users, E)``; shared by every trial.

    Padding edges sit far away with unit length, so they never meet a user.
    """

    def __init__(self, spaces: Sequence[PhysicalSpace], buffer: float) -> None:
        clearances = [s.clearance(buffer) for s in spaces]
        e = max(len(c.edge_a) for c in clearances)
        n = len(spaces)
        self.buffer = buffer
        self.spaces = tuple(spaces)
        self.ax = np.full((n, e), _FAR)
        self.ay = np.full((n, e), _FAR)
        self.dx = np.ones((n, e))
        self.dy = np.zeros((n, e))
        self.nx = np.zeros((n, e))
        self.ny = np.ones((n, e))
        self.len2 = np.ones((n, e))
        for i, c in enumerate(clearances):
            k = len(c.edge_a)
            self.ax[i, :k], self.ay[i, :k] = c.edge_a[:, 0], c.edge_a[:, 1]
            self.dx[i, :k], self.dy[i, :k] = c.edge_d[:, 0], c.edge_d[:, 1]
            self.nx[i, :k], self.ny[i, :k] = c.edge_n[:, 0], c.edge_n[:, 1]
            self.len2[i, :k] = c.edge_len2
        self.length = np.sqrt(self.len2)
        # Only the corners where the vertex rule can fire on its own (Clearance.rule_vertices).
        r = max(1, max(len(c.rule_vertices) for c in clearances))
        self.rx = np.full((n, r), _FAR)
        self.ry = np.full((n, r), _FAR)
        for i, c in enumerate(clearances):
            self.rx[i, : len(c.rule_vertices)] = c.rule_vertices[:, 0]
            self.ry[i, : len(c.rule_vertices)] = c.rule_vertices[:, 1]
        self.has_reflex = any(len(c.rule_vertices) for c in clearances)
        minmax = np.array([s.walkable.bounds for s in spaces])
        self.centre = np.array([s.walkable.centroid.coords[0] for s in spaces])  # (n, 2)
        self.size = np.c_[minmax[:, 2] - minmax[:, 0], minmax[:, 3] - minmax[:, 1]]  # (n, 2)
        self.clearances = clearances

    def nearest(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """For points ``(T, n)``: vectors ``(T, n, E)`` from each edge's nearest point to
        the point, and their lengths."""
        px = x[..., None] - self.ax
        py = y[..., None] - self.ay
        u = np.clip((px * self.dx + py * self.dy) / self.len2, 0.0, 1.0)
        rx = px - u * self.dx
        ry = py - u * self.dy
        return rx, ry, np.sqrt(rx * rx + ry * ry)

    def reset_due(self, x: FloatArray, y: FloatArray, h: FloatArray) -> npt.NDArray[np.bool_]:
        """OpenRDW's trigger rule for ``(T, n)`` poses (see Clearance.reset_due)."""
        b = self.buffer
        hx = np.cos(h)[..., None]
        hy = np.sin(h)[..., None]
        px = x[..., None] - self.ax
        py = y[..., None] - self.ay
        u = (px * self.dx + py * self.dy) / self.len2
        dist = px * self.nx + py * self.ny
        toward = hx * self.nx + hy * self.ny < 0.0
        due = ((u >= 0) & (u <= 1) & (dist >= -1e-9) & (dist <= b) & toward).any(axis=-1)
        if self.has_reflex:
            vx = self.rx - x[..., None]
            vy = self.ry - y[..., None]
            r = np.sqrt(vx * vx + vy * vy)
            cos_off = (vx * hx + vy * hy) / np.maximum(r, 1e-12)
            due |= ((r <= b) & (cos_off > _COS_VERTEX)).any(axis=-1)
        return np.asarray(due)
