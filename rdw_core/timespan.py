"""Sec. 3.1: time span before a reset is due, for batches of poses."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from rdw_core.contact import contact_distance
from rdw_core.errors import InvalidInputError
from rdw_core.params import ControllerParams, FloatArray
from rdw_core.space import PhysicalSpace

IntArray = npt.NDArray[np.intp]

# Bound the (poses x candidates x edges) temporaries to a few tens of MB.
_CHUNK_ELEMENTS = 1 << 21


def as_poses(poses: Any) -> FloatArray:
    """``poses`` as a float64 ``(N, 3)`` array of ``(x, y, heading)``."""
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInputError(f"poses must have shape (N, 3), got {arr.shape}")
    return arr


def candidate_lengths(space: PhysicalSpace, poses: Any, params: ControllerParams) -> FloatArray:
    """Physical path length ``(N, 2k + 1)`` before a reset along each candidate curve."""
    p = as_poses(poses)
    clearance = space.clearance(params.buffer)
    curv = params.curvatures
    per_pose = max(1, len(curv) * max(1, len(clearance.edge_a) + len(clearance.reflex)))
    step = max(1, _CHUNK_ELEMENTS // per_pose)
    out = np.empty((len(p), len(curv)))
    for start in range(0, len(p), step):
        chunk = p[start : start + step]
        out[start : start + step] = contact_distance(
            clearance, chunk[:, 0:1], chunk[:, 1:2], chunk[:, 2:3], curv[None, :]
        )
    return out


def candidate_walk_times(
    space: PhysicalSpace, poses: Any, speed: Any, params: ControllerParams
) -> FloatArray:
    """Walk time ``(N, 2k + 1)`` along each candidate: ``l_i g_t^max / v`` (eq. 3-4).

    ``speed`` is the virtual walking speed in m/s, a scalar or ``(N,)``.
    """
    lengths = candidate_lengths(space, poses, params)
    v = np.broadcast_to(np.asarray(speed, dtype=np.float64), (len(lengths),))
    if not (np.isfinite(v).all() and (v > 0).all()):
        raise InvalidInputError("speed must be finite and positive")
    return np.asarray(lengths * (params.gain_t_max / v)[:, None])


def max_walk_time(
    space: PhysicalSpace, poses: Any, speed: Any, params: ControllerParams
) -> tuple[FloatArray, IntArray]:
    """``T_max`` for each pose ``(N,)`` and the index ``(N,)`` of the candidate giving it.

    Candidate ``i < 2k`` has curvature ``params.curvatures[i]``; index ``2k`` is straight.
    A path that never meets an obstacle gives ``inf``.
    """
    times = candidate_walk_times(space, poses, speed, params)
    best = np.argmax(times, axis=1)
    return times[np.arange(len(times)), best], best
