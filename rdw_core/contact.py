"""Distance a user can walk along a constant-curvature path before a reset is due.

The kernel works in each pose's own frame (the user at the origin facing +x), where the
path of signed curvature ``k`` is the circle ``k (x^2 + y^2) = 2 y`` (the x axis when
``k = 0``) and the point reached after arc length ``s`` is ``(sin(ks), 1 - cos(ks)) / k``.
A reset becomes due at the first arc length where one of these happens:

- the path crosses an edge's inner offset segment moving toward the edge;
- the path enters a reflex corner's circle;
- the path, inside an edge's band, turns back toward the edge (the point of the circle
  farthest from the edge lies inside the band; only possible from a pose that starts
  within ``buffer`` of a wall);
- or it is due at the start already.

Together these are the moments OpenRDW's trigger rule switches on, so the result is exact
up to floating point, with no sampling, in the rooms the rule's corner test does not reach
into: near an obtuse convex corner (an octagon's, a round room's) a path that starts inside
one wall's band and passes into the next one's through the band's end, and a pose exactly
on a vertex, escaped that model. There the rule itself has the last word
(:func:`_held_to_the_rule`): a pose it says is due has length 0, and a path the kernel
found no trigger on is walked with it, in steps of ``MARCH_STEP`` (to within a hundredth
of a millimetre), so that an endless walk inside a room is one that is truly clear.

A circle crosses a line or enters a circle at two points of which exactly one is an
entry: for the offset line it is always the root ``(-B - sqrt(D)) / 2A`` of the quadratic
in the segment parameter, and for a corner circle the point on the clockwise side of the
centre-to-corner line (taken in travel order), so no per-root direction test is needed.

Everything broadcasts: poses of shape ``P`` and curvatures of shape ``Q`` give lengths of
shape ``broadcast(P, Q)``. With a :class:`~rdw_core.boundary.ClearanceStack` of ``G``
spaces, the poses' leading axis indexes the space.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rdw_core import libm
from rdw_core.boundary import Clearance, ClearanceStack, KernelArrays
from rdw_core.errors import RdwError
from rdw_core.params import FloatArray
from rdw_core.tolerances import AT_START, TINY_CURVATURE

_TWO_PI = 2.0 * np.pi
MARCH_STEP = 0.05  # m: well under any buffer, so a step cannot pass over a band


def contact_distance(
    clearance: Clearance | ClearanceStack,
    x: Any,
    y: Any,
    heading: Any,
    curvature: Any,
) -> FloatArray:
    """Physical arc length from each pose to the first point where a reset is due.

    ``x``, ``y``, ``heading`` and ``curvature`` broadcast together (give poses a trailing
    axis of size 1 and curvatures a leading one to get every combination). A path that
    never triggers (a full circle that stays clear) gives ``inf``. A pose outside the
    walkable region, or already due, gives ``0``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    k = np.asarray(curvature, dtype=np.float64)
    # The inputs are broadcast in C, by copying into the kernel's flat arrays: numpy's
    # broadcast_arrays and broadcast_to cost more than the kernel for a few hundred paths,
    # and the controller asks for a few hundred at a time.
    shape = np.broadcast(x, y, heading, k).shape
    if isinstance(clearance, ClearanceStack):
        if len(shape) == 0 or shape[0] != len(clearance.members):
            raise RdwError("poses for a stack need the space index on their first axis")
        group = _flat(np.arange(shape[0]).reshape((-1,) + (1,) * (len(shape) - 1)), shape, np.intp)
    else:
        group = np.zeros(math.prod(shape), dtype=np.intp)
    out, due = traced(
        clearance, _flat(x, shape), _flat(y, shape), _flat(heading, shape), _flat(k, shape),
        group,
    )  # fmt: skip
    # One inside test per position, not per (position, heading, curvature); ``|``
    # broadcasts it over the rest. One position in one room (a segment start, a turn) is
    # tested in plain Python: shapely's cost per call was a tenth of such a query's.
    if x.ndim == 0 and y.ndim == 0 and isinstance(clearance, Clearance):
        inside = np.bool_(clearance.inside_one(float(x), float(y)))
    else:
        inside = clearance.inside(x, y)
    lengths = np.where(due.reshape(shape) | ~inside, 0.0, out.reshape(shape))
    return _held_to_the_rule(clearance, x, y, heading, k, lengths)


