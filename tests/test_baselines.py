"""The comparison methods against OpenRDW2's C# (github.com/omegafantasy/OpenRDW2,
Assets/OpenRDW/Scripts/): each expected value is computed here, in plain Python, from the
C# formula cited beside it, on hand-made poses in hand-made rooms."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim import SimConfig
from rdw_sim.batch import Batch
from rdw_sim.methods import SteeringMethod, apf, kernels, make_method
from rdw_sim.methods.apf import DAPF, ThomasAPF
from rdw_sim.methods.forces import r2g_headings, rooms_of
from rdw_sim.methods.steer_to import S2C, S2O, ZigZag
from tests.spaces import disc

P = ControllerParams()
R = P.min_radius  # CURVATURE_RADIUS = 7.5 (GlobalConfiguration.cs:104)
DT = 0.05
SQUARE_RING = [(0.0, 0.0), (5.0, 0.0), (5.0, 5.0), (0.0, 5.0)]
SQUARE = PhysicalSpace(SQUARE_RING)
L_RING = [(0.0, 0.0), (6.0, 0.0), (6.0, 3.0), (3.0, 3.0), (3.0, 6.0), (0.0, 6.0)]
L_SHAPE = PhysicalSpace(L_RING)
ROOM_RING = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
BLOCK = [(4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)]  # counter-clockwise, as OpenRDW2's
ROOM_WITH_BLOCK = PhysicalSpace(ROOM_RING, [BLOCK])
Vec = tuple[float, float]


def _batch(
    space: PhysicalSpace, x: float, y: float, h: float, *, turn: float = 0.0, advance: float = 0.0
) -> Batch:
    b = Batch([space], np.random.SeedSequence(0).spawn(1), P, SimConfig(dt=DT))
    b.px[:], b.py[:], b.ph[:] = x, y, h
    b.turn_step[:] = turn
    b.walk_advance[:] = advance
    return b


def _steer(name: str, b: Batch) -> tuple[float, float]:
    m = make_method(name)
    assert isinstance(m, SteeringMethod)
    m.setup(b)
    extra, gain = m.steer(b, DT)
    return float(extra[0, 0]), float(gain[0, 0])


# -- plain-Python geometry, as Utilities.cs computes it -------------------------------------


def sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1]


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1]


def norm(a: Vec) -> float:
    return math.hypot(a[0], a[1])


def unit(a: Vec) -> Vec:
    n = norm(a)
    return (a[0] / n, a[1] / n) if n > 0 else (0.0, 0.0)


def nearest_pos(pos: Vec, poly: Sequence[Vec]) -> Vec:
    """Utilities.GetNearestPos (Utilities.cs:406-444), over the closed polygon."""
    best, best_d = (0.0, 0.0), math.inf
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        pq = sub(q, p)
        if dot(pq, sub(pos, p)) > 0 and dot(sub(p, q), sub(pos, q)) > 0:
            t = dot(pq, sub(pos, p)) / dot(pq, pq)
            cands = [(p[0] + t * pq[0], p[1] + t * pq[1])]
        else:
            cands = [p, q]
        for c in cands:
            if norm(sub(pos, c)) < best_d:
                best, best_d = c, norm(sub(pos, c))
    return best


def rotate_ccw90(v: Vec) -> Vec:
    """Utilities.RotateVector(v, -90) (Utilities.cs:78-86): +90 degrees, standard sense."""
    return -v[1], v[0]


def edges(ring: Sequence[Vec]) -> list[tuple[Vec, Vec]]:
    return [(ring[i], ring[(i + 1) % len(ring)]) for i in range(len(ring))]


def thomas_force(
    pos: Vec,
    ring: Sequence[Vec],
    obstacles: Sequence[Sequence[Vec]] = (),
    *,
    side_test: bool = True,
) -> Vec:
    """ThomasAPF_Redirector.cs:24-80 (``side_test=False`` drops :39, to show it matters)."""
    points = []
    for p, q in edges(ring):
        near = nearest_pos(pos, [p, q])
        if not side_test or dot(unit(rotate_ccw90(sub(q, p))), unit(sub(pos, near))) > 0:
            points.append(near)
    points += [nearest_pos(pos, ob) for ob in obstacles]  # :46-50
    ng = (0.0, 0.0)
    for ob in points:
        d = sub(pos, ob)
        g = 1 / norm(d) / norm(d)  # -gDelta = 1/|d| * d.normalized (:74-76)
        ng = (ng[0] + g * d[0], ng[1] + g * d[1])
    return unit(ng)  # :78


def unity_signed_angle(a: Vec, b: Vec) -> float:
    """Utilities.GetSignedAngle (Utilities.cs:46-54) on (x, z) vectors: degrees,
    clockwise positive, Mathf.Sign(0) = +1; Vector3.Angle of a zero vector is 0."""
    if norm(a) == 0 or norm(b) == 0:
        return 0.0
    cross_y = a[1] * b[0] - a[0] * b[1]  # Vector3.Cross((ax, 0, ay), (bx, 0, by)).y
    cos = max(-1.0, min(1.0, dot(a, b) / norm(a) / norm(b)))
    return (1.0 if cross_y >= 0 else -1.0) * math.degrees(math.acos(cos))


def unity_angle(a: Vec, b: Vec) -> float:
    return abs(unity_signed_angle(a, b))


def unity_rotate(v: Vec, deg: float) -> Vec:
    """Quaternion.Euler(0, deg, 0) * v on (x, z) vectors: clockwise by ``deg``."""
    a = -math.radians(deg)
    return v[0] * math.cos(a) - v[1] * math.sin(a), v[0] * math.sin(a) + v[1] * math.cos(a)


def steering_direction(heading: float, desired: Vec) -> float:
    """desiredSteeringDirection = -Sign(GetSignedAngle(currDir, desired)) (:96)."""
    angle = unity_signed_angle((math.cos(heading), math.sin(heading)), desired)
    return -(1.0 if angle >= 0 else -1.0)


def clamp(v: float, lo: float, hi: float) -> float:
    return max(lo, min(hi, v))


def physical_effect(
    turn: float, step: float, g_r: float, curvature: float, *, curvature_first: bool
) -> float:
    """Redirector.cs:51-82 in this simulator's terms: the rotation of g_r while turning at
    >= 15 deg/s (RedirectionManager.cs:26, 606), of curvature while walking over 0.2 m/s
    (:25, 598); the later set replaces the earlier only when strictly larger."""
    by_rotation = (
        turn * (1 / clamp(g_r, 0.8, 1.49) - 1) if abs(turn) / DT >= math.radians(15) else 0.0
    )
    by_curvature = clamp(curvature, -1 / R, 1 / R) * step if step / DT > 0.2 else 0.0
    first, second = (by_curvature, by_rotation) if curvature_first else (by_rotation, by_curvature)
    return second if abs(second) > abs(first) else first


# -- Thomas APF ----------------------------------------------------------------------------


def _force(name: str, space: PhysicalSpace, x: float, y: float) -> Vec:
    m = make_method(name)
    assert isinstance(m, ThomasAPF)
    b = _batch(space, x, y, 0.0)
    m.setup(b)
    fx, fy = m.force(b, b.px, b.py)
    return float(fx[0, 0]), float(fy[0, 0])


def test_thomas_force_is_one_over_d_from_each_inner_edge() -> None:
    want = thomas_force((1.0, 0.6), SQUARE_RING)
    assert _force("thomas-apf", SQUARE, 1.0, 0.6) == pytest.approx(want, abs=1e-12)
    # The side test: from (1, 4) the L's inner corner edge (6, 3)-(3, 3) is behind its line.
    want = thomas_force((1.0, 4.0), L_RING)
    got = _force("thomas-apf", L_SHAPE, 1.0, 4.0)
    assert got == pytest.approx(want, abs=1e-12)
    unfiltered = thomas_force((1.0, 4.0), L_RING, side_test=False)
    assert abs(unfiltered[1] - got[1]) > 1e-3


def test_thomas_force_takes_one_nearest_point_per_obstacle() -> None:
    pos = (2.0, 3.2)  # below and left of the block's corner (4, 4)
    want = thomas_force(pos, ROOM_RING, [BLOCK])
    got = _force("thomas-apf", ROOM_WITH_BLOCK, *pos)
    assert got == pytest.approx(want, abs=1e-12)
    # Counting the corner once per edge that reaches it would push harder from it.
    per_edge = thomas_force(pos, ROOM_RING, [BLOCK, BLOCK])
    assert norm(sub(per_edge, got)) > 1e-3


def test_thomas_gains_follow_the_csharp() -> None:
    pos = (1.0, 0.6)
    f = thomas_force(pos, SQUARE_RING)
    # Walking along the wall with the force ahead: g_t 1 (:86-93), curvature toward it (:108).
    extra, gain = _steer("thomas-apf", _batch(SQUARE, *pos, 0.0, advance=0.05))
    assert gain == 1.0
    assert extra == pytest.approx(steering_direction(0.0, f) * 0.05 / R, abs=1e-15)
    assert extra > 0  # left: away from the wall at y = 0
    # Walking against the force: g_t = MAX_TRANS_GAIN, so the physical step is 0.05 / 1.26.
    extra, gain = _steer("thomas-apf", _batch(SQUARE, *pos, math.pi, advance=0.05))
    assert gain == P.gain_t_max
    assert extra == pytest.approx(steering_direction(math.pi, f) * 0.05 / 1.26 / R, abs=1e-15)
    # Turning in place at 90 deg/s toward the force (left): g_r = MIN_ROT_GAIN = 0.8 (:98-101,
    # deltaDir * desiredSteeringDirection < 0); away: MAX_ROT_GAIN = 1.49 (:103-107).
    turn = math.radians(90) * DT
    for sign, g_r in ((1.0, 0.8), (-1.0, 1.49)):
        extra, _ = _steer("thomas-apf", _batch(SQUARE, *pos, 0.0, turn=sign * turn))
        assert extra == pytest.approx(sign * turn * (1 / g_r - 1), abs=1e-15)
    # Under 15 deg/s no rotation gain applies (Redirector.cs:53).
    extra, _ = _steer("thomas-apf", _batch(SQUARE, *pos, 0.0, turn=math.radians(10) * DT))
    assert extra == 0.0


def test_thomas_steers_a_user_away_from_a_near_wall() -> None:
    b = _batch(SQUARE, 1.0, 0.6, -0.3, advance=0.05)  # walking slightly into y = 0
    m = ThomasAPF()
    m.setup(b)
    start = float(b.ph[0, 0])
    for _ in range(40):
        extra, gain = m.steer(b, DT)
        step = b.walk_advance / gain
        b.px += step * np.cos(b.ph)
        b.py += step * np.sin(b.ph)
        b.ph += extra
    assert float(b.ph[0, 0]) > start + 0.2  # 40 steps of 0.05 m / 7.5 m turn it 0.27 rad
    unsteered = 0.6 + 40 * 0.05 * math.sin(-0.3)  # 0.01 m from the wall
    assert float(b.py[0, 0]) > unsteered + 0.2


# -- Messinger APF -------------------------------------------------------------------------


def messinger_force(pos: Vec, ring: Sequence[Vec], obstacles: Sequence[Sequence[Vec]] = ()) -> Vec:
    """MessingerAPF_Redirector.cs:51-109: 1 m pieces, C L d / |d|^lambda, normalised."""
    c, lam = 0.00897, 2.656
    total = (0.0, 0.0)
    pairs = edges(ring) + [(q, p) for ob in obstacles for p, q in edges(ob)]  # :64 swaps
    for p, q in pairs:
        length = norm(sub(p, q))
        n_seg = math.ceil(length / 1.0)
        u = unit(sub(q, p))
        seg = length / n_seg
        for i in range(1, n_seg + 1):
            a = (p[0] + u[0] * (i - 1) * seg, p[1] + u[1] * (i - 1) * seg)
            b = (p[0] + u[0] * i * seg, p[1] + u[1] * i * seg)
            centre = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
            d = sub(pos, centre)
            if dot(unit(rotate_ccw90(sub(b, a))), unit(d)) > 0:
                k = c * seg / norm(d) ** lam
                total = (total[0] + k * unit(d)[0], total[1] + k * unit(d)[1])
    return unit(total)


def test_messinger_force_is_the_csharp_one() -> None:
    for space, ring, obstacles, pos in (
        (SQUARE, SQUARE_RING, [], (1.0, 0.6)),
        (ROOM_WITH_BLOCK, ROOM_RING, [BLOCK], (3.0, 3.5)),
    ):
        want = messinger_force(pos, ring, obstacles)
        assert _force("messinger-apf", space, *pos) == pytest.approx(want, abs=1e-12)


def test_messinger_curvature_is_proximity_scaled_and_gain_one() -> None:
    pos, m_dist = (1.0, 0.6), 0.6  # nearest wall: y = 0
    f = messinger_force(pos, SQUARE_RING)
    direction = steering_direction(0.0, f)
    for speed in (2.5, 1.0):
        step = speed * DT
        h = 360 * speed / (2 * math.pi * R)  # :143
        t = 1 - m_dist / R  # :152
        rate = (1 - t) * h + t * 15  # :153
        k = direction * rate * DT / (180 / math.pi) / max(0.001, step)  # :156
        extra, gain = _steer("messinger-apf", _batch(SQUARE, *pos, 0.0, advance=step))
        assert gain == 1.0  # :168
        assert extra == pytest.approx(clamp(k, -1 / R, 1 / R) * step, abs=1e-15)
        if speed == 2.5:
            assert abs(k) < 1 / R  # the proximity rule itself, under the cap
    # g_t stays 1 walking against the force (Thomas would give 1.26).
    _, gain = _steer("messinger-apf", _batch(SQUARE, *pos, math.pi, advance=0.05))
    assert gain == 1.0
    turn = math.radians(90) * DT
    extra, _ = _steer("messinger-apf", _batch(SQUARE, *pos, 0.0, turn=turn))  # toward f
    assert extra == pytest.approx(turn * (1 / 0.8 - 1), abs=1e-15)  # :158-161


# -- DAPF ----------------------------------------------------------------------------------


def dapf_wall_force(pos: Vec, ring: Sequence[Vec], obstacles: Sequence[Sequence[Vec]] = ()) -> Vec:
    """DynamicAPF_Redirector.cs:64-114: 1/d per facing edge, not normalised."""
    total = (0.0, 0.0)
    for p, q in edges(ring) + [(q, p) for ob in obstacles for p, q in edges(ob)]:
        near = nearest_pos(pos, [p, q])
        d = sub(pos, near)
        if dot(unit(rotate_ccw90(sub(q, p))), unit(d)) > 0:
            total = (total[0] + unit(d)[0] / norm(d), total[1] + unit(d)[1] / norm(d))
    return total


def point_line_relation(point: Vec, p: Vec, q: Vec) -> int:
    s = (point[0] - q[0]) * (p[1] - q[1]) - (point[1] - q[1]) * (p[0] - q[0])
    return 0 if s == 0 else (1 if s > 0 else 2)


def dapf_steering_target(pos: Vec, heading: float, ring: Sequence[Vec]) -> Vec | None:
    """GetPrimarySteeringTargetDir (DynamicAPF_Redirector.cs:167-318), line by line, in
    OpenRDW2's frame (the room's bounding box centred on the origin), no other users."""
    xs, ys = [p[0] for p in ring], [p[1] for p in ring]
    centre = ((min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2)
    space = [sub(p, centre) for p in ring]
    cur = sub(pos, centre)
    cur_dir = (math.cos(heading), math.sin(heading))
    for i in range(len(space)):  # :180-190
        b1 = [space[i], space[(i + 1) % len(space)]]
        b2 = [space[(i + 1) % len(space)], space[(i + 2) % len(space)]]
        f1, f2 = nearest_pos(cur, b1), nearest_pos(cur, b2)
        if dot(sub(f1, cur), cur_dir) >= 0 and dot(sub(f2, cur), cur_dir) >= 0:
            break
    x_dir, y_dir = unit(sub(f1, cur)), unit(sub(f2, cur))
    primary, maxsum = cur, 0.0
    for i in range(int(norm(sub(f1, cur)))):  # :197-222
        for j in range(int(norm(sub(f2, cur)))):
            t = (
                cur[0] + x_dir[0] / 2 + y_dir[0] / 2 + x_dir[0] * i + y_dir[0] * j,
                cur[1] + x_dir[1] / 2 + y_dir[1] / 2 + x_dir[1] * i + y_dir[1] * j,
            )
            if point_line_relation(t, *b1) == 2 or point_line_relation(t, *b2) == 2:
                continue
            total = 0.0  # the summed distance to other users in this room: none
            if total > maxsum:
                primary, maxsum = t, total
    pts = sorted(space, key=lambda v: v[0])  # :229-243 (Python's sort is stable)
    max_s, right, left, up, down = 0.0, math.inf, -math.inf, math.inf, -math.inf
    for lo in range(len(pts) - 1):  # :251-287
        for hi in range(lo + 1, len(pts)):
            left_x, right_x = pts[lo][0] - primary[0], pts[hi][0] - primary[0]
            if left_x <= 0 <= right_x:
                up_y, down_y, found_up, found_down = math.inf, -math.inf, False, False
                for k in range(lo, hi + 1):
                    dis = pts[k][1] - primary[1]
                    if 0 <= dis < up_y:
                        up_y, found_up = dis, True
                    if down_y < dis < 0:
                        down_y, found_down = dis, True
                area = (up_y - down_y) * (right_x - left_x)
                if found_up and found_down and area >= max_s:
                    max_s, right, left, up, down = area, right_x, left_x, up_y, down_y
    if not math.isfinite(right):
        return None
    steering = primary
    x_dir, y_dir = (0.0, 1.0), (1.0, 0.0)  # :292-293
    start = (
        primary[0] + left * x_dir[0] + down * y_dir[0],
        primary[1] + left * x_dir[1] + down * y_dir[1],
    )
    maxsum = -math.inf
    space_center_point = (0.0, 0.0)  # never set: `Vector2 == null` is false (:296)
    for i in range(int(round(right - left, 9))):  # :301-315
        for j in range(int(round(up - down, 9))):
            t = (
                start[0] + x_dir[0] / 2 + y_dir[0] / 2 + x_dir[0] * i + y_dir[0] * j,
                start[1] + x_dir[1] / 2 + y_dir[1] / 2 + x_dir[1] * i + y_dir[1] * j,
            )
            flattened = (t[0], 0.0)  # FlattenedPos2D(Vector3(x, y, 0)) (Utilities.cs:448)
            d1 = min(norm(sub(flattened, nearest_pos(flattened, [p, q]))) for p, q in edges(space))
            d2 = norm(sub(sub(t, start), space_center_point))
            if 2 * d1 - 1 * d2 > maxsum:
                steering, maxsum = t, 2 * d1 - 1 * d2
    if steering == primary:
        return None
    return steering[0] + centre[0], steering[1] + centre[1]


@pytest.mark.parametrize(
    ("space", "ring", "pos", "heading"),
    [
        (SQUARE, SQUARE_RING, (1.0, 0.6), 0.0),
        (SQUARE, SQUARE_RING, (3.7, 2.2), 2.0),
        (L_SHAPE, L_RING, (1.0, 4.0), -1.0),
        (L_SHAPE, L_RING, (4.5, 1.0), 3.0),
        (PhysicalSpace.rectangle(2.5, 5), [(0, 0), (2.5, 0), (2.5, 5), (0, 5)], (1.2, 3.3), 0.5),
    ],
)
def test_dapf_steering_target_and_force_follow_the_csharp(
    space: PhysicalSpace, ring: list[Vec], pos: Vec, heading: float
) -> None:
    m = DAPF()
    b = _batch(space, *pos, heading)
    m.setup(b)
    tx, ty, found = m.steering_target(b.px, b.py)
    want = dapf_steering_target(pos, heading, ring)
    assert want is not None and found[0, 0] == 1.0
    assert (float(tx[0, 0]), float(ty[0, 0])) == pytest.approx(want, abs=1e-9)
    f = dapf_wall_force(pos, ring)
    pull = unit(sub(want, pos))
    total = unit((f[0] + pull[0] * 0.5 * norm(f), f[1] + pull[1] * 0.5 * norm(f)))  # :49-50
    fx, fy = m.force(b, b.px, b.py)
    assert (float(fx[0, 0]), float(fy[0, 0])) == pytest.approx(total, abs=1e-12)


def test_dapf_wall_force_counts_every_facing_obstacle_edge() -> None:
    pos = (3.0, 3.0)  # both block edges at the corner (4, 4) face the user
    m = DAPF()
    b = _batch(ROOM_WITH_BLOCK, *pos, 0.0)
    m.setup(b)
    fx, fy = m.wall_force(b.px, b.py)
    want = dapf_wall_force(pos, ROOM_RING, [BLOCK])
    assert (float(fx[0, 0]), float(fy[0, 0])) == pytest.approx(want, abs=1e-12)
    walls = dapf_wall_force(pos, ROOM_RING)
    assert want[0] - walls[0] == pytest.approx(-2 * 0.5)  # twice (-1, -1) / 2


# -- R2G -----------------------------------------------------------------------------------


def _fan_room() -> PhysicalSpace:
    """Four small obstacles just out of reach above a user at (2.5, 0.3): together they
    push harder than the wall below pulls back."""
    obstacles = []
    for deg in (55, 80, 100, 125):
        cx, cy = 2.5 + 0.4 * math.cos(math.radians(deg)), 0.3 + 0.4 * math.sin(math.radians(deg))
        obstacles.append(
            [
                (cx - 0.04, cy - 0.04),
                (cx + 0.04, cy - 0.04),
                (cx + 0.04, cy + 0.04),
                (cx - 0.04, cy + 0.04),
            ]
        )
    return PhysicalSpace(SQUARE_RING, obstacles)


def test_r2g_faces_the_force_or_turns_a_triggering_user_to_the_wall_normal() -> None:
    # At the right wall, facing it: the force points away from the wall, so face it.
    b = _batch(SQUARE, 4.7, 2.0, 0.0)
    b.due[:] = True
    m = make_method("none")
    assert isinstance(m, SteeringMethod)
    m.setup(b)
    h = float(m.reset_headings(b, np.array([0]))[0, 0])
    f = thomas_force((4.7, 2.0), SQUARE_RING)
    assert h == pytest.approx(math.atan2(f[1], f[0]), abs=1e-12)
    assert math.cos(h) < -0.7
    # Four obstacles above outweigh the wall below: the force points into the wall, so the
    # triggering user faces away from the nearest point (R2G_Resetter.cs:58-64).
    space = _fan_room()
    fan = [[tuple(p) for p in ob] for ob in space.obstacles]
    f = thomas_force((2.5, 0.3), SQUARE_RING, fan)
    assert f[1] < 0  # the premise: Thomas's force points into the wall at y = 0
    b = _batch(space, 2.5, 0.3, -math.pi / 2)
    b.due[:] = True
    m.setup(b)
    assert float(m.reset_headings(b, np.array([0]))[0, 0]) == pytest.approx(math.pi / 2)


def test_r2g_wall_normal_is_from_the_nearest_point_and_only_within_the_buffer() -> None:
    rooms = rooms_of(_batch(ROOM_WITH_BLOCK, 5.0, 1.0, 0.0).geo)

    def heading(x: float, y: float, f: Vec, due: bool) -> float:
        one = np.array([[1.0]])
        return float(
            r2g_headings(
                rooms, one * f[0], one * f[1], one * x, one * y, one * 0.0,
                np.array([[due]]), P.buffer,
            )[0, 0]
        )  # fmt: skip

    into_corner = unit((1.0, 1.0))
    # 0.28 m from the block's corner (4, 4): the normal is corner -> user, (-1, -1) / sqrt 2,
    # no edge's normal (R2G_Resetter.cs:44, 58, 60).
    assert heading(3.8, 3.8, into_corner, due=True) == pytest.approx(-3 * math.pi / 4)
    assert heading(3.8, 3.8, into_corner, due=False) == pytest.approx(-3 * math.pi / 4)
    # Farther than the buffer from everything, in separate rooms: the force (:46-48).
    assert heading(3.0, 3.0, into_corner, due=False) == pytest.approx(math.pi / 4)
    # Away from the corner already: kept (Dot > 0).
    assert heading(3.8, 3.8, unit((-1.0, -0.2)), due=True) == pytest.approx(math.atan2(-0.2, -1.0))


@pytest.mark.parametrize("name", ["thomas-apf", "messinger-apf", "dapf"])
def test_apf_methods_reset_along_their_own_force(name: str) -> None:
    b = _batch(SQUARE, 1.5, 2.0, 0.0)  # over a metre from every wall
    m = make_method(name)
    assert isinstance(m, ThomasAPF)
    m.setup(b)
    fx, fy = m.force(b, b.px, b.py)
    h = float(m.reset_headings(b, np.array([0]))[0, 0])
    assert h == pytest.approx(math.atan2(float(fy[0, 0]), float(fx[0, 0])))
    want = {
        "thomas-apf": thomas_force((1.5, 2.0), SQUARE_RING),
        "messinger-apf": messinger_force((1.5, 2.0), SQUARE_RING),
    }.get(name)
    if want is not None:
        assert h == pytest.approx(math.atan2(want[1], want[0]))


# -- S2C and S2O ---------------------------------------------------------------------------


def steer_to_effect(
    pos: Vec, heading: float, target: Vec, turn: float, advance: float, last: float
) -> tuple[float, float]:
    """SteerToRedirector.cs:35-100 as written: the physical effect and lastRotationApplied."""
    desired = sub(target, pos)
    cur_dir = (math.cos(heading), math.sin(heading))
    direction = steering_direction(heading, desired)  # :45
    delta_dir = -math.degrees(turn)  # positive clockwise
    if delta_dir * direction < 0:  # :50-59
        rotation_from_gain = abs(delta_dir * 0.8 - 1)
    else:
        rotation_from_gain = abs(delta_dir * 1.49 - 1)
    proposed = direction * rotation_from_gain  # :63
    bearing = unity_angle(cur_dir, desired)
    if bearing <= 45:  # :73-74
        proposed *= math.sin(math.radians(90 * bearing / 45))
    if norm(desired) <= 1.25:  # :85-88
        proposed *= norm(desired) / 1.25
    final = 0.875 * last + 0.125 * proposed  # :93
    g_r = 1 + final / max(0.001, delta_dir)  # :97
    effect = physical_effect(turn, advance, g_r, direction / R, curvature_first=True)  # :60, :97
    return effect, final


def test_s2c_steers_to_the_centre_with_undamped_curvature() -> None:
    # Walking +y at x = 1.5: the centre (2.5, 2.5) is on the right, so turn clockwise.
    extra, gain = _steer("s2c", _batch(SQUARE, 1.5, 1.0, math.pi / 2, advance=0.05))
    assert extra == pytest.approx(-0.05 / R, abs=1e-15)
    assert gain == 1.0
    # Nearly facing it (5 deg off): still the full 1/R, no dampening of curvature (:60).
    h = math.atan2(1.5, 1.0) + math.radians(5)
    extra, _ = _steer("s2c", _batch(SQUARE, 1.5, 1.0, h, advance=0.05))
    assert extra == pytest.approx(-0.05 / R, abs=1e-15)


def test_s2c_rotation_rule_is_the_csharp_one_step_after_step() -> None:
    pos = (2.5, 1.0)  # the centre is 90 deg to the left of heading 0, 1.5 m away
    b = _batch(SQUARE, *pos, 0.0)
    m = S2C()
    m.setup(b)
    last = 0.0
    turns = [math.radians(4.5), -math.radians(4.5), math.radians(4.5), math.radians(0.5)]
    for turn in turns:  # counter-clockwise, clockwise, ..., and one under 15 deg/s
        b.turn_step[:] = turn
        want, last = steer_to_effect(pos, 0.0, (2.5, 2.5), turn, 0.0, last)
        extra, _ = m.steer(b, DT)
        assert float(extra[0, 0]) == pytest.approx(want, abs=1e-15)
        assert float(m.last_rotation[0, 0]) == pytest.approx(last, abs=1e-12)
    # The C#'s max(0.001, deltaDir) clamps a counter-clockwise turn toward the centre to
    # g_r = 1.49 (a smaller physical turn), a clockwise one away from it is 1 + final / 4.5.
    first, _ = steer_to_effect(pos, 0.0, (2.5, 2.5), turns[0], 0.0, 0.0)
    assert first == pytest.approx(turns[0] * (1 / 1.49 - 1))


def s2c_temporary_target(pos: Vec, heading: float) -> Vec:
    """S2CRedirector.cs:26-36: 4 m off at 90 deg toward the centre's side."""
    cur_dir = (math.cos(heading), math.sin(heading))
    side = 1.0 if unity_signed_angle(cur_dir, sub((2.5, 2.5), pos)) >= 0 else -1.0
    v = unity_rotate(cur_dir, side * 90)
    return pos[0] + 4 * v[0], pos[1] + 4 * v[1]


