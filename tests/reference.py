"""Slow, obviously-correct references for the vectorised kernels.

Paths are sampled densely and tested with shapely containment in the buffered walkable
region, then the first exit is refined by bisection.
"""

from __future__ import annotations

import numpy as np
import shapely

from rdw_core.params import FloatArray
from rdw_core.space import PhysicalSpace


def path_points(
    x: float, y: float, heading: float, curvature: float, s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Points after arc lengths ``s`` along the path of signed ``curvature``."""
    if abs(curvature) < 1e-12:
        return x + s * np.cos(heading), y + s * np.sin(heading)
    r = 1.0 / curvature
    phi = heading + curvature * s
    return x + r * (np.sin(phi) - np.sin(heading)), y - r * (np.cos(phi) - np.cos(heading))


def reference_contact(
    space: PhysicalSpace,
    buffer: float,
    x: float,
    y: float,
    heading: float,
    curvature: float,
    step: float = 0.005,
) -> float:
    """First arc length at which the path leaves the region buffered by ``buffer``."""
    region = space.walkable.buffer(-buffer, quad_segs=128)
    shapely.prepare(region)
    limit = 2 * np.pi / abs(curvature) if abs(curvature) > 1e-12 else 200.0
    s = np.arange(0.0, limit + step, step)
    px, py = path_points(x, y, heading, curvature, s)
    inside = shapely.contains_xy(region, px, py)
    out = np.flatnonzero(~inside)
    if len(out) == 0:
        return float("inf")
    hi = float(s[out[0]])
    lo = max(hi - step, 0.0)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        mx, my = path_points(x, y, heading, curvature, np.array([mid]))
        if shapely.contains_xy(region, mx[0], my[0]):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