def traced(
    clearance: Clearance | ClearanceStack,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    curvature: FloatArray,
    group: Any,
) -> tuple[FloatArray, Any]:
    """The contact kernel over flat float64 paths, path ``i`` in room ``group[i]`` of the
    clearance's packed geometry: each one's first arc length where a reset is due, and
    whether it is due at once (the origins' inside test is the caller's)."""
    # Imported here, not at the top: numba costs half a second to import, which processes
    # that never trace a path (bots, the command line) should not pay.
    from rdw_core.contact_kernel import contact_lengths

    geo = clearance.packed
    return contact_lengths(  # type: ignore[no-any-return]
        x, y, heading, curvature, group, geo.edge_ax, geo.edge_ay, geo.edge_dx, geo.edge_dy,
        geo.edge_nx, geo.edge_ny, geo.edge_len2, geo.edge_count, geo.reflex_x, geo.reflex_y,
        geo.reflex_count, clearance.buffer,
    )  # fmt: skip


def contact_distance_reference(
    clearance: Clearance | ClearanceStack,
    x: Any,
    y: Any,
    heading: Any,
    curvature: Any,
) -> FloatArray:
    """:func:`contact_distance` in numpy over (poses, edges) arrays: the reference the
    compiled kernel (:mod:`rdw_core.contact_kernel`) is tested against."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    k = np.asarray(curvature, dtype=np.float64)
    geo = clearance.kernel_arrays(max(x.ndim, y.ndim, heading.ndim, k.ndim))
    f = _Frame(x, y, heading, k)
    b = clearance.buffer
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        e = _LocalEdges(f, geo, b)
        out = _offset_entries(f, e)
        due = e.due_at_start()
        if e.near_start.any():
            out = np.minimum(out, _turn_backs(f, e))
        if geo.has_reflex:
            corner_out, corner_due = _corner_entries(f, geo, b)
            out = np.minimum(out, corner_out)
            due = due | corner_due
    inside = clearance.inside(x, y)
    return _held_to_the_rule(clearance, x, y, heading, k, np.where(due | ~inside, 0.0, out))


def _held_to_the_rule(
    clearance: Clearance | ClearanceStack, x: Any, y: Any, heading: Any, k: Any, lengths: Any
) -> FloatArray:
    """``lengths`` with the reset rule's own answer where the kernel's model can miss it:
    a pose within the buffer of a wall that the rule says is due gets 0, and an endless
    path is walked with the rule (the first due step, refined by bisection), up to a full
    circle or four times the room's diagonal. Elsewhere the kernel's answer stands, to the
    bit. The wall distance is taken per position and the rule per pose, not per path: a
    reset's query asks 21 curvatures of every pose."""
    lengths = np.array(lengths, dtype=np.float64)
    if lengths.ndim == 0:  # one path: as an array of one, given back as it came
        x1, y1, h1, k1 = (
            np.reshape(np.asarray(a, dtype=np.float64), (1,)) for a in (x, y, heading, k)
        )
        return np.asarray(_held_to_the_rule(clearance, x1, y1, h1, k1, lengths.reshape(1))[0])
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    heading, k = np.asarray(heading, dtype=np.float64), np.asarray(k, dtype=np.float64)
    full = lengths.shape
    at_pose = np.broadcast_shapes(x.shape, y.shape, heading.shape)
    parts: list[tuple[Clearance, tuple[int, ...]]]
    if isinstance(clearance, ClearanceStack):
        parts = [(m, (g,)) for g, m in enumerate(clearance.members)]
    else:
        parts = [(clearance, ())]
    xs, ys = np.broadcast_arrays(x, y)
    for m, at in parts:
        near = m.wall_distance(xs[at], ys[at]) <= m.buffer * (1.0 + 1e-9)
        if not near.any():
            continue
        px, py, ph = (np.broadcast_to(a, at_pose)[at] for a in (x, y, heading))
        pose_near = np.broadcast_to(near, px.shape)
        due = np.zeros(px.shape, dtype=bool)
        due[pose_near] = m.reset_due(px[pose_near], py[pose_near], ph[pose_near])
        part = lengths[at]
        lengths[at] = np.where(np.broadcast_to(due, part.shape), 0.0, part)
    endless = np.isinf(lengths)
    if endless.any():
        index = np.nonzero(endless)
        xb, yb, hb, kb = (np.broadcast_to(a, full)[index] for a in (x, y, heading, k))
        rooms = index[0] if isinstance(clearance, ClearanceStack) else np.zeros(len(xb), int)
        for g, (m, _) in enumerate(parts):
            mine = rooms == g
            if mine.any():
                found = _march(m, xb[mine], yb[mine], hb[mine], kb[mine])
                lengths[tuple(ix[mine] for ix in index)] = found
    return np.asarray(lengths)