def test_s2c_temporary_target_is_placed_once_and_kept() -> None:
    m = S2C()
    h = -math.pi / 2 + 0.1  # the centre is 174 deg off, on the left
    b = _batch(SQUARE, 2.5, 1.0, h)
    m.setup(b)
    tx, ty = m.pick_target(b)
    want = s2c_temporary_target((2.5, 1.0), h)
    assert want == pytest.approx((2.5 + 4 * math.cos(0.1), 1.0 + 4 * math.sin(0.1)))
    assert (float(tx[0, 0]), float(ty[0, 0])) == pytest.approx(want)
    b.px += 0.3  # still facing away from the centre: the same target (:32-39)
    tx, ty = m.pick_target(b)
    assert (float(tx[0, 0]), float(ty[0, 0])) == pytest.approx(want)
    b.ph[:] = math.pi / 2  # facing the centre: back to it, and the target is dropped
    tx, ty = m.pick_target(b)
    assert (float(tx[0, 0]), float(ty[0, 0])) == (2.5, 2.5)
    b.ph[:] = h  # behind again, now on the right: a new target from here
    tx, ty = m.pick_target(b)
    assert (float(tx[0, 0]), float(ty[0, 0])) == pytest.approx(s2c_temporary_target((2.8, 1.0), h))


