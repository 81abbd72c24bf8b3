"""Artificial potential fields as OpenRDW2 implements them: Thomas et al., Messinger et
al., and Dong et al.'s DAPF (Assets/OpenRDW/Scripts/Redirection/Redirectors/). Each
resets with R2G facing its own ``totalForce`` (R2G_Resetter.cs:31-35)."""

from __future__ import annotations

import math

import numpy as np

from rdw_core import libm
from rdw_core.params import FloatArray
from rdw_sim.batch import Batch
from rdw_sim.methods.base import IndexArray, SteeringMethod, as_rows
from rdw_sim.methods.forces import (
    apf_steer,
    curvature_turn,
    larger,
    nearest_obstacle_point,
    normalised,
    rotation_gain_turn,
    signed_bearing,
    steering_direction,
)


def widest_rectangles_reference(
    corner_x: FloatArray, corner_y: FloatArray, corners: IndexArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, IndexArray, FloatArray, FloatArray]:
    """:func:`rdw_sim.methods.kernels.widest_rectangles` over a table of every pair,
    ``(rows, n, V, V)``, in numpy: the reference the kernel is tested against
    (tests/test_baselines.py), and timed against (bench/bench_dapf.py). Where no pair has
    both, (l, r), up and down are another pair's."""
    v = corner_x.shape[1]
    idx = np.arange(v)
    valid = idx < corners[:, None]
    dy = corner_y - y[..., None]
    above = valid & (dy >= 0)
    up_c = np.where(above, dy, np.inf)
    down_c = np.where(valid & ~above, dy, -np.inf)
    in_range = idx[None, :] >= idx[:, None]
    up = np.minimum.accumulate(np.where(in_range, up_c[..., None, :], np.inf), -1)
    down = np.maximum.accumulate(np.where(in_range, down_c[..., None, :], -np.inf), -1)
    dx = corner_x - x[..., None]
    ok = valid[:, :, None] & valid[:, None, :] & (idx[:, None] < idx[None, :])
    ok = ok & (dx[..., :, None] <= 0) & (dx[..., None, :] >= 0)
    ok &= (up < np.inf) & (down > -np.inf)
    width = corner_x[:, None, :] - corner_x[:, :, None]
    area = np.where(ok, np.where(ok, up - down, 0.0) * width, -1.0)
    flat = area.reshape(*x.shape, v * v)
    best = flat.max(axis=-1)
    last = v * v - 1 - np.argmax(flat[..., ::-1] == best[..., None], axis=-1)
    pick = last[..., None]
    up_b = np.take_along_axis(up.reshape(*x.shape, v * v), pick, -1)[..., 0]
    down_b = np.take_along_axis(down.reshape(*x.shape, v * v), pick, -1)[..., 0]
    return best, np.stack([last // v, last % v], axis=-1), up_b, down_b


class ThomasAPF(SteeringMethod):
    """Thomas et al. (ThomasAPF_Redirector.cs): steer along the normalised negative
    gradient of sum 1/d (:24-80, :func:`~rdw_sim.methods.forces.thomas_force`) with
    :func:`~rdw_sim.methods.forces.apf_steer` (:83-111).

    Differs from the C# only where the simulator does: gains act on this step's own
    motion (the C# measures the frame's head motion before injecting), and the force is
    taken at the step's start pose.
    """

    name = "thomas-apf"

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        fx, fy = self.force(batch, batch.px, batch.py)
        if self.compiled:
            from rdw_sim.methods import kernels  # numba: imported on first use

            p = batch.params
            return kernels.apf_steer(  # type: ignore[no-any-return]
                batch.ph, batch.turn_step, batch.walk_advance, fx, fy, p.gain_t_max,
                p.gain_r_min, p.gain_r_max, p.min_radius, dt,
            )  # fmt: skip
        return apf_steer(batch, fx, fy, dt)


class MessingerAPF(ThomasAPF):
    """Messinger et al. (MessingerAPF_Redirector.cs).

    Force (:51-109): boundary edges, and obstacle edges reversed so their normal faces the
    walkable side (:60-65), cut into ``ceil(length)`` equal pieces (:75-92); each piece
    whose inner side the user is on pushes with ``C L d / |d|^lambda`` from its centre
    (:95-109, C = 0.00897, lambda = 2.656); the sum is normalised (:42). No other users.

    Steering (:134-171): proximity-based steering rate, ``h = 360 v / (2 pi R)`` deg/s
    blended toward M = 15 deg/s as the nearest wall or obstacle distance ``m`` falls below
    R (``t = 1 - m / R``, rate ``(1 - t) h + t M``, :140-155), as a curvature
    ``rate dt / |step|`` toward the force, clamped to 1/R (:156); rotation gain 0.8 turning
    toward the force, 1.49 away (:158-167, the same test as Thomas's); g_t = 1 (:168).
    Curvature set first, rotation gain second.
    """

    name = "messinger-apf"
    C = 0.00897
    LAMBDA = 2.656
    MAX_RATE = 15.0  # deg/s, M (:25)

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        rows: list[list[tuple[float, float, float, float, float]]] = []
        for j in range(batch.shape[1]):
            pieces: list[tuple[float, float, float, float, float]] = []
            for edges, outward in ((self.rooms.walls, False), (self.rooms.obstacle_edges, True)):
                real = edges.valid[j, 0]
                for ax, ay, dx, dy, length in zip(
                    edges.ax[j, 0][real], edges.ay[j, 0][real], edges.dx[j, 0][real],
                    edges.dy[j, 0][real], edges.length[j, 0][real], strict=True,
                ):  # fmt: skip
                    # An obstacle's reversed edge has its left normal on our right.
                    sign = -1.0 if outward else 1.0
                    nx, ny = sign * -dy / length, sign * dx / length
                    k = max(1, math.ceil(length))
                    for i in range(k):
                        f = (i + 0.5) / k
                        pieces.append((ax + f * dx, ay + f * dy, nx, ny, length / k))
            rows.append(pieces)
        width = max(len(r) for r in rows)
        # Padding pieces have no length, so they push with exactly nothing.
        table = np.zeros((len(rows), width, 5))
        table[..., 0:2] = 1e6
        for j, r in enumerate(rows):
            table[j, : len(r)] = r
        self.pieces = table  # (n, M, 5), as the compiled loops read them
        self.pcx, self.pcy, self.pnx, self.pny, self.plen = np.moveaxis(table, -1, 0)

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.compiled:
            from rdw_sim.methods import kernels

            return kernels.messinger_force(  # type: ignore[no-any-return]
                as_rows(x), as_rows(y),
                self.pieces, self.C, self.LAMBDA,
            )  # fmt: skip
        dx = x[..., None] - self.pcx
        dy = y[..., None] - self.pcy
        d = np.maximum(np.hypot(dx, dy), 1e-6)
        facing = dx * self.pnx + dy * self.pny > 0
        mag = np.where(facing, self.C * self.plen / libm.power(d, self.LAMBDA), 0.0)
        return normalised((mag * dx / d).sum(axis=-1), (mag * dy / d).sum(axis=-1))

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        p = batch.params
        fx, fy = self.force(batch, batch.px, batch.py)
        if self.compiled:
            from rdw_sim.methods import kernels

            r = self.rooms
            steer = kernels.messinger_steer(
                batch.px, batch.py, batch.ph, batch.turn_step, batch.walk_advance, fx, fy,
                r.wall_rows, r.wall_valid, r.obstacle_edge_rows, r.obstacle_edge_valid,
                r.obstacles.present, p.gain_r_min, p.gain_r_max, p.min_radius,
                self.MAX_RATE, dt,
            )  # fmt: skip
            return steer, np.ones(batch.shape)
        steer_dir = steering_direction(signed_bearing(fx, fy, batch.ph))
        step = batch.walk_advance  # g_t = 1
        rate = np.degrees(step / dt / p.min_radius)  # h = 360 v / (2 pi R), deg/s
        _, _, m = nearest_obstacle_point(self.rooms, batch.px, batch.py)
        t = 1.0 - m / p.min_radius
        rate = np.where(m < p.min_radius, (1.0 - t) * rate + t * self.MAX_RATE, rate)
        curvature = steer_dir * np.radians(rate) * dt / np.maximum(0.001, step)
        by_curvature = curvature_turn(batch, curvature, step, dt)
        g_r = np.where(batch.turn_step * steer_dir > 0, p.gain_r_min, p.gain_r_max)
        by_rotation = rotation_gain_turn(batch, g_r, dt)
        return larger(by_curvature, by_rotation), np.ones(batch.shape)


class DAPF(ThomasAPF):
    """Dong et al.'s dynamic APF (DynamicAPF_Redirector.cs), with other users in other
    rooms (so the user-user and avatar forces, :83-93, are nothing).

    Wall force ``F`` (:64-114): ``d / |d|^2`` from the nearest point of every boundary and
    (reversed) obstacle edge whose inner side the user is on, not normalised. Pull
    (:49-50): the unit direction to the steering target times ``0.5 |F|``; the redirection
    faces ``normalize(F + pull)`` with Thomas's rule (:321-345).

    Steering target (:167-318), as written:

    - Primary target (:173-222): the best point of a 1 m grid in the quadrant of the two
      boundary edges ahead, scored by the summed distance to other users in the room;
      with none, every score is 0, never ``> maxsum = 0``, so it is the user's own
      position.
    - Rectangle (:227-287): over pairs of boundary vertices sorted by x (a stable sort
      here; C#'s List.Sort is not, which matters only for equal x and equal area) that
      straddle the primary target in x, the nearest vertex above and below in y among
      those between them; the largest area wins, the last of equals (``>=``).
    - Grid (:289-315): ``target = start + (0.5 + j, 0.5 + i)``, ``start = primary +
      LEFT * (0, 1) + DOWN * (1, 0)`` (the C# swaps the axes), ``i < (int)(RIGHT - LEFT)``,
      ``j < (int)(UP - DOWN)``, score ``b1 D1 - b2 D2`` (b1 = 2, b2 = 1), first best.
      ``D2 = |target - start - spaceCenterPoint|`` with ``spaceCenterPoint`` never set
      (``Vector2 == null`` is always false, :296), so ``|target - start|``. ``D1`` is
      ``GetNearestDistToTrackingSpace(trackingSpace, target)``, which flattens the
      Vector2 it is given as a Vector3 ``(x, y, 0)`` to ``(x, 0)`` (Utilities.cs:446-448):
      the distance from ``(target.x, 0)`` in OpenRDW2's frame to the boundary. That frame
      is taken as centred on the room's bounding box, where OpenRDW2 puts the rooms it
      generates; so ``D1`` depends on ``target.x`` alone, and ``i = 0`` always wins.

    No rectangle, or one under 1 m a side, gives no pull (the C# steers to the primary
    target, the user's own position, whose direction normalises to zero). The rounding
    of ``(int)(RIGHT - LEFT)`` is done on vertex coordinates in float64 (the C#'s float32
    differences can drop a metre at exact integers).
    """

    name = "dapf"
    B1, B2 = 2.0, 1.0  # :33-34
    PULL_SHARE = 0.5  # :49

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        verts = self.rooms.vertices
        v = max(len(p) for p in verts)
        # The boundary's corners sorted by x (:240-243), padded at the end.
        self.corner_x = np.zeros((len(verts), v))
        self.corner_y = np.zeros((len(verts), v))
        for j, pts in enumerate(verts):
            order = np.argsort(pts[:, 0], kind="stable")
            self.corner_x[j, : len(pts)] = pts[order, 0]
            self.corner_y[j, : len(pts)] = pts[order, 1]
        self.corners = np.array([len(p) for p in verts], dtype=np.int64)
        self.users = np.arange(len(verts))
        self.columns = np.arange(math.floor(float(self.rooms.size[:, 1].max()) + 1e-9) + 1)
        self.centre_y = np.ascontiguousarray(self.rooms.centre[:, 1])

    def wall_force(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``F`` (:64-114) at points ``(..., n)``."""
        fx = np.zeros(np.shape(x))
        fy = np.zeros(np.shape(x))
        for edges, sign in ((self.rooms.walls, 1.0), (self.rooms.obstacle_edges, -1.0)):
            if not edges.present:
                continue
            rx, ry, d = edges.from_nearest(x, y)
            inner = edges.valid & (sign * (rx * edges.left_x + ry * edges.left_y) > 0)
            inv = np.where(inner, 1.0 / np.maximum(d * d, 1e-12), 0.0)
            fx = fx + (rx * inv).sum(axis=(-2, -1))
            fy = fy + (ry * inv).sum(axis=(-2, -1))
        return fx, fy

    def steering_target(
        self, x: FloatArray, y: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The steering target (:167-318) for users at ``(..., n)``, and whether there is
        one (1.0) or the pull is nothing (0.0)."""
        n = self.corner_x.shape[0]
        rows_x = np.ascontiguousarray(np.reshape(x, (-1, n)), dtype=np.float64)
        rows_y = np.ascontiguousarray(np.reshape(y, (-1, n)), dtype=np.float64)
        from rdw_sim.methods.kernels import widest_rectangles  # numba: imported on first use

        best, pair, up_b, down_b = widest_rectangles(
            self.corner_x, self.corner_y, self.corners, rows_x, rows_y
        )
        best, up_b, down_b = (a.reshape(np.shape(x)) for a in (best, up_b, down_b))
        found = best >= 0
        x_lo = self.corner_x[self.users, pair[..., 0]].reshape(np.shape(x))
        x_hi = self.corner_x[self.users, pair[..., 1]].reshape(np.shape(x))
        rows = np.floor(x_hi - x_lo + 1e-9)  # (int)(RIGHT - LEFT)
        cols = np.floor(up_b - down_b + 1e-9)  # (int)(UP - DOWN)
        found &= (rows >= 1) & (cols >= 1)
        start_x = np.where(found, x + down_b, x)
        start_y = np.where(found, y + (x_lo - x), y)
        # Candidate columns on an axis before the users': i = 0 wins (see the docstring).
        j = self.columns[:, None]  # (J, 1)
        tx = start_x[..., None, :] + 0.5 + j  # (..., J, n)
        cy = np.broadcast_to(self.rooms.centre[:, 1], tx.shape)
        _, _, d = self.rooms.walls.from_nearest(tx, cy)  # D1 at the C#'s (x, 0)
        d1 = d.min(axis=(-2, -1))  # padding edges lie at FAR, never the nearest
        score = self.B1 * d1 - self.B2 * np.hypot(0.5 + j, 0.5)
        score = np.where(j < cols[..., None, :], score, -np.inf)
        jb = np.argmax(score, axis=-2)  # the first best, as the C#'s strict ``>``
        return (
            np.where(found, start_x + 0.5 + jb, x),
            np.where(found, start_y + 0.5, y),
            found.astype(np.float64),
        )

    def force(self, batch: Batch, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.compiled:
            from rdw_sim.methods import kernels

            r = self.rooms
            return kernels.dapf_force(  # type: ignore[no-any-return]
                as_rows(x), as_rows(y),
                r.wall_rows, r.wall_valid, r.walls.present, r.obstacle_edge_rows,
                r.obstacle_edge_valid, r.obstacle_edges.present, self.corner_x,
                self.corner_y, self.corners, self.centre_y, len(self.columns), self.B1,
                self.B2, self.PULL_SHARE,
            )  # fmt: skip
        fx, fy = self.wall_force(x, y)
        tx, ty, found = self.steering_target(x, y)
        ux, uy = normalised((tx - x) * found, (ty - y) * found)
        pull = self.PULL_SHARE * np.hypot(fx, fy)
        return normalised(fx + ux * pull, fy + uy * pull)
