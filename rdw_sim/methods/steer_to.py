"""Steer-to methods as OpenRDW2 implements them (Assets/OpenRDW/Scripts/Redirection/
Redirectors/): S2C and S2O on SteerToRedirector.cs, and ZigZag (ZigZagRedirector.cs).
They reset with R2G on Thomas's force (R2G_Resetter.cs:36-41)."""

from __future__ import annotations

import math

import numpy as np

from rdw_core import libm
from rdw_core.params import FloatArray
from rdw_sim.batch import Batch
from rdw_sim.methods.base import SteeringMethod
from rdw_sim.methods.forces import (
    bearing_to,
    curvature_turn,
    delta_dir,
    is_moving,
    larger,
    rotation_gain_turn,
    signed_bearing,
    steering_direction,
    unity_sign,
)


class SteerTo(SteeringMethod):
    """OpenRDW2's steer-to rule (SteerToRedirector.cs:35-100), as written, per step.

    Curvature +-1/R toward the target whenever walking, undamped (:45, :60); g_t = 1
    (:61). The rotation part as the C# computes it: ``r = |deltaDir * 0.8 - 1|`` when
    turning toward the target, else ``|deltaDir * 1.49 - 1|`` (:48-59; the C# subtracts 1
    degree from the scaled turn where ``deltaDir * (g - 1)`` was likely meant), times the
    steering direction, damped by ``sin(90 deg * bearing / 45 deg)`` within 45 deg
    (:69-75) and by ``dist / 1.25`` within 1.25 m (:85-88), smoothed ``0.875 last +
    0.125 new`` (:93-95), then ``g_r = 1 + final / max(0.001, deltaDir)`` (:97), clamped
    and applied only while turning at >= 15 deg/s. ``max(0.001, deltaDir)`` makes every
    counter-clockwise turn divide by 0.001, so its ``g_r`` clamps to 0.8 or 1.49 by the
    sign of the smoothed rotation alone. Curvature set first, rotation gain second.

    ``deltaDir`` is the user's own turn per step (the C# has it per frame at 50 Hz), so
    the 1-degree constant weighs as per step here; the smoothing also runs per step.
    """

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        self.last_rotation = np.zeros(batch.shape)  # lastRotationApplied, degrees
        centre = self.rooms.centre  # S2CRedirector.cs:19-20, S2ORedirector.cs:15-16
        self.centre_x = np.ascontiguousarray(centre[:, 0])
        self.centre_y = np.ascontiguousarray(centre[:, 1])
        self.cx = np.broadcast_to(self.centre_x, batch.shape)
        self.cy = np.broadcast_to(self.centre_y, batch.shape)

    def pick_target(self, batch: Batch) -> tuple[FloatArray, FloatArray]:
        """PickRedirectionTarget: the physical point steered to, ``(T, n)`` each."""
        raise NotImplementedError

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        p = batch.params
        tx, ty = self.pick_target(batch)
        if self.compiled:
            from rdw_sim.methods import kernels  # numba: imported on first use

            steer = kernels.steer_to(
                batch.px, batch.py, batch.ph, batch.turn_step, batch.walk_advance, batch.live,
                batch.phase, self.last_rotation, tx, ty, p.gain_r_min, p.gain_r_max,
                p.min_radius, dt,
            )  # fmt: skip
            return steer, np.ones(batch.shape)
        bearing, dist = bearing_to(batch, tx, ty)
        steer_dir = steering_direction(bearing)
        turn = delta_dir(batch)
        toward = turn * steer_dir < 0
        r = np.where(toward, np.abs(turn * p.gain_r_min - 1.0), np.abs(turn * p.gain_r_max - 1.0))
        proposed = steer_dir * r
        off = np.degrees(np.abs(bearing))
        proposed = np.where(
            off <= 45.0, proposed * libm.sin(np.radians(90.0 * off / 45.0)), proposed
        )
        proposed = np.where(dist <= 1.25, proposed * dist / 1.25, proposed)
        final = 0.875 * self.last_rotation + 0.125 * proposed
        self.last_rotation = np.where(is_moving(batch), final, self.last_rotation)
        by_curvature = curvature_turn(batch, steer_dir / p.min_radius, batch.walk_advance, dt)
        g_r = 1.0 + final / np.maximum(0.001, turn)
        by_rotation = rotation_gain_turn(batch, g_r, dt)
        return larger(by_curvature, by_rotation), np.ones(batch.shape)