def test_s2o_radius_follows_the_room_size() -> None:
    for space, radius in (
        (SQUARE, 1.25),
        (PhysicalSpace.rectangle(40, 40), 7.5),
        (PhysicalSpace.rectangle(40, 20), 5.0),
    ):
        m = S2O()
        m.setup(_batch(space, 2.0, 2.0, 0.0))
        assert m.radius.tolist() == [radius]  # S2ORedirector.cs:19-26


@pytest.mark.parametrize(
    ("pos", "heading"), [((2.5, 0.5), 0.0), ((2.5, 0.5), math.pi), ((2.5, 2.0), 0.3)]
)
def test_s2o_target_is_the_tangent_point_fewer_degrees_off(pos: Vec, heading: float) -> None:
    centre, radius = (2.5, 2.5), 1.25
    to_centre = sub(centre, pos)
    d = norm(to_centre)
    alpha = 60.0 if d < radius else math.degrees(math.acos(radius / d))  # :43-51
    away = unit((-to_centre[0], -to_centre[1]))

    v1, v2 = unity_rotate(away, alpha), unity_rotate(away, -alpha)  # :53-56
    t1 = (centre[0] + radius * v1[0], centre[1] + radius * v1[1])
    t2 = (centre[0] + radius * v2[0], centre[1] + radius * v2[1])
    cur = (math.cos(heading), math.sin(heading))
    a1, a2 = unity_angle(cur, sub(t1, pos)), unity_angle(cur, sub(t2, pos))
    want = t1 if a1 <= a2 else t2  # :60-63
    m = S2O()
    b = _batch(SQUARE, *pos, heading)
    m.setup(b)
    tx, ty = m.pick_target(b)
    assert (float(tx[0, 0]), float(ty[0, 0])) == pytest.approx(want)


