"""Each user slot's room as padded arrays, for ``(trials, users)`` batches."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rdw_core.boundary import BoolArray, stack_clearances
from rdw_core.params import FloatArray
from rdw_core.space import PhysicalSpace


class SlotGeometry:
    """The rooms of the ``n`` user slots, shared by every trial of a batch.

    Edge arrays are ``(n, E)`` views of one :class:`~rdw_core.boundary.ClearanceStack`
    (padding marked by ``valid``); poses are ``(T, n)``.
    """

    def __init__(self, spaces: Sequence[PhysicalSpace], buffer: float) -> None:
        self.buffer = buffer
        self.spaces = tuple(spaces)
        self.clearances = tuple(s.clearance(buffer) for s in spaces)
        self.stack = stack_clearances(self.clearances)
        k = self.stack.arrays
        self.ax, self.ay, self.dx, self.dy = k.edge_ax, k.edge_ay, k.edge_dx, k.edge_dy
        self.nx, self.ny, self.len2, self.valid = k.edge_nx, k.edge_ny, k.edge_len2, k.valid
        self.length = np.sqrt(self.len2)
        minmax = np.array([s.walkable.bounds for s in spaces])
        self.centre = np.array([s.walkable.centroid.coords[0] for s in spaces])  # (n, 2)
        self.size = np.c_[minmax[:, 2] - minmax[:, 0], minmax[:, 3] - minmax[:, 1]]  # (n, 2)

    def nearest(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """For points ``(T, n)``: vectors ``(T, n, E)`` from each edge's nearest point to
        the point, and their lengths."""
        px = x[..., None] - self.ax
        py = y[..., None] - self.ay
        u = np.clip((px * self.dx + py * self.dy) / self.len2, 0.0, 1.0)
        rx = px - u * self.dx
        ry = py - u * self.dy
        return rx, ry, np.sqrt(rx * rx + ry * ry)

    def reset_due(self, x: FloatArray, y: FloatArray, h: FloatArray) -> BoolArray:
        """The reset rule (:func:`rdw_core.boundary.reset_due`) for poses ``(T, n)``."""
        return self.stack.reset_due_slots(x, y, h)
