"""OpenRDW2's shared pieces of the comparison methods, for ``(trials, users)`` arrays.

Everything here follows the authors' C# (github.com/omegafantasy/OpenRDW2, folder
Assets/OpenRDW/Scripts/; files cited by name and line). How its conventions map onto
this simulator's:

- OpenRDW2 works in the tracking space's ``(x, z)`` plane, where its signed angles are
  positive *clockwise* (Utilities.cs:42-49); here angles are positive counter-clockwise,
  so a C# signed angle is ``-degrees`` of one of ours.
- A redirector rotates the virtual world about the head by ``rotationInDegrees``
  (Redirector.cs:36-40); a positive (clockwise) one turns the user physically
  counter-clockwise, so it is this simulator's extra physical rotation, in radians. The
  C#'s ``desiredSteeringDirection`` (e.g. ThomasAPF_Redirector.cs:96) is therefore +1 for
  "steer the user left", as :func:`steering_direction` returns it.
- Its ``deltaDir`` (RedirectionManager.cs:85, 597) is the user's own turn this frame in
  degrees, positive clockwise: ``-degrees(batch.turn_step)``; ``deltaPos`` is this step's
  physical walk, ``batch.walk_advance / g_t``.
- Gains go through Redirector.cs:43-82: ``g_t`` clamped to [0.86, 1.26]; ``g_r`` (virtual
  / physical) clamped to [0.8, 1.49] and applied only while the user turns at >= 15 deg/s;
  curvature clamped to 1/7.5 m and applied only while the user walks faster than 0.2 m/s
  (RedirectionManager.cs:25-26, 598-613). Of the rotation from ``g_r`` and the one from
  curvature, the one set later replaces the earlier only when strictly larger
  (Redirector.cs:59, 75): :func:`larger`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rdw_core import libm
from rdw_core.boundary import FAR, BoolArray
from rdw_core.params import FloatArray
from rdw_sim.walker import WALK

if TYPE_CHECKING:
    from rdw_core.space import PhysicalSpace
    from rdw_sim.batch import Batch
    from rdw_sim.geometry import SlotGeometry

IndexArray = npt.NDArray[np.intp]
DEG = math.pi / 180.0
WALKING_SPEED = 0.2  # m/s: RedirectionManager.cs:25 (MOVEMENT_THRESHOLD)
ROTATING_RATE = 15.0 * DEG  # rad/s: RedirectionManager.cs:26 (ROTATION_THRESHOLD)
_TINY = 1e-12  # floors a squared distance: a user exactly on an edge never happens


class Edges:
    """Segments ``a -> a + d`` padded to one shape, with both unit normals.

    ``left`` is (-dy, dx) / |d|: the inner side of a counter-clockwise room ring
    (``RotateVector(q - p, -90)`` in the C#, Utilities.cs:75-86). Padding edges lie at
    :data:`~rdw_core.boundary.FAR` and have ``valid`` False.
    """

    def __init__(self, rings: Sequence[Sequence[FloatArray]]) -> None:
        """``rings[j]`` is slot ``j``'s list of closed rings ``(V, 2)``; the result has
        shape ``(n, rings, edges)``."""
        n = len(rings)
        p = max(1, max(len(r) for r in rings))
        k = max(1, max((len(ring) for r in rings for ring in r), default=1))
        self.ax = np.full((n, p, k), FAR)
        self.ay = np.full((n, p, k), FAR)
        self.dx = np.ones((n, p, k))
        self.dy = np.zeros((n, p, k))
        self.valid = np.zeros((n, p, k), dtype=bool)
        for j, slot in enumerate(rings):
            for i, ring in enumerate(slot):
                pts = np.asarray(ring, dtype=np.float64)
                d = np.roll(pts, -1, axis=0) - pts
                m = len(pts)
                self.ax[j, i, :m], self.ay[j, i, :m] = pts[:, 0], pts[:, 1]
                self.dx[j, i, :m], self.dy[j, i, :m] = d[:, 0], d[:, 1]
                self.valid[j, i, :m] = True
        self.ring_valid = self.valid.any(axis=-1)  # (n, rings)
        self.present = bool(self.valid.any())  # any real edge at all
        self.len2 = self.dx * self.dx + self.dy * self.dy
        length = np.sqrt(self.len2)
        self.length = np.where(self.valid, length, 0.0)
        self.left_x, self.left_y = -self.dy / length, self.dx / length

    def flat(self) -> Edges:
        """The same edges as one ring per slot: shape ``(n, 1, rings * edges)``."""
        out = Edges.__new__(Edges)
        n = self.ax.shape[0]
        for name in ("ax", "ay", "dx", "dy", "valid", "len2", "length", "left_x", "left_y"):
            setattr(out, name, getattr(self, name).reshape(n, 1, -1))
        out.ring_valid = out.valid.any(axis=-1)
        out.present = self.present
        return out

    def rows(self) -> FloatArray:
        """``ax, ay, dx, dy, len2, left_x, left_y`` of each edge, on a last axis of 7."""
        parts = (self.ax, self.ay, self.dx, self.dy, self.len2, self.left_x, self.left_y)
        return np.ascontiguousarray(np.stack(parts, axis=-1))

    def from_nearest(
        self, x: FloatArray, y: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """For points ``(..., n)``: vectors ``(..., n, rings, edges)`` from each edge's
        nearest point to the point, and their lengths (Utilities.cs:405-444)."""
        px = x[..., None, None] - self.ax
        py = y[..., None, None] - self.ay
        u = np.clip((px * self.dx + py * self.dy) / self.len2, 0.0, 1.0)
        rx = px - u * self.dx
        ry = py - u * self.dy
        return rx, ry, np.sqrt(rx * rx + ry * ry)


class OpenRdwRooms:
    """Each user slot's room as OpenRDW2 holds it: ``trackingSpace`` (the boundary ring,
    counter-clockwise) and ``obstaclePolygons`` (each ring counter-clockwise), rather than
    the walkable region's rings the reset rule uses (an obstacle against a wall stays an
    obstacle here, as in the C#)."""

    def __init__(self, spaces: Sequence[PhysicalSpace]) -> None:
        self.walls = Edges([[s.boundary] for s in spaces]).flat()  # (n, 1, W)
        self.obstacles = Edges([list(s.obstacles) for s in spaces])  # (n, P, K)
        self.obstacle_edges = self.obstacles.flat()  # (n, 1, P * K)
        lo = np.array([s.boundary.min(axis=0) for s in spaces])
        hi = np.array([s.boundary.max(axis=0) for s in spaces])
        # GlobalConfiguration.cs:1772-1790: the tracking space's bounding box, whose centre
        # is OpenRDW2's origin for the rooms it generates (TrackingSpaceGenerator.cs:47-53).
        self.centre = (lo + hi) / 2  # (n, 2)
        self.size = hi - lo  # (n, 2)
        self.vertices = [np.asarray(s.boundary, dtype=np.float64) for s in spaces]
        # The edges as the compiled loops read them (rdw_sim.methods.kernels).
        self.wall_rows = self.walls.rows()[:, 0]  # (n, W, 7)
        self.wall_valid = np.ascontiguousarray(self.walls.valid[:, 0])
        self.obstacle_rows = self.obstacles.rows()  # (n, P, K, 7)
        self.obstacle_edge_rows = self.obstacle_edges.rows()[:, 0]  # (n, P * K, 7)
        self.obstacle_edge_valid = np.ascontiguousarray(self.obstacle_edges.valid[:, 0])