# -- ZigZag --------------------------------------------------------------------------------


def zigzag_effect(
    virtual: tuple[float, float, float],
    physical: tuple[float, float, float],
    waypoint: Vec,
    previous: Vec,
    real_target: Vec,
    turn: float,
    advance: float,
) -> tuple[float, float]:
    """ZigZagRedirector.cs:110-186 in the virtual (world) frame: (extra rotation, g_t)."""
    vx, vy, vh = virtual
    px, py, ph = physical
    cur_pos, cur_dir = (vx, vy), (math.cos(vh), math.sin(vh))
    rot = vh - ph  # physical -> world rotation of this instant
    rel = sub(real_target, (px, py))
    real_world = (
        vx + math.cos(rot) * rel[0] - math.sin(rot) * rel[1],
        vy + math.sin(rot) * rel[0] + math.cos(rot) * rel[1],
    )
    angle_to_real = unity_signed_angle(cur_dir, sub(real_world, cur_pos))  # :138
    angle_to_virtual = unity_signed_angle(cur_dir, sub(waypoint, cur_pos))  # :139
    distance_to_real = norm(rel)  # :140
    to_virtual, to_real = sub(waypoint, cur_pos), sub(real_world, cur_pos)
    required = unity_signed_angle(to_real, to_virtual)  # :143
    min_translation = norm(to_virtual) / 1.26  # :145
    sgn = 1.0 if required >= 0 else -1.0
    from_rotation = sgn * min(abs(required), abs(angle_to_virtual * (0.8 - 1)))  # :149
    rest = required - from_rotation
    from_curvature = sgn * min(min_translation * (math.degrees(1) / R), abs(2 * rest))  # :151
    required_translation = norm(sub(real_world, waypoint))  # :154
    g_c = 0.0 if distance_to_real < 0.1 else from_curvature / min_translation
    if distance_to_real < 0.1 or abs(angle_to_real) < math.radians(1):
        g_r = 0.0
    else:
        g_r = from_rotation / abs(angle_to_virtual)
    g_t = 0.0 if distance_to_real < 0.1 else required_translation / distance_to_real
    delta_pos = (cur_dir[0] * advance, cur_dir[1] * advance)
    g_t = math.cos(math.radians(unity_signed_angle(delta_pos, sub(waypoint, real_world)))) * abs(
        g_t
    )
    g_r *= 1.0 if -math.degrees(turn) >= 0 else -1.0  # :164, Sign(deltaDir)
    g_t = min(g_t, 0.26) if g_t > 0 else max(g_t, -0.14)  # :168
    g_r = min(g_r, 0.49) if g_r > 0 else max(g_r, -0.2)  # :169
    if norm(sub(cur_pos, previous)) < 0.1:  # :172
        g_t = 0.0
    gain = 1 + g_t
    extra = physical_effect(
        turn, advance / gain, 1 + g_r, math.radians(g_c), curvature_first=False
    )  # :182-184
    return extra, gain


