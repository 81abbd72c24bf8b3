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
from rdw_sim.methods.forces import reset_to_gradient

IndexArray = npt.NDArray[np.intp]


class Method:
    """What every method has: a name, and set-up once a batch exists."""

    name = "abstract"

    def setup(self, batch: Batch) -> None:
        """Precompute what the method needs about the batch's rooms."""


class SteeringMethod(Method):
    """Gains recomputed every step. This base applies none and resets to the gradient."""

    name = "none"

    def setup(self, batch: Batch) -> None:
        self.prev_steer = np.zeros(batch.shape)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        """Per-step physical rotation ``(T, n)`` (rad) and translation gain ``(T, n)``."""
        return np.zeros(batch.shape), np.ones(batch.shape)

    def reset_headings(self, batch: Batch, trials: IndexArray) -> FloatArray:
        """Headings ``(len(trials), n)`` every user of those trials turns to."""
        return reset_to_gradient(batch, trials)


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