class S2C(SteerTo):
    """Steer to centre (S2CRedirector.cs:12-50): to the tracking space's bounding-box
    centre; while the centre is 160 degrees or more off the heading, to a temporary
    target 4 m away at 90 degrees toward the centre's side, placed once when that starts
    and kept (fixed in the room) until the centre comes back within 160 degrees."""

    name = "s2c"
    BEHIND = 160.0 * math.pi / 180.0  # :9
    TEMP_DISTANCE = 4.0  # :10

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        self.has_temp = np.zeros(batch.shape, dtype=bool)
        self.temp_x = np.zeros(batch.shape)
        self.temp_y = np.zeros(batch.shape)

    def pick_target(self, batch: Batch) -> tuple[FloatArray, FloatArray]:
        if self.compiled:
            from rdw_sim.methods import kernels

            return kernels.s2c_targets(  # type: ignore[no-any-return]
                batch.px, batch.py, batch.ph, batch.live, batch.phase, self.centre_x,
                self.centre_y, self.has_temp, self.temp_x, self.temp_y, self.BEHIND,
                self.TEMP_DISTANCE,
            )  # fmt: skip
        bearing, _ = bearing_to(batch, self.cx, self.cy)
        behind = np.abs(bearing) >= self.BEHIND
        moving = is_moving(batch)
        # Quaternion.Euler(0, directionToCenter * 90, 0) (:36): the centre's side, and
        # Mathf.Sign(0) = +1 (clockwise in Unity) for a centre dead behind.
        side = np.where(bearing > 0, 1.0, -1.0) * (math.pi / 2)
        new = moving & behind & ~self.has_temp
        self.temp_x = np.where(
            new, batch.px + self.TEMP_DISTANCE * libm.cos(batch.ph + side), self.temp_x
        )
        self.temp_y = np.where(
            new, batch.py + self.TEMP_DISTANCE * libm.sin(batch.ph + side), self.temp_y
        )
        self.has_temp = np.where(moving, behind, self.has_temp)
        use = behind & self.has_temp
        return np.where(use, self.temp_x, self.cx), np.where(use, self.temp_y, self.cy)