def test_zigzag_maps_the_waypoint_onto_the_real_target_as_the_csharp() -> None:
    m = ZigZag()
    b = _batch(SQUARE, 1.0, 1.5, 0.4, advance=0.05)
    m.setup(b)
    real = [tuple(m.real[k, 0]) for k in (0, 1)]
    assert real[0] == (2.5, 2.5)
    assert real[1] == pytest.approx((4.09, 4.09))  # (3, 3) off the centre, pulled inside
    b.vx[:], b.vy[:], b.vh[:] = 10.0, -3.0, 1.1
    b.tx[:], b.ty[:] = 14.0, 1.0
    m.goal_x, m.goal_y = b.tx.copy(), b.ty.copy()
    m.prev_x[:], m.prev_y[:] = 8.0, -4.0
    for turn, advance in ((0.0, 0.05), (math.radians(4.5), 0.0), (-math.radians(4.5), 0.0)):
        b.turn_step[:], b.walk_advance[:] = turn, advance
        want = zigzag_effect(
            (10.0, -3.0, 1.1), (1.0, 1.5, 0.4), (14.0, 1.0), (8.0, -4.0), real[1], turn, advance
        )
        extra, gain = m.steer(b, DT)
        assert (float(extra[0, 0]), float(gain[0, 0])) == pytest.approx(want, abs=1e-12)
    # Reaching the waypoint switches to the other real target (:91-95).
    b.tx[:] = 20.0
    b.turn_step[:], b.walk_advance[:] = 0.0, 0.05
    want = zigzag_effect(
        (10.0, -3.0, 1.1), (1.0, 1.5, 0.4), (20.0, 1.0), (14.0, 1.0), real[0], 0.0, 0.05
    )
    extra, gain = m.steer(b, DT)
    assert (float(extra[0, 0]), float(gain[0, 0])) == pytest.approx(want, abs=1e-12)
    assert bool(m.to_first[0, 0])


