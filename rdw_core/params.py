"""Controller parameters, with the paper's defaults (Sec. 4.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdw_core.errors import InvalidParamsError

FloatArray = npt.NDArray[np.float64]

ReachSolver = Literal["exact", "discrete"]
SegmentPolicy = Literal["longest", "skeleton"]


@dataclass(frozen=True, kw_only=True)
class ControllerParams:
    """Frozen, keyword-only parameters of the controller.

    ``k`` pairs of candidate radii ``r_i = |alpha_i| R`` (eq. 2) plus the straight path give
    ``2k + 1`` candidate curvatures. ``buffer`` is the distance from walls and obstacles at
    which a reset is due. ``reach_solver`` picks how the arc radius of Sec. 3.2 is found:
    ``"exact"`` solves the transcendental equation, ``"discrete"`` is the paper's search
    among the ``r_i``. ``segment_policy`` picks what happens when a user starts a new walk
    segment: ``"longest"`` is the paper's longest walk, ``"skeleton"`` the authors' C#
    variant that steers toward the safest reachable skeleton position.
    """

    k: int = 10
    delta: float = 0.5
    orientations: int = 30
    min_radius: float = 7.5
    gain_t_min: float = 0.86
    gain_t_max: float = 1.26
    # Rotation gains (virtual / physical), OpenRDW2's limits; the paper's method uses none,
    # FairWalk's own method turns users within them (rdw_sim.methods.fairwalk).
    gain_r_min: float = 0.8
    gain_r_max: float = 1.49
    buffer: float = 0.4
    reach_solver: ReachSolver = "exact"
    segment_policy: SegmentPolicy = "longest"
    _curvatures: FloatArray = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        checks = {
            "k": self.k >= 1,
            "delta": math.isfinite(self.delta) and self.delta > 0,
            "orientations": self.orientations >= 1,
            "min_radius": math.isfinite(self.min_radius) and self.min_radius > 0,
            "gain_t_min": math.isfinite(self.gain_t_min) and self.gain_t_min > 0,
            "gain_t_max": math.isfinite(self.gain_t_max) and self.gain_t_max >= self.gain_t_min,
            "gain_r_min": math.isfinite(self.gain_r_min) and 0 < self.gain_r_min <= 1,
            "gain_r_max": math.isfinite(self.gain_r_max) and self.gain_r_max >= 1,
            # Positive: at 0 the rule fires only once a user is already outside.
            "buffer": math.isfinite(self.buffer) and self.buffer > 0,
            "reach_solver": self.reach_solver in ("exact", "discrete"),
            "segment_policy": self.segment_policy in ("longest", "skeleton"),
        }
        for name, ok in checks.items():
            if not ok:
                raise InvalidParamsError(f"{name}={getattr(self, name)!r} is out of range")
        object.__setattr__(self, "_curvatures", _candidate_curvatures(self.k, self.min_radius))

    @property
    def curvatures(self) -> FloatArray:
        """Signed candidate curvatures ``(2k + 1,)``: ``1 / (alpha_i R)``, straight last."""
        return self._curvatures

    @property
    def headings(self) -> FloatArray:
        """Skeleton orientations ``(orientations,)``: ``2 pi i / lambda``, i = 1..lambda."""
        i = np.arange(1, self.orientations + 1, dtype=np.float64)
        return np.asarray(np.mod(2.0 * np.pi * i / self.orientations, 2.0 * np.pi))


def _candidate_curvatures(k: int, min_radius: float) -> FloatArray:
    i = np.arange(1, 2 * k + 1)
    # +1, -1, +1, ...: a sign, not numpy's power (whose loop depends on the CPU).
    sign = np.where(i % 2 == 1, 1.0, -1.0)
    # math.cos is the C library's, as rdw_core.libm's is, without numba for 2k numbers.
    angles = np.pi / (2 * k) * np.floor((i - 1) / 2)
    alpha = sign / np.array([math.cos(a) for a in angles.tolist()])
    curv = np.empty(2 * k + 1)
    curv[:-1] = 1.0 / (alpha * min_radius)
    curv[-1] = 0.0
    curv.setflags(write=False)
    return curv
