"""Sec. 3.2: following a returned plan for time T lands on the point and stays clear."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdw_core import reach, reach_kernel
from rdw_core.boundary import stack_clearances
from rdw_core.params import ControllerParams
from rdw_core.reach import (
    reachable,
    reachable_many,
    reachable_many_reference,
    solve_half_angle,
    solve_half_angle_reference,
)
from rdw_core.skeleton import skeleton_positions
from rdw_core.space import PhysicalSpace
from tests.reference import path_points
from tests.spaces import disc, holed, irregular, l_shape, square

P = ControllerParams()


def _follow(
    origin: tuple[float, float],
    heading: float,
    curv: float,
    gain: float,
    t: float,
    speed: float,
    samples: int = 400,
) -> tuple[np.ndarray, np.ndarray]:
    """Walk at virtual speed ``speed`` (physical ``speed / gain``) for ``t`` seconds."""
    s = np.linspace(0.0, t * speed / gain, samples)
    return path_points(origin[0], origin[1], heading, curv, s)


@pytest.mark.parametrize("space_maker", [square, holed, irregular])
@pytest.mark.parametrize("duration", [1.5, 2.5, 3.5])
def test_following_the_plan_arrives_within_a_centimetre(
    space_maker: object, duration: float
) -> None:
    space = space_maker()  # type: ignore[operator]
    clearance = space.clearance(P.buffer)
    cells = skeleton_positions(space, P)
    rng = np.random.default_rng(3)
    origin = tuple(cells[rng.integers(len(cells))])
    speed = 1.1
    r = reachable(space, origin, duration, speed, P, cells)
    assert r.reachable.any()
    for i in np.flatnonzero(r.reachable):
        assert P.gain_t_min - 1e-12 <= r.gain[i] <= P.gain_t_max + 1e-12
        assert abs(r.curvature[i]) <= 1 / P.min_radius + 1e-12
        px, py = _follow(origin, r.heading[i], r.curvature[i], r.gain[i], duration, speed)
        assert math.hypot(px[-1] - cells[i, 0], py[-1] - cells[i, 1]) < 0.01
        # The whole walk stays in the walkable region with no reset due on the way.
        assert clearance.inside(px, py).all()
        assert (clearance.wall_distance(px, py) >= P.buffer - 1e-9).all()


def test_displacement_limits() -> None:
    space = PhysicalSpace.rectangle(30, 30)
    origin = (15.0, 15.0)
    t, v = 4.0, 1.0
    s_near, s_max = v * t / P.gain_t_max, v * t / P.gain_t_min
    s_min = 2 * P.min_radius * math.sin(s_near / (2 * P.min_radius))
    dist = np.array(
        [s_min * 0.99, s_min * 1.001, (s_min + s_near) / 2, s_near, s_max * 0.9999, s_max * 1.01]
    )
    pts = np.c_[origin[0] + dist, np.full_like(dist, origin[1])]
    r = reachable(space, origin, t, v, P, pts)
    assert r.reachable.tolist() == [False, True, True, True, True, False]
    assert abs(r.curvature[3]) < 1e-6 and r.gain[3] == pytest.approx(P.gain_t_max)
    assert r.gain[4] == pytest.approx(P.gain_t_min, rel=1e-3)
    assert r.curvature[1] != 0.0 and r.gain[1] == pytest.approx(P.gain_t_max)


def test_points_behind_an_obstacle_need_a_clear_path() -> None:
    space = PhysicalSpace(
        [(0, 0), (12, 0), (12, 6), (0, 6)], [[(5, 1.5), (6, 1.5), (6, 4.5), (5, 4.5)]]
    )
    origin = (2.0, 3.0)
    t = 7.0 * P.gain_t_max  # straight displacement 7 m exactly at g_max
    r = reachable(
        space,
        origin,
        t,
        1.0,
        P,
        [(9.0, 3.0), (2.0 + 7 * math.cos(1.2), 3.0 + 7 * math.sin(1.2) * 0.4)],
    )
    assert not r.reachable[0]  # the straight line and both arcs cross the obstacle


def test_no_time_means_nothing_reachable() -> None:
    r = reachable(square(), (2.5, 2.5), 0.0, 1.0, P, [(2.5, 3.0)])
    assert not r.reachable.any()
    r = reachable(square(), (2.5, 2.5), math.inf, 1.0, P, [(2.5, 3.0)])
    assert not r.reachable.any()


def test_exact_radius_solves_the_transcendental_equation() -> None:
    rng = np.random.default_rng(1)
    upper = rng.uniform(0.05, math.pi, 2000)
    x_true = rng.uniform(0.001, 1.0, 2000) * upper
    x = solve_half_angle(np.sin(x_true) / x_true, upper)
    np.testing.assert_allclose(np.sin(x) / x, np.sin(x_true) / x_true, atol=1e-13)


def test_the_compiled_solve_is_the_numpy_solve_bit_for_bit() -> None:
    assert reach_kernel.ITERATIONS == reach.ITERATIONS
    rng = np.random.default_rng(4)
    upper = rng.uniform(0.0, math.pi, (40, 60))
    upper[0] = math.pi
    upper[1] = 1e-12  # below the starting floor of 1e-9
    ratio = np.sin(rng.uniform(0, 1, upper.shape) * upper) / (
        rng.uniform(0, 1, upper.shape) * upper
    )
    ratio[2] = 1.0  # the non-arc filler the reach test passes
    ratio[3] = rng.uniform(-0.5, 1.5, 60)  # outside what sinc reaches
    ratio[4, :5] = [np.nan, np.inf, -np.inf, 0.0, -0.0]
    cases: list[tuple[np.ndarray, np.ndarray | float]] = [
        (ratio, upper), (ratio, 0.7), (ratio[:, :1], upper[:, :1]),
    ]  # fmt: skip
    for r, hi in cases:
        with np.errstate(all="ignore"):
            want = solve_half_angle_reference(r, hi)
        np.testing.assert_array_equal(solve_half_angle(r, hi), want, strict=True)


@pytest.mark.parametrize("stacked", [False, True])
def test_the_compiled_reach_is_the_numpy_reach_bit_for_bit(stacked: bool) -> None:
    rng = np.random.default_rng(9)
    spaces = [square(), holed(), irregular(), l_shape(), disc()]
    seen = np.zeros(2, dtype=bool)
    for space in spaces:
        g, m = len(spaces), 80
        origins = np.c_[rng.uniform(-0.5, 10.5, g), rng.uniform(-0.5, 10.5, g)]
        origins[0] = (2.5, 2.5)
        durations = rng.uniform(0.2, 6.0, g)
        durations[1] = np.inf  # no budget to plan with: nothing reachable
        speeds = rng.uniform(0.5, 1.5, g)
        speeds[2] = 0.0
        # Points all around each origin, at the displacements that matter (arcs and
        # straight walks) and beyond them.
        r = rng.uniform(0, 8, (g, m))
        s_near = np.nan_to_num(speeds * durations / P.gain_t_max, posinf=1.0)
        r[:, 1:40] = s_near[:, None] * rng.uniform(0.9, 1.0, (g, 39))  # arcs
        a = rng.uniform(-math.pi, math.pi, (g, m))
        points = np.stack([origins[:, 0:1] + r * np.cos(a), origins[:, 1:2] + r * np.sin(a)], -1)
        points[:, 0] = origins  # at the origin itself
        clearance = (
            stack_clearances(tuple(s.clearance(P.buffer) for s in spaces))
            if stacked
            else space.clearance(P.buffer)
        )
        args = (clearance, origins, durations, speeds, P, points)
        fast, slow = reachable_many(*args), reachable_many_reference(*args)
        for a_, b_ in zip(
            (fast.reachable, fast.heading, fast.curvature, fast.gain),
            (slow.reachable, slow.heading, slow.curvature, slow.gain),
            strict=True,
        ):
            np.testing.assert_array_equal(a_, b_, strict=True)
        seen |= [fast.reachable.any(), (fast.reachable & (fast.curvature != 0)).any()]
    assert seen.all()  # reachable points, arcs among them


def test_discrete_search_is_the_papers_approximation() -> None:
    space = PhysicalSpace.rectangle(30, 30)
    exact = ControllerParams()
    discrete = ControllerParams(reach_solver="discrete")
    origin, t, v = (15.0, 15.0), 4.0, 1.0
    s_near = v * t / exact.gain_t_max
    pts = [(15.0 + 0.9995 * s_near, 15.0)]
    re = reachable(space, origin, t, v, exact, pts)
    rd = reachable(space, origin, t, v, discrete, pts)
    assert re.reachable[0] and rd.reachable[0]
    radii = 1 / np.abs(exact.curvatures[:-1])
    assert np.isclose(1 / abs(rd.curvature[0]), radii).any()  # one of the r_i
    end_e = _follow(origin, re.heading[0], re.curvature[0], re.gain[0], t, v)
    end_d = _follow(origin, rd.heading[0], rd.curvature[0], rd.gain[0], t, v)
    miss_e = math.hypot(end_e[0][-1] - pts[0][0], end_e[1][-1] - pts[0][1])
    miss_d = math.hypot(end_d[0][-1] - pts[0][0], end_d[1][-1] - pts[0][1])
    assert miss_e < 1e-6 < miss_d