class S2O(SteerTo):
    """Steer to orbit (S2ORedirector.cs:8-64): an orbit around the bounding-box centre of
    radius 7.5 m, or a quarter of the shorter side when either side is 30 m or less
    (:19-26); from outside it, the two tangent points (``alpha = acos(R / d)``), from
    inside, the two orbit points 60 degrees either side of the user's (:41-56), both seen
    from the centre; the one fewer degrees off the heading wins, the clockwise one of
    equals (:60-63)."""

    name = "s2o"
    INSIDE_ANGLE = 60.0 * math.pi / 180.0  # :6

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        size = self.rooms.size
        small = (size[:, 0] <= 30.0) | (size[:, 1] <= 30.0)
        self.radius = np.where(small, size.min(axis=1) / 4.0, 7.5)  # (n,)

    def pick_target(self, batch: Batch) -> tuple[FloatArray, FloatArray]:
        if self.compiled:
            from rdw_sim.methods import kernels

            return kernels.s2o_targets(  # type: ignore[no-any-return]
                batch.px, batch.py, batch.ph, self.centre_x, self.centre_y, self.radius,
                self.INSIDE_ANGLE,
            )  # fmt: skip
        ox, oy = batch.px - self.cx, batch.py - self.cy  # -userToCenter
        d = np.hypot(ox, oy)
        safe = np.where(d > 0, d, 1.0)
        ux, uy = ox / safe, oy / safe  # a user at the centre gets the centre itself
        tangent = libm.arccos(np.clip(self.radius / safe, -1.0, 1.0))
        alpha = np.where(d < self.radius, self.INSIDE_ANGLE, tangent)

        def candidate(turn: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            c, s = libm.cos(turn), libm.sin(turn)
            tx = self.cx + self.radius * (c * ux - s * uy)
            ty = self.cy + self.radius * (s * ux + c * uy)
            return tx, ty, np.abs(signed_bearing(tx - batch.px, ty - batch.py, batch.ph))

        # Euler(0, +alpha, 0) turns clockwise in Unity: -alpha here, and it wins ties.
        x1, y1, off1 = candidate(-alpha)
        x2, y2, off2 = candidate(alpha)
        first = off1 <= off2
        return np.where(first, x1, x2), np.where(first, y1, y2)


class ZigZag(SteeringMethod):
    """ZigZag (ZigZagRedirector.cs): the user's current virtual waypoint is mapped onto
    one of two real targets, switching target at every waypoint (:76-97), Razzaque-style.

    The C# maps the waypoints of whatever path the user walks (``movementManager.
    waypoints``, :38-51, :126-135), so it needs no zig-zag path: here the RandomTurn
    waypoint ``(batch.tx, batch.ty)``, the previous one kept for the rule that drops
    g_t within 0.1 m of it (:171-173; 0.1 m in auto-pilot, :67-71). Per step, with every
    angle in the C#'s clockwise degrees (:110-186): the injection needed to turn the real
    target's direction onto the virtual one's, split between rotation gain (at most
    ``0.2 x`` the turn left to the virtual target, :149) and curvature (at most what the
    remaining ``|virtual distance| / 1.26`` metres give at 1/R, and twice the rest, :151);
    ``g_c = that / distance``, ``g_r = that / turn left`` signed by the user's own turn
    (:156-157, :164), ``g_t = |real target - virtual target| / real distance`` signed by
    ``cos`` of the walk's angle to ``virtual target - real target`` (:154-163); capped
    (:168-169), NaN made 0 (:176-181), g_t, g_r, curvature set in that order (:182-184).

    What differs. The real targets: the C# puts them at world (0, 0, 0) and (3, 0, 3)
    when it first runs (:12, :53-57, :189-197), in the avatar root's frame, which is the
    room's origin (the bounding-box centre of the rooms OpenRDW2 generates) only when the
    virtual and physical starts coincide (MovementManager.cs:358-370). Here they are that
    centre (even where it is not walkable, as there) and a point 3 m along x and y from
    it, pulled toward the centre until it is inside the room and ``buffer + 0.5`` m from
    every wall (a 5 m room gets (4.09, 4.09) for (5.5, 5.5)). The C# takes the
    real-target distance between a root-frame and a tracking-space point (:140); here
    both are physical. Its world positions are those of the virtual frame the engine's
    two poses define at the step's start; the waypoint before the first is the virtual
    start (the C# starts at ``waypointIndex = 1``, :24).
    """

    name = "zigzag"
    OFFSET = (3.0, 3.0)  # RealTarget1DefaultPosition (:12)
    CLEAR = 0.5  # m beyond the buffer that a pulled-in real target keeps from walls
    NEAR = 0.1  # m: WAYPOINT_UPDATE_DISTANCE in auto-pilot (:69)

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        centre = self.rooms.centre
        far = np.empty_like(centre)
        for j, c in enumerate(batch.geo.clearances):
            for s in np.linspace(1.0, 0.0, 101):
                x, y = centre[j, 0] + s * self.OFFSET[0], centre[j, 1] + s * self.OFFSET[1]
                inside = bool(c.inside(x, y))
                wall = float(c.wall_distance(np.array([x]), np.array([y]))[0])
                if inside and wall >= batch.params.buffer + self.CLEAR:
                    break
            far[j] = x, y
        self.real = np.stack([centre, far])  # (2, n, 2): real targets 0 and 1
        self.to_first = np.zeros(batch.shape, dtype=bool)  # headingToTarget0 (:23)
        self.goal_x, self.goal_y = batch.tx.copy(), batch.ty.copy()
        self.prev_x, self.prev_y = batch.vx.copy(), batch.vy.copy()

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        p = batch.params
        if self.compiled:
            from rdw_sim.methods import kernels  # numba: imported on first use

            b = batch
            return kernels.zigzag_steer(  # type: ignore[no-any-return]
                b.px, b.py, b.ph, b.vx, b.vy, b.vh, b.tx, b.ty, b.turn_step, b.walk_advance,
                b.live, b.phase, self.real, self.to_first, self.goal_x, self.goal_y,
                self.prev_x, self.prev_y, p.gain_t_min, p.gain_t_max, p.gain_r_min,
                p.gain_r_max, p.min_radius, self.NEAR, dt,
            )  # fmt: skip
        moving = is_moving(batch)
        reached = moving & ((batch.tx != self.goal_x) | (batch.ty != self.goal_y))
        self.prev_x = np.where(reached, self.goal_x, self.prev_x)
        self.prev_y = np.where(reached, self.goal_y, self.prev_y)
        self.goal_x = np.where(reached, batch.tx, self.goal_x)
        self.goal_y = np.where(reached, batch.ty, self.goal_y)
        self.to_first = self.to_first ^ reached  # :93-94
        which = np.where(self.to_first, 0, 1)
        users = np.arange(batch.shape[1])
        rx, ry = self.real[which, users, 0], self.real[which, users, 1]
        # Virtual and real directions, each seen from its own heading, then clockwise deg.
        to_vx, to_vy = batch.tx - batch.vx, batch.ty - batch.vy
        to_rx, to_ry = rx - batch.px, ry - batch.py
        b_virtual = signed_bearing(to_vx, to_vy, batch.vh)
        b_real = signed_bearing(to_rx, to_ry, batch.ph)
        angle_to_real = -np.degrees(b_real)  # :138
        angle_to_virtual = -np.degrees(b_virtual)  # :139
        required = -np.degrees(np.remainder(b_virtual - b_real + np.pi, 2 * np.pi) - np.pi)
        dist_real = np.hypot(to_rx, to_ry)  # :140
        min_translation = np.hypot(to_vx, to_vy) / p.gain_t_max  # :145
        sign = unity_sign(required)
        by_rotation_deg = sign * np.minimum(
            np.abs(required), np.abs(angle_to_virtual * (p.gain_r_min - 1.0))
        )  # :149
        remaining = required - by_rotation_deg
        by_curvature_deg = sign * np.minimum(
            min_translation * (180.0 / math.pi / p.min_radius), np.abs(2 * remaining)
        )  # :151
        # The real target's position in the virtual world (realTargetPosition, :136).
        rot = batch.vh - batch.ph
        wx = batch.vx + libm.cos(rot) * to_rx - libm.sin(rot) * to_ry
        wy = batch.vy + libm.sin(rot) * to_rx + libm.cos(rot) * to_ry
        required_translation = np.hypot(wx - batch.tx, wy - batch.ty)  # :154
        near = dist_real < self.NEAR
        with np.errstate(invalid="ignore", divide="ignore"):
            g_c = np.where(near, 0.0, by_curvature_deg / min_translation)
            g_r = np.where(
                near | (np.abs(angle_to_real) < math.radians(1.0)),
                0.0,
                by_rotation_deg / np.abs(angle_to_virtual),
            )
            g_t = np.where(near, 0.0, required_translation / dist_real)
            # cos of deltaPos's angle to (virtual - real target); Angle(0, v) is 0 (:163).
            ex, ey = batch.tx - wx, batch.ty - wy
            e = np.hypot(ex, ey)
            walking = batch.walk_advance > 0
            cos_walk = np.where(
                walking & (e > 0), (libm.cos(batch.vh) * ex + libm.sin(batch.vh) * ey) / e, 1.0
            )
        g_t = cos_walk * np.abs(g_t)
        g_r = g_r * unity_sign(delta_dir(batch))  # :164
        g_t = np.where(
            g_t > 0, np.minimum(g_t, p.gain_t_max - 1), np.maximum(g_t, p.gain_t_min - 1)
        )
        g_r = np.where(
            g_r > 0, np.minimum(g_r, p.gain_r_max - 1), np.maximum(g_r, p.gain_r_min - 1)
        )
        at_previous = np.hypot(batch.vx - self.prev_x, batch.vy - self.prev_y) < self.NEAR
        g_t = np.where(at_previous, 0.0, g_t)  # :171-173
        g_t, g_r, g_c = (np.where(np.isnan(g), 0.0, g) for g in (g_t, g_r, g_c))
        gain = np.clip(g_t + 1.0, p.gain_t_min, p.gain_t_max)
        by_rotation = rotation_gain_turn(batch, g_r + 1.0, dt)
        by_curvature = curvature_turn(batch, np.radians(g_c), batch.walk_advance / gain, dt)
        return larger(by_rotation, by_curvature), np.asarray(gain)
