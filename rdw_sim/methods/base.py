"""The two kinds of redirection method the simulator runs.

Conventions (settled once, here): every method returns the *physical* effect of
redirection. A :class:`SteeringMethod` gives, on every step and for every walking or
turning user, the extra rotation of the physical heading (positive turns left,
counter-clockwise) and the translation gain ``g_t = virtual / physical``; a user steered
"toward the centre" turns physically toward it. A :class:`PlanningMethod` holds a
curvature and a translation gain for a whole walk segment, chosen when the segment starts
and at each common reset. The engine clamps every gain to the limits.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rdw_core.params import FloatArray
from rdw_sim.batch import Batch
from rdw_sim.methods.forces import r2g_headings, rooms_of, thomas_force

IndexArray = npt.NDArray[np.intp]


class Method:
    """What every method has: a name, and set-up once a batch exists."""

    name = "abstract"

    def setup(self, batch: Batch) -> None:
        """Precompute what the method needs about the batch's rooms."""


class SteeringMethod(Method):
    """Gains recomputed every step, as OpenRDW2's redirectors recompute them every frame.

    This base is OpenRDW2's NullRedirector (NullRedirector.cs:6-13: g_t = 1, g_r = 1, no
    curvature) with the R2G resetter, which a redirector without a force of its own feeds
    Thomas's (R2G_Resetter.cs:36-41, 146-198). Subclasses with a force override
    :meth:`force`, which R2G then faces (R2G_Resetter.cs:31-35, ``totalForce``).
    """

    name = "none"
    # The compiled loops (rdw_sim.methods.kernels) where a method has them; False runs the
    # numpy they are tested against.
    compiled = True

    def setup(self, batch: Batch) -> None:
        self.rooms = rooms_of(batch.geo)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        """Per-step physical rotation ``(T, n)`` (rad) and translation gain ``(T, n)``."""
        return np.zeros(batch.shape), np.ones(batch.shape)

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The unit force direction R2G faces at points ``(rows, n)``."""
        if self.compiled:
            from rdw_sim.methods import kernels  # numba: imported on first use

            r, o = self.rooms, self.rooms.obstacles
            return kernels.thomas_force(  # type: ignore[no-any-return]
                as_rows(x), as_rows(y), r.wall_rows, r.wall_valid, r.obstacle_rows, o.valid,
                o.ring_valid, o.present,
            )  # fmt: skip
        return thomas_force(self.rooms, x, y)

    def reset_headings(self, batch: Batch, trials: IndexArray) -> FloatArray:
        """Headings ``(len(trials), n)`` every user of those trials turns to: R2G."""
        x, y = batch.px[trials], batch.py[trials]
        fx, fy = self.force(batch, x, y)
        if self.compiled:
            from rdw_sim.methods import kernels

            r = self.rooms
            return kernels.r2g_headings(  # type: ignore[no-any-return]
                x, y, batch.ph[trials], batch.due[trials], as_rows(fx), as_rows(fy),
                r.wall_rows, r.wall_valid, r.obstacle_edge_rows, r.obstacle_edge_valid,
                r.obstacles.present, batch.params.buffer,
            )  # fmt: skip
        return r2g_headings(
            self.rooms, fx, fy, x, y, batch.ph[trials], batch.due[trials], batch.params.buffer
        )


def as_rows(values: FloatArray) -> FloatArray:
    """Points or a force component as the compiled loops take them: float64 ``(rows, n)``,
    C order (the array itself where it already is)."""
    return np.ascontiguousarray(values, dtype=np.float64)


class PlanningMethod(Method):
    """Constant gains per walk segment (the paper's kind)."""

    def turn_start(self, batch: Batch, t: int, j: int) -> float:
        """The rotation gain ``g_r`` (virtual / physical) for the own turn that user ``j``
        of trial ``t`` starts toward a new waypoint. The paper applies none."""
        return 1.0

    def segment_start(self, batch: Batch, t: int, j: int) -> tuple[float, float]:
        """(curvature, translation gain) for user ``j`` of trial ``t``, who has just
        turned toward a new waypoint."""
        raise NotImplementedError

    def common_reset(self, batch: Batch, t: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(headings, curvatures, gains), each ``(n,)``, for trial ``t``'s common reset."""
        raise NotImplementedError
