"""Sec. 3.1 kernels against hand-computed cases and a slow sampled reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from rdw_core.contact import contact_distance, contact_distance_reference
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from rdw_core.timespan import candidate_walk_times, max_walk_time
from tests.reference import reference_contact
from tests.spaces import disc, holed, irregular, l_shape, square

P = ControllerParams()
B = P.buffer


def test_straight_contact_in_a_square() -> None:
    c = square().clearance(B)
    got = contact_distance(
        c, [2.5, 2.5, 1.0, 1.0], [2.5, 2.5, 1.0, 1.0], [0, np.pi / 2, np.pi, np.pi / 4], 0.0
    )
    np.testing.assert_allclose(got, [2.1, 2.1, 0.6, math.sqrt(2) * 3.6], atol=1e-12)


def test_arc_contact_in_a_square() -> None:
    # Circle of radius 7.5 m to the left of (2.5, 2.5) facing +x meets x = 4.6.
    c = square().clearance(B)
    want = 7.5 * math.asin(2.1 / 7.5)
    assert contact_distance(c, 2.5, 2.5, 0.0, 1 / 7.5) == pytest.approx(want, abs=1e-12)
    assert contact_distance(c, 2.5, 2.5, 0.0, -1 / 7.5) == pytest.approx(want, abs=1e-12)


def test_contact_in_a_disc_from_its_centre() -> None:
    space = disc(3.0, vertices=2048)
    c = space.clearance(B)
    inner = 3.0 * math.cos(math.pi / 2048) - B  # inscribed radius of the polygon, less buffer
    assert contact_distance(c, 0.0, 0.0, 1.0, 0.0) == pytest.approx(inner, abs=1e-3)
    rho = 7.5
    want = rho * math.acos(1 - inner**2 / (2 * rho**2))
    assert contact_distance(c, 0.0, 0.0, 1.0, 1 / rho) == pytest.approx(want, abs=1e-3)


def test_full_circle_that_stays_clear_is_infinite() -> None:
    big = PhysicalSpace.rectangle(40, 40)
    c = big.clearance(B)
    assert math.isinf(float(contact_distance(c, 20.0, 20.0, 0.0, 1 / 7.5)))
    assert math.isfinite(float(contact_distance(c, 20.0, 20.0, 0.0, 0.0)))


def test_inside_the_band_only_heading_toward_the_wall_is_due() -> None:
    c = square().clearance(B)
    assert contact_distance(c, 2.5, 0.2, -np.pi / 2, 0.0) == 0.0  # toward the wall
    assert contact_distance(c, 2.5, 0.2, np.pi / 2, 0.0) == pytest.approx(4.6 - 0.2)
    # Parallel to the wall, bending into it: due at once.
    assert contact_distance(c, 2.5, 0.2, 0.0, -1 / 7.5) == pytest.approx(0.0, abs=1e-9)
    # Three degrees away from the wall, bending back: due where the heading turns parallel.
    a = math.radians(3)
    assert contact_distance(c, 2.5, 0.2, a, -1 / 7.5) == pytest.approx(7.5 * a, abs=1e-9)


@pytest.mark.parametrize("trace", [contact_distance, contact_distance_reference])
def test_a_pose_on_the_edge_of_the_buffer_heading_in_is_due_at_once(trace: object) -> None:
    # The grid cell (0.25, 2.75) of a 4 m square at a 0.25 m buffer lies on the buffer's
    # edge to rounding; heading into the band it meets the edge at once, not a whole
    # circle (2 pi R) or an infinity later.
    P = ControllerParams(buffer=0.25)
    clearance = PhysicalSpace.rectangle(4, 4).clearance(P.buffer)
    assert callable(trace)
    lengths = trace(clearance, 0.25, 2.75, 2 * math.pi / 3, P.curvatures)
    assert np.all(lengths < 1e-6), lengths
    # Heading away from that wall the walk is the room's width less the buffers.
    away = trace(clearance, 0.25, 2.75, 0.0, 0.0)
    assert float(away) == pytest.approx(3.5)
    table = SkeletonTable.build(PhysicalSpace.rectangle(4, 4), P)
    assert np.isfinite(table.t_max).all() and np.isfinite(table.escapability).all()
    assert float(table.t_max.max()) <= 2 * math.hypot(4, 4)


def test_outside_the_room_is_zero() -> None:
    c = holed().clearance(B)
    assert contact_distance(c, 2.5, 2.5, 0.0, 0.0) == 0.0  # inside an obstacle
    assert contact_distance(c, -1.0, 5.0, 0.0, 0.0) == 0.0


def _random_poses(space: PhysicalSpace, n: int, rng: np.random.Generator) -> np.ndarray:
    region = space.walkable.buffer(-B - 1e-6)
    minx, miny, maxx, maxy = region.bounds
    out: list[tuple[float, float, float]] = []
    while len(out) < n:
        x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        if region.contains(shapely.Point(x, y)):
            out.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(out)


@pytest.mark.parametrize(
    "make", [square, l_shape, holed, irregular], ids=["convex", "non-convex", "holed", "irregular"]
)
def test_against_sampled_reference(make: object) -> None:
    space = make()  # type: ignore[operator]
    rng = np.random.default_rng(20240613)
    poses = _random_poses(space, 55, rng)
    curv = rng.choice(P.curvatures, size=len(poses))
    got = contact_distance(space.clearance(B), poses[:, 0], poses[:, 1], poses[:, 2], curv)
    for (x, y, h), k, g in zip(poses, curv, got, strict=True):
        want = reference_contact(space, B, x, y, h, k)
        if math.isinf(want):
            assert math.isinf(g)
        else:
            assert g == pytest.approx(want, abs=0.02), (x, y, h, k)


def test_max_walk_time_against_reference_for_every_candidate() -> None:
    space = irregular()
    rng = np.random.default_rng(7)
    poses = _random_poses(space, 4, rng)
    times = candidate_walk_times(space, poses, 1.0, P)
    best_t, best = max_walk_time(space, poses, 1.0, P)
    assert times.shape == (4, 2 * P.k + 1)
    np.testing.assert_array_equal(best_t, times[np.arange(4), best])
    for i, (x, y, h) in enumerate(poses):
        for j, k in enumerate(P.curvatures):
            want = reference_contact(space, B, x, y, h, k, step=0.01) * P.gain_t_max
            assert times[i, j] == pytest.approx(want, abs=0.03)


def test_walk_time_scales_with_speed_and_gain() -> None:
    space = square()
    pose = np.array([[2.5, 2.5, 0.0]])
    t1, _ = max_walk_time(space, pose, 1.0, P)
    t2, _ = max_walk_time(space, pose, 2.0, P)
    assert t1[0] == pytest.approx(2 * t2[0])
    straight = candidate_walk_times(space, pose, 1.0, P)[0, -1]
    assert straight == pytest.approx(2.1 * 1.26)


def test_bad_poses_and_speeds_are_refused() -> None:
    with pytest.raises(ValueError, match="shape"):
        max_walk_time(square(), np.zeros((3, 2)), 1.0, P)
    with pytest.raises(ValueError, match="speed"):
        max_walk_time(square(), np.zeros((1, 3)) + 2, 0.0, P)