def _march(m: Clearance, x: FloatArray, y: FloatArray, h: FloatArray, k: FloatArray) -> FloatArray:
    """Arc length to the first point where :meth:`Clearance.reset_due` holds, walking each
    path ``(n,)`` in steps of :data:`MARCH_STEP`; ``inf`` where none does within a full
    circle (or four diagonals of the room, for a straight or nearly straight path)."""
    minx, miny, maxx, maxy = m.region.bounds
    cap = 4.0 * math.hypot(maxx - minx, maxy - miny)
    curved = np.abs(k) > TINY_CURVATURE
    with np.errstate(divide="ignore"):
        reach = np.where(curved, np.minimum(_TWO_PI / np.abs(k), cap), cap)
    steps = MARCH_STEP * np.arange(1, math.ceil(float(reach.max()) / MARCH_STEP) + 1)
    s = np.broadcast_to(steps, (len(x), len(steps)))
    xs, ys, hs = _along(x[:, None], y[:, None], h[:, None], k[:, None], curved[:, None], s)
    hit = np.asarray(m.reset_due(xs, ys, hs)) & (s <= reach[:, None])
    first = np.argmax(hit, axis=1)
    found = hit[np.arange(len(x)), first]
    out = np.full(len(x), np.inf)
    if found.any():
        rows = np.flatnonzero(found)
        hi = steps[first[rows]]
        lo = hi - MARCH_STEP
        for _ in range(12):  # 5 cm / 4096: about 12 micrometres
            mid = (lo + hi) / 2
            xs, ys, hs = _along(x[rows], y[rows], h[rows], k[rows], curved[rows], mid)
            due = np.asarray(m.reset_due(xs, ys, hs))
            hi, lo = np.where(due, mid, hi), np.where(due, lo, mid)
        out[rows] = hi
    return out