# -- every method ---------------------------------------------------------------------------


def test_none_applies_no_gains() -> None:
    assert _steer("none", _batch(SQUARE, 1.0, 0.6, 0.0, advance=0.05)) == (0.0, 1.0)
    assert _steer("none", _batch(SQUARE, 1.0, 0.6, 0.0, turn=0.1)) == (0.0, 1.0)


@pytest.mark.parametrize("name", ["thomas-apf", "messinger-apf", "dapf", "s2c", "s2o", "zigzag"])
def test_gains_apply_only_while_turning_or_walking_and_within_the_limits(name: str) -> None:
    rng = np.random.default_rng(5)
    for x, y, h in rng.uniform((0.5, 0.5, -math.pi), (4.5, 4.5, math.pi), (20, 3)):
        for rate in (10.0, 20.0, 90.0):
            turn = math.copysign(math.radians(rate) * DT, math.sin(7 * h))
            extra, _ = _steer(name, _batch(SQUARE, x, y, h, turn=turn))
            if rate < 15:
                assert extra == 0.0
            else:
                g_r = turn / (turn + extra)  # virtual / physical
                assert 0.8 - 1e-12 <= g_r <= 1.49 + 1e-12
        for speed in (0.1, 1.0):
            extra, gain = _steer(name, _batch(SQUARE, x, y, h, advance=speed * DT))
            assert P.gain_t_min <= gain <= P.gain_t_max
            if speed < 0.2:
                assert extra == 0.0
            else:
                assert abs(extra) <= speed * DT / gain / R + 1e-15