_ROOMS: weakref.WeakKeyDictionary[SlotGeometry, OpenRdwRooms] = weakref.WeakKeyDictionary()


def rooms_of(geo: SlotGeometry) -> OpenRdwRooms:
    """The :class:`OpenRdwRooms` of a batch's geometry, built once."""
    found = _ROOMS.get(geo)
    if found is None:
        found = _ROOMS[geo] = OpenRdwRooms(geo.spaces)
    return found


def normalised(fx: FloatArray, fy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit vectors; a zero vector stays zero, as Unity's ``Vector2.normalized``."""
    norm = np.hypot(fx, fy)
    safe = np.where(norm > 0, norm, 1.0)
    return np.asarray(fx / safe), np.asarray(fy / safe)


def thomas_force(
    rooms: OpenRdwRooms, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Thomas et al.'s negative gradient, normalised, at points ``(..., n)``.

    ThomasAPF_Redirector.cs:24-80 (and R2G_Resetter.cs:146-198, the same): sum of
    ``d / |d|^2`` (magnitude 1/d) from the nearest point of every boundary edge whose inner
    side the user is on (``Dot(n, d) > 0``, :41-43), plus from the one nearest point of
    each obstacle polygon (:46-50, no side test). Other users are in other rooms and add
    nothing (:53-65 counts only users of the same physical space).
    """
    w = rooms.walls
    rx, ry, d = w.from_nearest(x, y)
    inner = w.valid & (rx * w.left_x + ry * w.left_y > 0)
    inv = np.where(inner, 1.0 / np.maximum(d * d, _TINY), 0.0)
    fx = (rx * inv).sum(axis=(-2, -1))
    fy = (ry * inv).sum(axis=(-2, -1))
    o = rooms.obstacles
    if o.present:
        rx, ry, d = o.from_nearest(x, y)
        k = np.argmin(np.where(o.valid, d, np.inf), axis=-1)[..., None]
        rx = np.take_along_axis(rx, k, -1)[..., 0]
        ry = np.take_along_axis(ry, k, -1)[..., 0]
        d = np.take_along_axis(d, k, -1)[..., 0]
        inv = np.where(o.ring_valid, 1.0 / np.maximum(d * d, _TINY), 0.0)
        fx = fx + (rx * inv).sum(axis=-1)
        fy = fy + (ry * inv).sum(axis=-1)
    return normalised(fx, fy)


def nearest_obstacle_point(
    rooms: OpenRdwRooms, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The vector from the nearest point of any boundary or obstacle edge to each point
    ``(..., n)``, and its length (Utilities.cs:486-515, no side test; the first of equal
    distances, boundary before obstacles)."""
    parts = [rooms.walls.from_nearest(x, y)]
    if rooms.obstacles.present:
        parts.append(rooms.obstacle_edges.from_nearest(x, y))
    valid = np.concatenate(
        [np.broadcast_to(rooms.walls.valid, parts[0][2].shape)]
        + [np.broadcast_to(rooms.obstacle_edges.valid, p[2].shape) for p in parts[1:]],
        axis=-1,
    )
    rx, ry, d = (np.concatenate([p[i] for p in parts], axis=-1)[..., 0, :] for i in range(3))
    k = np.argmin(np.where(valid[..., 0, :], d, np.inf), axis=-1)[..., None]

    def pick(a: FloatArray) -> FloatArray:
        return np.asarray(np.take_along_axis(a, k, -1)[..., 0])

    return pick(rx), pick(ry), pick(d)


def r2g_headings(
    rooms: OpenRdwRooms,
    fx: FloatArray,
    fy: FloatArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    triggered: BoolArray,
    buffer: float,
) -> FloatArray:
    """R2G (R2G_Resetter.cs:26-65): face the force ``(fx, fy)``; a user within ``buffer``
    of a wall or obstacle (the triggering one, and anyone else that close) faces away from
    its nearest point, ``normalize(pos - nearest)`` (:44, :58, :60), if the force does not
    point away from it (``Dot(normal, force) <= 0``, :61-64).

    The C# skips the check for users farther than the buffer when there are several
    physical spaces (:46-48), as here, where every user has their own room. ``triggered``
    (``batch.due``) adds the users the engine found due, should one lie just past the
    buffer. A zero force leaves the heading as it is (the C# turns a full 360, :67).
    """
    rx, ry, d = nearest_obstacle_point(rooms, x, y)
    nx, ny = normalised(rx, ry)
    check = triggered | (d <= buffer)
    flip = check & (nx * fx + ny * fy <= 0)
    hx = np.where(flip, nx, fx)
    hy = np.where(flip, ny, fy)
    return np.asarray(np.where((hx == 0) & (hy == 0), heading, libm.arctan2(hy, hx)))


def reset_to_gradient(batch: Batch, trials: IndexArray) -> FloatArray:
    """R2G with Thomas's force for every user of ``trials``: headings ``(len(trials), n)``
    (R2G_Resetter.cs:38, what a redirector without a force of its own resets with)."""
    rooms = rooms_of(batch.geo)
    x, y = batch.px[trials], batch.py[trials]
    fx, fy = thomas_force(rooms, x, y)
    return r2g_headings(
        rooms, fx, fy, x, y, batch.ph[trials], batch.due[trials], batch.params.buffer
    )


def signed_bearing(vx: FloatArray, vy: FloatArray, heading: FloatArray) -> FloatArray:
    """Signed angle (rad, counter-clockwise positive) from ``heading`` to each vector;
    0 for a zero vector (Unity's ``Vector3.Angle`` of a zero vector is 0)."""
    b = np.remainder(libm.arctan2(vy, vx) - heading + np.pi, 2 * np.pi) - np.pi
    return np.asarray(np.where((vx == 0) & (vy == 0), 0.0, b))


def steering_direction(bearing: FloatArray) -> FloatArray:
    """The C#'s ``desiredSteeringDirection = -Sign(GetSignedAngle(dir, desired))``
    (ThomasAPF_Redirector.cs:96, SteerToRedirector.cs:45, ...): +1 steers the user left.
    Unity's ``Mathf.Sign(0)`` is +1, so a direction dead ahead or behind steers right."""
    return np.asarray(np.where(bearing > 0, 1.0, -1.0))


def unity_sign(v: FloatArray) -> FloatArray:
    """``Mathf.Sign``: +1 for zero."""
    return np.asarray(np.where(v >= 0, 1.0, -1.0))


def delta_dir(batch: Batch) -> FloatArray:
    """The C#'s ``deltaDir``: the user's own turn this step, degrees, clockwise positive."""
    return np.asarray(-np.degrees(batch.turn_step))


def is_moving(batch: Batch) -> BoolArray:
    """Users whose redirector runs this step (live, not in a reset): OpenRDW2 calls
    ``InjectRedirection`` only outside resets (RedirectionManager.cs:442-450), so methods
    with memory update it only for these."""
    return np.asarray(batch.live[:, None] & (batch.phase <= WALK))


def rotation_gain_turn(batch: Batch, g_r: FloatArray, dt: float) -> FloatArray:
    """Extra physical rotation of a rotation gain ``g_r`` (virtual / physical) on the
    user's own turn: SetRotationGain (Redirector.cs:51-66) clamps it and applies it only
    while the user turns at >= 15 deg/s. The path model fixes the virtual turn, so the
    physical one is ``turn / g_r``."""
    p = batch.params
    g = np.clip(g_r, p.gain_r_min, p.gain_r_max)
    rotating = np.abs(batch.turn_step) / dt >= ROTATING_RATE
    return np.asarray(np.where(rotating, batch.turn_step * (1.0 / g - 1.0), 0.0))


def curvature_turn(batch: Batch, curvature: FloatArray, step: FloatArray, dt: float) -> FloatArray:
    """Extra physical rotation of a curvature (rad/m, positive left) over ``step`` physical
    metres: SetCurvature (Redirector.cs:67-82) clamps it to 1/R and applies it only while
    the user walks faster than 0.2 m/s."""
    k_hi = 1.0 / batch.params.min_radius
    walking = step / dt > WALKING_SPEED
    return np.asarray(np.where(walking, np.clip(curvature, -k_hi, k_hi) * step, 0.0))


def larger(first: FloatArray, second: FloatArray) -> FloatArray:
    """The rotation applied of two set in this order: the later replaces the earlier only
    when strictly larger (Redirector.cs:59, 75, after ClearGains zeroed it)."""
    return np.asarray(np.where(np.abs(second) > np.abs(first), second, first))


def apf_steer(
    batch: Batch, fx: FloatArray, fy: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Thomas's redirection by a force direction (ThomasAPF_Redirector.cs:83-111; DAPF
    uses the same, DynamicAPF_Redirector.cs:321-345): ``g_t`` 1.26 when walking against
    the force, else 1 (:86-93); ``g_r`` 0.8 when turning toward it (the physical turn 1.25x
    the virtual), else 1.49 (:98-107: ``deltaDir * desiredSteeringDirection < 0`` is a
    turn toward it, whatever the comments there say); curvature +-1/R toward it whenever
    walking, undamped (:108). Rotation gain set first, curvature second."""
    p = batch.params
    cos_h, sin_h = libm.cos(batch.ph), libm.sin(batch.ph)
    steer_dir = steering_direction(signed_bearing(fx, fy, batch.ph))
    g_t = np.where(fx * cos_h + fy * sin_h < 0, p.gain_t_max, 1.0)
    g_r = np.where(batch.turn_step * steer_dir > 0, p.gain_r_min, p.gain_r_max)
    by_rotation = rotation_gain_turn(batch, g_r, dt)
    step = batch.walk_advance / g_t
    by_curvature = curvature_turn(batch, steer_dir / p.min_radius, step, dt)
    return larger(by_rotation, by_curvature), np.asarray(g_t)


def bearing_to(batch: Batch, tx: FloatArray, ty: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Signed angle from each physical heading to a point, and the distance to it."""
    dx, dy = tx - batch.px, ty - batch.py
    return signed_bearing(dx, dy, batch.ph), np.asarray(np.hypot(dx, dy))