def _along(
    x: Any, y: Any, h: Any, k: Any, curved: Any, s: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The pose after arc length ``s`` on each path (broadcast), in the room's frame."""
    with np.errstate(divide="ignore", invalid="ignore"):
        kk = np.where(curved, k, 1.0)
        h2 = np.asarray(h + k * s)
        ax = np.where(curved, (libm.sin(h2) - libm.sin(h)) / kk, s * libm.cos(h))
        ay = np.where(curved, -(libm.cos(h2) - libm.cos(h)) / kk, s * libm.sin(h))
    return np.asarray(x + ax), np.asarray(y + ay), h2


def _flat(a: Any, shape: tuple[int, ...], dtype: Any = np.float64) -> Any:
    """``a`` broadcast to ``shape`` as a fresh, writable, one-dimensional C array: the one
    array type the kernel is compiled for (a broadcast or read-only view would make numba
    compile another)."""
    out = np.empty(shape, dtype=dtype)
    out[...] = a
    return out.reshape(-1)


class _Frame:
    """Each pose's own frame (the user at the origin facing +x); curvatures carry a
    trailing axis for edges or corners."""

    def __init__(self, x: FloatArray, y: FloatArray, heading: FloatArray, k: FloatArray) -> None:
        self.k = k[..., None]
        self.c = libm.cos(heading)[..., None]
        self.s = libm.sin(heading)[..., None]
        self.x = x[..., None]
        self.y = y[..., None]

    def to_local(self, px: FloatArray, py: FloatArray) -> tuple[FloatArray, FloatArray]:
        rx = px - self.x
        ry = py - self.y
        return rx * self.c + ry * self.s, ry * self.c - rx * self.s

    def rotate(self, vx: FloatArray, vy: FloatArray) -> tuple[FloatArray, FloatArray]:
        return vx * self.c + vy * self.s, vy * self.c - vx * self.s

    def arc_length(self, qx: FloatArray, qy: FloatArray, ok: Any) -> FloatArray:
        """Arc length from the origin to ``q`` on the path, ``inf`` where not ``ok``.

        Only the valid hits are evaluated: arctan2 over every (pose, curve, edge) triple
        would dominate the kernel's run time.
        """
        k = self.k
        shape = np.broadcast_shapes(qx.shape, qy.shape, ok.shape, k.shape)
        ok = np.broadcast_to(ok, shape)
        out = np.full(shape, np.inf)
        kk = np.broadcast_to(k, shape)[ok]
        hx = np.broadcast_to(qx, shape)[ok]
        hy = np.broadcast_to(qy, shape)[ok]
        ak = np.abs(kk)
        bent = ak > TINY_CURVATURE
        phi = np.mod(libm.arctan2(ak * hx, 1.0 - kk * hy), _TWO_PI)
        length = np.where(bent, phi / np.where(bent, ak, 1.0), np.where(hx >= 0.0, hx, np.inf))
        at_start = (np.abs(hx) <= AT_START) & (np.abs(hy) <= AT_START)
        out[ok] = np.where(at_start, 0.0, length)
        return out


class _LocalEdges:
    """The edges in each pose's frame, and where the pose stands against their bands."""

    def __init__(self, f: _Frame, geo: KernelArrays, b: float) -> None:
        self.b = b
        self.ex, self.ey = f.to_local(geo.edge_ax, geo.edge_ay)
        self.dx, self.dy = f.rotate(geo.edge_dx, geo.edge_dy)
        self.nx, self.ny = f.rotate(geo.edge_nx, geo.edge_ny)
        self.len2 = geo.edge_len2
        self.start_band = -(self.ex * self.nx + self.ey * self.ny)
        self.start_foot = -(self.ex * self.dx + self.ey * self.dy) / self.len2
        foot = np.clip(self.start_foot, 0.0, 1.0)
        cx_ = self.ex + foot * self.dx
        cy_ = self.ey + foot * self.dy
        self.near_start = cx_ * cx_ + cy_ * cy_ < b * b

    def due_at_start(self) -> Any:
        """Within an edge's band heading toward it (the local heading is +x)."""
        return (
            (self.start_band >= -1e-12)
            & (self.start_band <= self.b)
            & (self.start_foot >= 0.0)
            & (self.start_foot <= 1.0)
            & (self.nx < 0.0)
        ).any(axis=-1)


def _offset_entries(f: _Frame, e: _LocalEdges) -> FloatArray:
    """Entry through an inner offset segment: one root of qa u^2 + qb u + qc = 0.

    Factors that do not depend on the curvature are formed before meeting it.
    """
    k, b = f.k, e.b
    ox = e.ex + b * e.nx
    oy = e.ey + b * e.ny
    qa = k * e.len2
    qb = k * (2.0 * (ox * e.dx + oy * e.dy)) - 2.0 * e.dy
    qc = k * (ox * ox + oy * oy) - 2.0 * oy
    disc = qb * qb - (4.0 * k) * e.len2 * qc
    root = np.sqrt(disc)  # nan where the circle misses the line
    pos = qb >= 0.0
    half = -0.5 * (qb + np.where(pos, root, -root))
    u = np.where(pos, half / qa, qc / half)
    qx = ox + u * e.dx
    qy = oy + u * e.dy
    return np.asarray(f.arc_length(qx, qy, (u >= 0.0) & (u <= 1.0)).min(axis=-1))


def _turn_backs(f: _Frame, e: _LocalEdges) -> FloatArray:
    """Turning back toward an edge while inside its band."""
    k = f.k
    abs_k = np.abs(k)
    curved = abs_k > TINY_CURVATURE
    inv = np.where(curved, 1.0 / np.where(curved, abs_k, 1.0), 0.0)
    px_ = inv * e.nx
    py_ = np.where(k >= 0.0, inv, -inv) + inv * e.ny
    band = (px_ - e.ex) * e.nx + (py_ - e.ey) * e.ny
    foot_e = ((px_ - e.ex) * e.dx + (py_ - e.ey) * e.dy) / e.len2
    ok = curved & (band >= 0.0) & (band <= e.b) & (foot_e >= 0.0) & (foot_e <= 1.0)
    return np.asarray(f.arc_length(px_, py_, ok).min(axis=-1))


def _corner_entries(f: _Frame, geo: KernelArrays, b: float) -> tuple[FloatArray, Any]:
    """Entry into a reflex corner's circle (radical line of the two circles), and whether
    the pose starts inside one heading into it."""
    k = f.k
    vx, vy = f.to_local(geo.reflex_x, geo.reflex_y)
    wx = k * vx
    wy = k * vy - 1.0
    wn = np.hypot(wx, wy)
    h = (vx * wx + vy * wy - 0.5 * k * (vx * vx + vy * vy - b * b)) / wn
    m = np.sqrt(b * b - h * h)  # nan where the circles do not meet
    qx = vx - (h * wx - m * wy) / wn
    qy = vy - (h * wy + m * wx) / wn
    out = f.arc_length(qx, qy, m >= 0.0).min(axis=-1)
    due = ((vx * vx + vy * vy <= b * b) & (vx > 0.0)).any(axis=-1)
    return np.asarray(out), due
