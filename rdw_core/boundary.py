"""Reset geometry of a room for one buffer distance, as flat arrays.

A reset is due when the user is within ``buffer`` of a wall or obstacle edge and heading
toward it (OpenRDW's trigger rule). The set where that can happen is the union of one
capsule per edge. Rings are oriented so that the walkable side is on the left of every
edge; a path from the walkable side enters a capsule through the edge's inner offset
segment or, at a reflex corner, through the corner's circle. Those pieces are all the
kernels in :mod:`rdw_core.contact` need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from rdw_core.params import FloatArray

VERTEX_RULE_DEG = 89.0  # OpenRDW: a corner triggers when less than 89 degrees off heading
_COS_VERTEX_RULE = math.cos(math.radians(VERTEX_RULE_DEG))


class Clearance:
    """Edges, offsets and reflex corners of a walkable region for one ``buffer``.

    Attributes (all float64):

    - ``edge_a`` ``(E, 2)`` edge starts, ``edge_d`` ``(E, 2)`` edge vectors,
      ``edge_n`` ``(E, 2)`` unit normals pointing into the walkable side;
    - ``offset_a`` ``(E, 2)``: ``edge_a + buffer * edge_n`` (the inner offset segments
      share ``edge_d``);
    - ``vertices`` ``(V, 2)`` every ring vertex, ``reflex`` ``(R, 2)`` the vertices where the
      walkable region is non-convex (only their circles bound the capsules' union).
    """

    __slots__ = (
        "_edge_rows",
        "buffer",
        "edge_a",
        "edge_d",
        "edge_len2",
        "edge_n",
        "offset_a",
        "reflex",
        "region",
        "rule_vertices",
        "vertices",
    )

    def __init__(self, walkable: Polygon | MultiPolygon, buffer: float) -> None:
        starts: list[FloatArray] = []
        reflex: list[FloatArray] = []
        wide: list[FloatArray] = []
        for ring in _rings(walkable):
            pts = np.asarray(ring.coords[:-1], dtype=np.float64)
            nxt = np.roll(pts, -1, axis=0)
            prv = np.roll(pts, 1, axis=0)
            d_in = pts - prv
            d_out = nxt - pts
            turn = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
            reflex.append(pts[turn < -1e-12])
            # Corners where the vertex rule can fire on its own: reflex ones, and convex
            # ones wider than a right angle (at a right or sharper corner, heading toward
            # the vertex means heading toward one of its edges, inside that edge's band).
            straight_on = np.einsum("ij,ij->i", d_in, d_out) > 0
            wide.append(pts[(turn < -1e-12) | ((turn > 1e-12) & straight_on)])
            starts.append(np.concatenate([pts, nxt], axis=1))
        seg = np.concatenate(starts, axis=0)
        self.buffer = float(buffer)
        self.edge_a = np.ascontiguousarray(seg[:, :2])
        self.edge_d = np.ascontiguousarray(seg[:, 2:] - seg[:, :2])
        self.edge_len2 = np.einsum("ij,ij->i", self.edge_d, self.edge_d)
        length = np.sqrt(self.edge_len2)
        self.edge_n = np.stack([-self.edge_d[:, 1], self.edge_d[:, 0]], axis=1) / length[:, None]
        self.offset_a = self.edge_a + buffer * self.edge_n
        self.vertices = np.ascontiguousarray(self.edge_a)
        self.reflex = np.concatenate(reflex, axis=0) if reflex else np.empty((0, 2))
        self.rule_vertices = np.concatenate(wide, axis=0) if wide else np.empty((0, 2))
        self.region = walkable
        shapely.prepare(self.region)  # many point-in-region queries follow
        # Plain-float rows for the one-pose check the room server runs on every pose.
        self._edge_rows = [
            (
                float(a[0]),
                float(a[1]),
                float(d[0]),
                float(d[1]),
                float(n[0]),
                float(n[1]),
                float(l2),
            )
            for a, d, n, l2 in zip(
                self.edge_a, self.edge_d, self.edge_n, self.edge_len2, strict=True
            )
        ]

    def kernel_arrays(self, ndim: int) -> KernelArrays:
        """The geometry as the contact kernel reads it (edges on the last axis)."""
        del ndim  # one space: plain (E,) arrays broadcast against any pose shape
        return KernelArrays.of(self.edge_a, self.edge_d, self.edge_n, self.edge_len2, self.reflex)

    def inside(self, x: FloatArray | float, y: FloatArray | float) -> Any:
        """Boolean array: the points lie in the walkable region (boundary included)."""
        return shapely.intersects_xy(self.region, x, y)

    def wall_distance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Distance ``(N,)`` from each point to the nearest wall or obstacle edge."""
        px = np.asarray(x, dtype=np.float64)[..., None] - self.edge_a[:, 0]
        py = np.asarray(y, dtype=np.float64)[..., None] - self.edge_a[:, 1]
        u = np.clip((px * self.edge_d[:, 0] + py * self.edge_d[:, 1]) / self.edge_len2, 0.0, 1.0)
        dx = px - u * self.edge_d[:, 0]
        dy = py - u * self.edge_d[:, 1]
        return np.asarray(np.sqrt(dx * dx + dy * dy).min(axis=-1))

    def reset_due_one(self, x: float, y: float, heading: float) -> bool:
        """:meth:`reset_due` for one pose, in plain Python: numpy's per-call overhead
        dominates for a single pose and a few dozen edges."""
        if len(self._edge_rows) > 256:
            return bool(self.reset_due(np.array([x]), np.array([y]), np.array([heading]))[0])
        b = self.buffer
        hx, hy = math.cos(heading), math.sin(heading)
        cos_limit = _COS_VERTEX_RULE
        for ax, ay, dx, dy, nx, ny, l2 in self._edge_rows:
            px, py = x - ax, y - ay
            dist = px * nx + py * ny
            if -1e-9 <= dist <= b:  # the walkable side only; beyond the wall is 'outside'
                u = (px * dx + py * dy) / l2
                if 0.0 <= u <= 1.0 and hx * nx + hy * ny < 0.0:
                    return True
            vx, vy = -px, -py
            r2 = vx * vx + vy * vy
            if r2 <= b * b:
                r = math.sqrt(r2)
                if r == 0.0 or (vx * hx + vy * hy) / r > cos_limit:
                    return True
        return not bool(self.inside(x, y))

    def reset_due(self, x: FloatArray, y: FloatArray, heading: FloatArray) -> Any:
        """OpenRDW's trigger rule for ``(N,)`` poses: boolean ``(N,)``.

        Due when an edge is within ``buffer`` with the foot of the perpendicular on it and
        the heading points toward it, or a vertex is within ``buffer`` and less than 89
        degrees off the heading; also when the point has left the walkable region.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        hx = np.cos(heading)[..., None]
        hy = np.sin(heading)[..., None]
        px = x[..., None] - self.edge_a[:, 0]
        py = y[..., None] - self.edge_a[:, 1]
        u = (px * self.edge_d[:, 0] + py * self.edge_d[:, 1]) / self.edge_len2
        dist = px * self.edge_n[:, 0] + py * self.edge_n[:, 1]
        toward = hx * self.edge_n[:, 0] + hy * self.edge_n[:, 1] < 0.0
        edge_hit = (u >= 0.0) & (u <= 1.0) & (dist >= -1e-9) & (dist <= self.buffer) & toward
        vx = self.vertices[:, 0] - x[..., None]
        vy = self.vertices[:, 1] - y[..., None]
        r = np.hypot(vx, vy)
        cos_off = (vx * hx + vy * hy) / np.maximum(r, 1e-12)
        vertex_hit = (r <= self.buffer) & (cos_off > np.cos(np.radians(VERTEX_RULE_DEG)))
        due = edge_hit.any(axis=-1) | vertex_hit.any(axis=-1)
        return due | ~self.inside(x, y)


def _rings(geom: Polygon | MultiPolygon) -> list[Any]:
    polys = [geom] if isinstance(geom, Polygon) else list(geom.geoms)
    rings: list[Any] = []
    for p in polys:
        rings.append(p.exterior)
        rings.extend(p.interiors)
    return rings


@dataclass(frozen=True)
class KernelArrays:
    """Coordinates split into x and y arrays, edges (or corners) on the last axis."""

    edge_ax: FloatArray
    edge_ay: FloatArray
    edge_dx: FloatArray
    edge_dy: FloatArray
    edge_nx: FloatArray
    edge_ny: FloatArray
    edge_len2: FloatArray
    reflex_x: FloatArray
    reflex_y: FloatArray

    @property
    def has_reflex(self) -> bool:
        return bool(self.reflex_x.shape[-1] > 0)

    @classmethod
    def of(
        cls, a: FloatArray, d: FloatArray, n: FloatArray, len2: FloatArray, reflex: FloatArray
    ) -> KernelArrays:
        return cls(
            a[..., 0], a[..., 1], d[..., 0], d[..., 1], n[..., 0], n[..., 1], len2,
            reflex[..., 0], reflex[..., 1],
        )  # fmt: skip

    def expanded(self, ndim: int) -> KernelArrays:
        """Insert axes after the leading group axis so poses of ``ndim`` dims broadcast."""

        def grow(arr: FloatArray) -> FloatArray:
            return arr.reshape(arr.shape[:1] + (1,) * (ndim - 1) + arr.shape[1:])

        return KernelArrays(*(grow(getattr(self, f)) for f in self.__dataclass_fields__))


# Padding for stacked spaces: a unit edge and a corner so far away no path reaches them.
_FAR = 1e7


class ClearanceStack:
    """Several spaces' clearances padded to one shape, for one kernel call over all users.

    Poses passed with a stack carry the space index on their leading axis.
    """

    __slots__ = ("_arrays", "buffer", "members")

    def __init__(self, members: tuple[Clearance, ...]) -> None:
        if not members:
            raise ValueError("a clearance stack needs at least one space")
        buffers = {m.buffer for m in members}
        if len(buffers) != 1:
            raise ValueError("every space in a stack must use the same buffer")
        self.buffer = members[0].buffer
        self.members = members
        e = max(len(m.edge_a) for m in members)
        r = max(len(m.reflex) for m in members)
        g = len(members)
        a = np.full((g, e, 2), _FAR)
        d = np.zeros((g, e, 2))
        d[..., 0] = 1.0
        nrm = np.zeros((g, e, 2))
        nrm[..., 1] = 1.0
        len2 = np.ones((g, e))
        reflex = np.full((g, r, 2), _FAR)
        for i, m in enumerate(members):
            ne, nr = len(m.edge_a), len(m.reflex)
            a[i, :ne], d[i, :ne], nrm[i, :ne], len2[i, :ne] = (
                m.edge_a,
                m.edge_d,
                m.edge_n,
                m.edge_len2,
            )
            reflex[i, :nr] = m.reflex
        self._arrays = KernelArrays.of(a, d, nrm, len2, reflex)

    def kernel_arrays(self, ndim: int) -> KernelArrays:
        return self._arrays.expanded(max(ndim, 1))

    def inside(self, x: FloatArray, y: FloatArray) -> Any:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        shape = np.broadcast_shapes(x.shape, y.shape)
        xb, yb = np.broadcast_to(x, shape), np.broadcast_to(y, shape)
        if shape[0] != len(self.members):
            raise ValueError("poses for a stack need the space index on their first axis")
        return np.stack([m.inside(xb[i], yb[i]) for i, m in enumerate(self.members)])


@lru_cache(maxsize=64)
def stack_clearances(members: tuple[Clearance, ...]) -> ClearanceStack:
    """A (cached) stack of the given clearances; rooms ask for the same set repeatedly."""
    return ClearanceStack(members)
