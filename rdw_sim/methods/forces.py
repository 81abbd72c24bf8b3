"""Shared pieces of the comparison methods: wall forces, reset to gradient, steering."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rdw_core.boundary import FAR
from rdw_core.params import FloatArray

if TYPE_CHECKING:
    from rdw_sim.batch import Batch
    from rdw_sim.geometry import SlotGeometry

IndexArray = npt.NDArray[np.intp]
DEG = math.pi / 180.0


def wall_force(geo: SlotGeometry, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Negative gradient of sum 1/d over the nearest point of every edge (Thomas et al.),
    at points ``(..., n)`` in the slots of ``geo``.

    Padded edges (at :data:`~rdw_core.boundary.FAR`) add terms of about 1e-12.
    """
    rx, ry, d = geo.nearest(x, y)
    d3 = np.maximum(d, 1e-3) ** 3
    return (rx / d3).sum(axis=-1), (ry / d3).sum(axis=-1)


def reset_to_gradient(batch: Batch, trials: IndexArray) -> FloatArray:
    """R2G for every user of ``trials``: headings ``(len(trials), n)``."""
    return gradient_heading(batch.geo, batch.px[trials], batch.py[trials])


def gradient_heading(geo: SlotGeometry, x: FloatArray, y: FloatArray) -> FloatArray:
    """R2G: face the APF force; if that points into the nearest wall, face the wall's
    inward normal. Points ``(..., n)`` in the slots of ``geo``."""
    fx, fy = wall_force(geo, x, y)
    _, _, d = geo.nearest(x, y)
    k = np.argmin(d, axis=-1)[..., None]
    nx = np.take_along_axis(np.broadcast_to(geo.nx, d.shape), k, axis=-1)[..., 0]
    ny = np.take_along_axis(np.broadcast_to(geo.ny, d.shape), k, axis=-1)[..., 0]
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
    """Signed angle from each physical heading to a point, and the distance to it."""
    dx, dy = tx - batch.px, ty - batch.py
    bearing = np.remainder(np.arctan2(dy, dx) - batch.ph + np.pi, 2 * np.pi) - np.pi
    return bearing, np.hypot(dx, dy)


def pad_rows(rows: list[FloatArray], fill: float) -> FloatArray:
    """Ragged per-user rows as one ``(n, width)`` array, padded with ``fill``."""
    width = max(len(r) for r in rows)
    return np.array([np.pad(r, (0, width - len(r)), constant_values=fill) for r in rows])


def pad_points(rows: list[FloatArray]) -> FloatArray:
    """Per-user point coordinates padded with :data:`~rdw_core.boundary.FAR`."""
    return pad_rows(rows, FAR)
