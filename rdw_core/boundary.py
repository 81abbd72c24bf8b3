"""Reset geometry of a room for one buffer distance, as flat arrays, and the reset rule.

A reset is due when the user is within ``buffer`` of a wall or obstacle edge and heading
toward it, or within ``buffer`` of a corner and less than 89 degrees off it (OpenRDW's
trigger rule), or outside the walkable region. :func:`reset_due` is that rule, written once
over arrays; :class:`Clearance` holds one room's arrays, :class:`ClearanceStack` several
rooms' padded to one shape so one call serves users in different rooms.

The set where the rule can fire is the union of one capsule per edge. Rings are oriented
so that the walkable side is on the left of every edge; a path from the walkable side
enters a capsule through the edge's inner offset segment or, at a reflex corner, through
the corner's circle. Those pieces are all the kernels in :mod:`rdw_core.contact` need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
import shapely.ops
from shapely.geometry import MultiPolygon, Polygon

from rdw_core import libm
from rdw_core.errors import RdwError
from rdw_core.params import FloatArray

BoolArray = npt.NDArray[np.bool_]

VERTEX_RULE_DEG = 89.0  # OpenRDW: a corner triggers when less than 89 degrees off heading
COS_VERTEX_RULE = math.cos(math.radians(VERTEX_RULE_DEG))

# heading_not_due's search: 5 degree steps either way, round to the back.
NOT_DUE_STEP = math.pi / 36
NOT_DUE_STEPS = 36
# Up to this many edges the one-pose checks run in plain Python; beyond, numpy and shapely
# win over the loop.
ONE_POSE_EDGES = 256
# The one-pose checks' grid of clear cells (see Clearance.clear_at): at most this many
# cells a side, and a cell counts as clear only this much farther from the walls than the
# buffer and its own half-diagonal (shapely's distance is rounded; this is far above that).
CLEAR_CELLS = 64
CLEAR_MARGIN = 1e-6
# Shewchuk's bound on the rounding error of a 2D orientation's sign: (3 + 16 eps) eps.
ORIENTATION_ERROR = (3.0 + 16.0 * 2.0**-53) * 2.0**-53

# Where padding sits: a unit edge and a corner this far out are never near a user, since
# valid rooms lie within rdw_core.space.MAX_COORD (1e4 m) of the origin.
FAR = 1e6


@dataclass(frozen=True)
class KernelArrays:
    """A room's geometry split into x and y arrays, edges (or corners) on the last axis.

    ``reflex_*`` are the corners where the walkable region is non-convex (their circles
    bound the capsules' union); ``rule_*`` the corners where the vertex rule can fire on
    its own (see :func:`rule_vertices`). Padded entries have ``valid`` False.
    """

    edge_ax: FloatArray
    edge_ay: FloatArray
    edge_dx: FloatArray
    edge_dy: FloatArray
    edge_nx: FloatArray
    edge_ny: FloatArray
    edge_len2: FloatArray
    reflex_x: FloatArray
    reflex_y: FloatArray
    rule_x: FloatArray
    rule_y: FloatArray
    valid: BoolArray

    @property
    def has_reflex(self) -> bool:
        return bool(self.reflex_x.shape[-1] > 0)

    def expanded(self, ndim: int) -> KernelArrays:
        """Insert axes after the leading group axis so poses of ``ndim`` dims broadcast."""

        def grow(arr: Any) -> Any:
            return arr.reshape(arr.shape[:1] + (1,) * (ndim - 1) + arr.shape[1:])

        return KernelArrays(*(grow(getattr(self, f.name)) for f in fields(self)))


@dataclass(frozen=True)
class PackedGeometry:
    """One or more rooms' edges and reflex corners as ``(G, E)`` and ``(G, R)`` C arrays,
    room ``g`` using its first ``edge_count[g]`` and ``reflex_count[g]``: what the compiled
    contact kernel (:mod:`rdw_core.contact_kernel`) reads."""

    edge_ax: FloatArray
    edge_ay: FloatArray
    edge_dx: FloatArray
    edge_dy: FloatArray
    edge_nx: FloatArray
    edge_ny: FloatArray
    edge_len2: FloatArray
    edge_count: npt.NDArray[np.intp]
    reflex_x: FloatArray
    reflex_y: FloatArray
    reflex_count: npt.NDArray[np.intp]

    @classmethod
    def of(
        cls, geo: KernelArrays, edge_count: list[int], reflex_count: list[int]
    ) -> PackedGeometry:
        g = len(edge_count)

        def rows(arr: FloatArray) -> FloatArray:
            return np.ascontiguousarray(np.reshape(arr, (g, -1)), dtype=np.float64)

        return cls(
            rows(geo.edge_ax), rows(geo.edge_ay), rows(geo.edge_dx), rows(geo.edge_dy),
            rows(geo.edge_nx), rows(geo.edge_ny), rows(geo.edge_len2),
            np.array(edge_count, dtype=np.intp), rows(geo.reflex_x), rows(geo.reflex_y),
            np.array(reflex_count, dtype=np.intp),
        )  # fmt: skip


def reset_due(
    geo: KernelArrays, buffer: float, x: Any, y: Any, heading: Any, inside: Any
) -> BoolArray:
    """OpenRDW's trigger rule: boolean, of the poses' shape.

    ``geo``'s arrays broadcast against ``x[..., None]`` (edges on the last axis);
    ``inside`` says which poses lie in the walkable region (the caller's one inside test).
    Due when an edge is within ``buffer`` with the foot of the perpendicular on it and the
    heading points toward it, or a rule corner is within ``buffer`` and less than 89
    degrees off the heading, or the pose is outside.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    hx = libm.cos(heading)[..., None]
    hy = libm.sin(heading)[..., None]
    px = x[..., None] - geo.edge_ax
    py = y[..., None] - geo.edge_ay
    u = (px * geo.edge_dx + py * geo.edge_dy) / geo.edge_len2
    dist = px * geo.edge_nx + py * geo.edge_ny
    toward = hx * geo.edge_nx + hy * geo.edge_ny < 0.0
    due = ((u >= 0) & (u <= 1) & (dist >= -1e-9) & (dist <= buffer) & toward).any(axis=-1)
    if geo.rule_x.shape[-1]:
        vx = geo.rule_x - x[..., None]
        vy = geo.rule_y - y[..., None]
        r = np.sqrt(vx * vx + vy * vy)
        cos_off = (vx * hx + vy * hy) / np.maximum(r, 1e-12)
        due |= ((r <= buffer) & (cos_off > COS_VERTEX_RULE)).any(axis=-1)
    return np.asarray(due | ~np.asarray(inside, dtype=bool))


class Clearance:
    """Edges, offsets and corners of a walkable region for one ``buffer``.

    Attributes (all float64):

    - ``edge_a`` ``(E, 2)`` edge starts, ``edge_d`` ``(E, 2)`` edge vectors,
      ``edge_ends`` ``(E, 4)`` each edge's two ends as the rings give them (start + vector
      can miss the end by an ulp, and a point test must see a vertex as the same point
      both times), ``edge_n`` ``(E, 2)`` unit normals pointing into the walkable side;
    - ``offset_a`` ``(E, 2)``: ``edge_a + buffer * edge_n`` (the inner offset segments
      share ``edge_d``);
    - ``reflex`` ``(R, 2)`` the vertices where the walkable region is non-convex;
      ``rule_vertices`` ``(W, 2)`` those where the vertex rule can fire on its own.
    """

    __slots__ = (
        "_arrays",
        "_clear_cells",
        "_core",
        "_deepest",
        "_edge_rows",
        "_end_rows",
        "_rule_rows",
        "buffer",
        "edge_a",
        "edge_d",
        "edge_ends",
        "edge_len2",
        "edge_n",
        "offset_a",
        "packed",
        "reflex",
        "region",
        "rule_vertices",
    )

    def __init__(self, walkable: Polygon | MultiPolygon, buffer: float) -> None:
        corners = _Corners(walkable)
        self.buffer = float(buffer)
        self.edge_a = np.ascontiguousarray(corners.pts)
        self.edge_d = np.ascontiguousarray(corners.d_out)
        self.edge_len2 = np.einsum("ij,ij->i", self.edge_d, self.edge_d)
        length = np.sqrt(self.edge_len2)
        self.edge_n = np.stack([-self.edge_d[:, 1], self.edge_d[:, 0]], axis=1) / length[:, None]
        self.offset_a = self.edge_a + buffer * self.edge_n
        self.reflex = corners.pts[corners.reflex]
        self.rule_vertices = corners.rule_vertices(buffer)
        self.region = walkable
        shapely.prepare(self.region)  # many point-in-region queries follow
        self._arrays = _arrays(
            self.edge_a, self.edge_d, self.edge_n, self.edge_len2, self.reflex,
            self.rule_vertices, np.ones(len(self.edge_a), dtype=bool),
        )  # fmt: skip
        self.packed = PackedGeometry.of(self._arrays, [len(self.edge_a)], [len(self.reflex)])
        # Plain-float rows for the one-pose check the room server runs on every pose.
        self._edge_rows = [
            (float(a[0]), float(a[1]), float(d[0]), float(d[1]), float(n[0]), float(n[1]),
             float(l2))
            for a, d, n, l2 in zip(
                self.edge_a, self.edge_d, self.edge_n, self.edge_len2, strict=True
            )
        ]  # fmt: skip
        self._rule_rows = [(float(v[0]), float(v[1])) for v in self.rule_vertices]
        self.edge_ends = np.ascontiguousarray(np.hstack([corners.pts, corners.next_pts]))
        self._end_rows = [
            (float(ax), float(ay), float(bx), float(by)) for ax, ay, bx, by in self.edge_ends
        ]
        self._clear_cells: tuple[float, float, float, int, int, bytes] | None = None
        self._core: Polygon | MultiPolygon | None = None  # built on first need (core)
        self._deepest: tuple[float, float, float] | None = None  # likewise (deepest)

    @property
    def arrays(self) -> KernelArrays:
        """The geometry as the kernels read it: plain ``(E,)`` arrays."""
        return self._arrays

    def kernel_arrays(self, ndim: int) -> KernelArrays:
        """The geometry as the contact kernel reads it (edges on the last axis)."""
        del ndim  # one space: plain (E,) arrays broadcast against any pose shape
        return self._arrays

    def inside(self, x: FloatArray | float, y: FloatArray | float) -> Any:
        """Boolean array: the points lie in the walkable region (boundary included)."""
        return shapely.intersects_xy(self.region, x, y)

    def clear_at(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies in a cell of the room's grid that is wholly inside and
        farther than the buffer from every wall: there no reset is due whatever the
        heading, and the one-pose checks answer at once (most poses of a game, in the
        middle of the floor; a room of many edges otherwise loops over all of them).
        False everywhere until :meth:`prepare_one_pose_checks` has built the grid."""
        grid = self._clear_cells
        if grid is None:
            return False
        x0, y0, inv, nx, ny, clear = grid
        fx, fy = (x - x0) * inv, (y - y0) * inv
        if not (0.0 <= fx < nx and 0.0 <= fy < ny):  # off the grid (NaN too)
            return False
        return clear[int(fy) * nx + int(fx)] == 1

    def prepare_one_pose_checks(self) -> None:
        """Build :meth:`clear_at`'s grid (at most :data:`CLEAR_CELLS` a side): a cell is
        clear when its centre is inside and more than the buffer plus its half-diagonal
        (plus :data:`CLEAR_MARGIN`) from the boundary, so every point of it is inside and
        farther than the buffer from every edge and corner.

        The room server does this where it loads a table, off its event loop, before the
        table is shared (the simulator and the controller never do: their lookups would
        not repay the build). It works on its own copy of the region: a prepared geometry
        (``self.region``) used by two threads at once corrupts GEOS's heap, and the event
        loop may be testing points against this one meanwhile."""
        region = shapely.from_wkb(shapely.to_wkb(self.region))
        boundary = region.boundary
        shapely.prepare(region)
        shapely.prepare(boundary)
        minx, miny, maxx, maxy = region.bounds
        size = max(maxx - minx, maxy - miny) / CLEAR_CELLS
        nx = max(1, math.ceil((maxx - minx) / size))
        ny = max(1, math.ceil((maxy - miny) / size))
        cx = minx + (np.arange(nx) + 0.5) * size
        cy = miny + (np.arange(ny) + 0.5) * size
        gx, gy = np.meshgrid(cx, cy)  # row j, column i: cell j * nx + i
        points = shapely.points(gx.ravel(), gy.ravel())
        need = self.buffer + size * math.sqrt(0.5) + CLEAR_MARGIN
        # Not within ``need`` of the boundary (dwithin on a prepared boundary: a twentieth
        # of the time shapely.distance takes in a room of 10,000 vertices).
        clear = ~shapely.dwithin(boundary, points, need) & shapely.intersects(region, points)
        self._clear_cells = (minx, miny, 1.0 / size, nx, ny, clear.astype(np.uint8).tobytes())

    def inside_one(self, x: float, y: float) -> bool:
        """:meth:`inside` for one point, in plain Python: shapely's per-call overhead is
        most of a pose's check in a room of a few dozen edges. A point in a clear cell
        (:meth:`clear_at`) is inside; else crossings of a ray toward +x over every ring
        (even-odd, so holes and separate parts count right); a vertex or a point on a
        horizontal edge is inside, as the boundary is, and a point within rounding of any
        other edge gets shapely's exact answer."""
        if self.clear_at(x, y):
            return True
        if len(self._edge_rows) > ONE_POSE_EDGES:
            return bool(shapely.intersects_xy(self.region, x, y))
        crossings = False
        for ax, ay, bx, by in self._end_rows:
            if ay == y and ax == x:
                return True  # a vertex (a highest one straddles nothing)
            if (ay > y) != (by > y):  # straddles the ray's line (half-open: each vertex once)
                # Where the edge crosses that line, against x: the sign of a cross product.
                left, right = (bx - ax) * (y - ay), (by - ay) * (x - ax)
                side = left - right
                if abs(side) <= ORIENTATION_ERROR * (abs(left) + abs(right)):
                    # Within rounding of the edge's line (Shewchuk's error bound): the sign
                    # is not to be trusted, and shapely's exact predicate decides.
                    return bool(shapely.intersects_xy(self.region, x, y))
                if (side > 0.0) == (by > ay):
                    crossings = not crossings
            elif ay == y == by and min(ax, bx) <= x <= max(ax, bx):
                return True  # on a horizontal edge
        return crossings

    def deepest(self) -> float:
        """How far from every wall the point farthest from them lies: the radius of the
        largest circle inside the walkable region (found to a thousandth of its size, so
        a little short of the exact radius, never beyond it)."""
        return self._inscribed()[2]

    def deepest_point(self) -> tuple[float, float]:
        """The centre of that circle."""
        x, y, _ = self._inscribed()
        return x, y

    def _inscribed(self) -> tuple[float, float, float]:
        if self._deepest is None:
            circle = shapely.maximum_inscribed_circle(self.region)
            (x, y), _ = shapely.get_coordinates(circle)
            self._deepest = (float(x), float(y), float(shapely.length(circle)))
        return self._deepest

    def core(self) -> Polygon | MultiPolygon:
        """The floor at least ``buffer`` from every wall (built on first need)."""
        if self._core is None:
            self._core = self.region.buffer(-self.buffer)
        return self._core

    def heading_not_due(self, x: float, y: float, heading: float) -> float:
        """``heading``, or else the nearest heading to it (in steps of 5 degrees, left
        first) that is not due from ``(x, y)``; :meth:`inward_heading` where every heading
        is due (outside the room, or in a gap narrower than the buffer)."""
        steps = np.arange(1, NOT_DUE_STEPS + 1)
        offsets = np.concatenate([[0.0], np.ravel(np.c_[steps, -steps])]) * NOT_DUE_STEP
        candidates = heading + offsets
        n = len(candidates)
        due = self.reset_due(np.full(n, float(x)), np.full(n, float(y)), candidates)
        free = np.flatnonzero(~due)
        return float(candidates[free[0]]) if len(free) else self.inward_heading(x, y)

    def inward_heading(self, x: float, y: float) -> float:
        """The heading from ``(x, y)`` straight to the nearest point clear of every wall by
        the buffer: the way back in for someone outside the room, or with no path that is
        not due at once (every walk zero long, so the longest says nothing)."""
        core = self.core()
        if core.is_empty:
            core = self.region
        here = shapely.Point(x, y)
        _, there = shapely.ops.nearest_points(here, core)
        if there.distance(here) <= 1e-9:  # clear already: face the middle of the free floor
            there = core.representative_point()
        return math.atan2(there.y - y, there.x - x)

    def wall_distance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Distance ``(N,)`` from each point to the nearest wall or obstacle edge."""
        px = np.asarray(x, dtype=np.float64)[..., None] - self.edge_a[:, 0]
        py = np.asarray(y, dtype=np.float64)[..., None] - self.edge_a[:, 1]
        u = np.clip((px * self.edge_d[:, 0] + py * self.edge_d[:, 1]) / self.edge_len2, 0.0, 1.0)
        dx = px - u * self.edge_d[:, 0]
        dy = py - u * self.edge_d[:, 1]
        return np.asarray(np.sqrt(dx * dx + dy * dy).min(axis=-1))

    def reset_due(self, x: Any, y: Any, heading: Any) -> BoolArray:
        """:func:`reset_due` for poses of any shape in this room."""
        return reset_due(self._arrays, self.buffer, x, y, heading, self.inside(x, y))

    def reset_due_one(self, x: float, y: float, heading: float, inside: bool | None = None) -> bool:
        """:meth:`reset_due` for one pose, in plain Python: numpy's per-call overhead
        dominates for a single pose and a few dozen edges. ``inside``, when the caller
        has already tested the point, saves a second test. Nothing is due in a clear cell
        (:meth:`clear_at`)."""
        if self.clear_at(x, y):
            return False
        if len(self._edge_rows) > ONE_POSE_EDGES:
            return bool(self.reset_due(np.array([x]), np.array([y]), np.array([heading]))[0])
        b = self.buffer
        hx, hy = math.cos(heading), math.sin(heading)
        for ax, ay, dx, dy, nx, ny, l2 in self._edge_rows:
            px, py = x - ax, y - ay
            dist = px * nx + py * ny
            if -1e-9 <= dist <= b and hx * nx + hy * ny < 0.0:
                u = (px * dx + py * dy) / l2
                if 0.0 <= u <= 1.0:
                    return True
        for rx, ry in self._rule_rows:
            vx, vy = rx - x, ry - y
            r = math.sqrt(vx * vx + vy * vy)
            if r <= b and (vx * hx + vy * hy) / max(r, 1e-12) > COS_VERTEX_RULE:
                return True
        return not (self.inside_one(x, y) if inside is None else inside)


class _Corners:
    """Every ring vertex of a walkable region, in ring order, with its two edges.

    Vertex ``i`` starts edge ``i`` (``d_out[i]``) and ends edge ``prev[i]`` (``d_in[i]``).
    """

    def __init__(self, walkable: Polygon | MultiPolygon) -> None:
        pts, prv, nxt, prev_index = [], [], [], []
        offset = 0
        for ring in _rings(walkable):
            ring_pts = np.asarray(ring.coords[:-1], dtype=np.float64)
            n = len(ring_pts)
            pts.append(ring_pts)
            prv.append(np.roll(ring_pts, 1, axis=0))
            nxt.append(np.roll(ring_pts, -1, axis=0))
            prev_index.append(offset + (np.arange(n) - 1) % n)
            offset += n
        self.pts = np.concatenate(pts, axis=0)
        self.next_pts = np.concatenate(nxt, axis=0)
        self.d_in = self.pts - np.concatenate(prv, axis=0)
        self.d_out = self.next_pts - self.pts
        self.prev = np.concatenate(prev_index)
        turn = self.d_in[:, 0] * self.d_out[:, 1] - self.d_in[:, 1] * self.d_out[:, 0]
        self.reflex = turn < -1e-12
        self.convex = turn > 1e-12
        self.straight_on = np.einsum("ij,ij->i", self.d_in, self.d_out) > 0

    def rule_vertices(self, buffer: float) -> FloatArray:
        """Corners ``(W, 2)`` where the vertex rule can fire when no edge rule does.

        At a convex corner of a right angle or sharper, heading toward the corner from
        within ``buffer`` of it means heading toward one of its two edges, with the foot
        of the perpendicular on it: the edge rule fires already. That holds when both
        edges are at least ``buffer`` long and no other edge comes within ``buffer`` of
        the corner (so the walkable points near it are those of the corner's own wedge).
        Every other corner is kept: reflex ones, wider convex ones, and the exceptions;
        collinear points are no corners (the edge rule of the straight wall covers them).
        """
        sharp = self.convex & ~self.straight_on
        short = (np.hypot(*self.d_in.T) < buffer) | (np.hypot(*self.d_out.T) < buffer)
        crowded = np.zeros(len(self.pts), dtype=bool)
        candidates = np.flatnonzero(sharp & ~short)
        if len(candidates):
            edges = shapely.linestrings(np.stack([self.pts, self.pts + self.d_out], axis=1))
            near_corner, near_edge = shapely.STRtree(edges).query(
                shapely.points(self.pts[candidates]), predicate="dwithin", distance=buffer
            )
            corner = candidates[near_corner]
            other = (near_edge != corner) & (near_edge != self.prev[corner])
            crowded[corner[other]] = True
        keep = self.reflex | (self.convex & self.straight_on) | (sharp & (short | crowded))
        return np.asarray(self.pts[keep])


def _rings(geom: Polygon | MultiPolygon) -> list[Any]:
    polys = [geom] if isinstance(geom, Polygon) else list(geom.geoms)
    rings: list[Any] = []
    for p in polys:
        rings.append(p.exterior)
        rings.extend(p.interiors)
    return rings


def _arrays(
    a: FloatArray,
    d: FloatArray,
    n: FloatArray,
    len2: FloatArray,
    reflex: FloatArray,
    rule: FloatArray,
    valid: BoolArray,
) -> KernelArrays:
    return KernelArrays(
        a[..., 0], a[..., 1], d[..., 0], d[..., 1], n[..., 0], n[..., 1], len2,
        reflex[..., 0], reflex[..., 1], rule[..., 0], rule[..., 1], valid,
    )  # fmt: skip


class ClearanceStack:
    """Several rooms' clearances padded to one shape, for one kernel call over all users.

    Padding is a unit edge and corners at :data:`FAR`, marked invalid, so min-based
    kernels never see it. ``arrays`` is ``(G, E)``: with poses of shape ``(..., G)`` (a
    user per room on the last axis, as the simulator keeps them) it broadcasts as is;
    :meth:`kernel_arrays` expands it for poses with the room index on the first axis.
    """

    __slots__ = ("arrays", "buffer", "members", "packed")

    def __init__(self, members: tuple[Clearance, ...]) -> None:
        if not members:
            raise RdwError("a clearance stack needs at least one space")
        if len({m.buffer for m in members}) != 1:
            raise RdwError("every space in a stack must use the same buffer")
        self.buffer = members[0].buffer
        self.members = members
        g = len(members)
        e = max(len(m.edge_a) for m in members)
        r = max(len(m.reflex) for m in members)
        w = max(len(m.rule_vertices) for m in members)
        a = np.full((g, e, 2), FAR)
        d = np.zeros((g, e, 2))
        d[..., 0] = 1.0
        nrm = np.zeros((g, e, 2))
        nrm[..., 1] = 1.0
        len2 = np.ones((g, e))
        reflex = np.full((g, r, 2), FAR)
        rule = np.full((g, w, 2), FAR)
        valid = np.zeros((g, e), dtype=bool)
        for i, m in enumerate(members):
            ne = len(m.edge_a)
            a[i, :ne], d[i, :ne], nrm[i, :ne], len2[i, :ne] = (
                m.edge_a, m.edge_d, m.edge_n, m.edge_len2,
            )  # fmt: skip
            reflex[i, : len(m.reflex)] = m.reflex
            rule[i, : len(m.rule_vertices)] = m.rule_vertices
            valid[i, :ne] = True
        self.arrays = _arrays(a, d, nrm, len2, reflex, rule, valid)
        self.packed = PackedGeometry.of(
            self.arrays, [len(m.edge_a) for m in members], [len(m.reflex) for m in members]
        )

    def kernel_arrays(self, ndim: int) -> KernelArrays:
        return self.arrays.expanded(max(ndim, 1))

    def inside(self, x: FloatArray, y: FloatArray) -> Any:
        """Inside test for poses with the room index on their first axis."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.shape != y.shape:  # the controller's own calls agree already: no broadcast
            shape = np.broadcast_shapes(x.shape, y.shape)
            x, y = np.broadcast_to(x, shape), np.broadcast_to(y, shape)
        if x.ndim == 0 or x.shape[0] != len(self.members):
            raise RdwError("poses for a stack need the space index on their first axis")
        out = np.empty(x.shape, dtype=bool)
        for i, m in enumerate(self.members):
            out[i] = m.inside(x[i], y[i])
        return out

    def inside_slots(self, x: FloatArray, y: FloatArray) -> BoolArray:
        """Inside test for poses ``(..., G)`` with the room index on their last axis."""
        out = np.empty(np.shape(x), dtype=bool)
        for j, m in enumerate(self.members):
            out[..., j] = m.inside(x[..., j], y[..., j])
        return out

    def reset_due_slots(self, x: FloatArray, y: FloatArray, heading: FloatArray) -> BoolArray:
        """:func:`reset_due` for poses ``(..., G)``, the room index on their last axis."""
        return reset_due(self.arrays, self.buffer, x, y, heading, self.inside_slots(x, y))


@lru_cache(maxsize=64)
def stack_clearances(members: tuple[Clearance, ...]) -> ClearanceStack:
    """A (cached) stack of the given clearances; rooms ask for the same set repeatedly."""
    return ClearanceStack(members)