@pytest.mark.parametrize("corners", [4, 7, 64])
def test_dapf_rectangle_kernel_is_the_pair_table_search(corners: int) -> None:
    # Random rooms (rings of many corners, duplicate x included) and random points, some
    # outside: the kernel's best pair is the whole table's, wherever one exists.
    rng = np.random.default_rng(corners)
    rooms = [disc(3.0, corners), L_SHAPE, ROOM_WITH_BLOCK]
    b = Batch(rooms, np.random.SeedSequence(corners).spawn(30), P, SimConfig())
    m = DAPF()
    m.setup(b)
    m.corner_x[1, : m.corners[1]] = np.round(m.corner_x[1, : m.corners[1]])  # equal x
    x = rng.uniform(-4.0, 4.0, (200, 3))
    y = rng.uniform(-4.0, 4.0, (200, 3))
    got = kernels.widest_rectangles(m.corner_x, m.corner_y, m.corners, x, y)
    want = apf.widest_rectangles_reference(m.corner_x, m.corner_y, m.corners, x, y)
    np.testing.assert_array_equal(got[0], want[0])
    has = want[0] >= 0
    assert 0.2 < has.mean() < 1.0  # both kinds of rows are tried
    for g, w in zip(got[1:], want[1:], strict=True):
        np.testing.assert_array_equal(g[has], w[has])
    tx, ty, found = m.steering_target(b.px, b.py)  # and the batch's own positions
    assert tx.shape == ty.shape == found.shape == b.px.shape
