"""Controller scenarios whose right answer is known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from rdw_core.controller import MultiUserController, Role, UserState
from rdw_core.params import ControllerParams
from rdw_core.reach import reachable
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from rdw_core.timespan import max_walk_time
from server.room.resets import safe_heading
from tests.reference import path_points
from tests.spaces import rectangle_table

P = ControllerParams()


def small_table() -> SkeletonTable:
    return rectangle_table(2.5, 5, "small")


def large_table() -> SkeletonTable:
    return rectangle_table(12, 12, "large")


def tiny_table() -> SkeletonTable:
    return rectangle_table(1.0, 1.0, "tiny")


def _pi(table: SkeletonTable, x: float, y: float, speed: float = 1.0) -> float:
    poses = np.c_[np.full(P.orientations, x), np.full(P.orientations, y), P.headings]
    return float(max_walk_time(table.space, poses, speed, P)[0].max())


def test_bottleneck_in_the_small_room_and_escape_in_the_large_one() -> None:
    small = UserState(
        user_id="s", table=small_table(), x=0.45, y=2.5, heading=math.pi, remaining_distance=40
    )
    large = UserState(
        user_id="l", table=large_table(), x=6.1, y=2.0, heading=0.0, remaining_distance=40
    )
    d_small, d_large = MultiUserController(P).on_common_reset([small, large])
    t_star = _pi(small_table(), 0.45, 2.5)
    assert d_small.role is Role.BOTTLENECK
    assert d_small.walk_time == pytest.approx(t_star)
    assert d_small.translation_gain == P.gain_t_max
    assert d_small.bottleneck_time == d_large.bottleneck_time == pytest.approx(t_star)
    assert d_large.role is Role.ESCAPE
    assert d_large.walk_time == pytest.approx(t_star)
    # The destination is the most escapable cell the large-room user can reach in t*.
    r = reachable(large_table().space, (6.1, 2.0), t_star, 1.0, P, large_table().positions)
    best = np.argmax(np.where(r.reachable, large_table().escapability, -np.inf))
    assert d_large.destination == pytest.approx(tuple(large_table().positions[best]))
    # And the plan takes them there.
    assert d_large.reset_heading is not None
    s = t_star / d_large.translation_gain
    ex, ey = path_points(6.1, 2.0, d_large.reset_heading, d_large.curvature, np.array([s]))
    assert (
        math.hypot(
            ex[0] - large_table().positions[best, 0], ey[0] - large_table().positions[best, 1]
        )
        < 0.01
    )


def test_only_safe_users_go_to_their_safest_reachable_cell() -> None:
    users = [
        UserState(
            user_id="a", table=large_table(), x=3.0, y=3.0, heading=0.0, remaining_distance=3.0
        ),
        UserState(
            user_id="b", table=large_table(), x=9.0, y=6.0, heading=1.0, remaining_distance=2.0
        ),
    ]
    decisions = MultiUserController(P).on_common_reset(users)
    for u, d in zip(users, decisions, strict=True):
        assert d.role is Role.SAFETY
        assert math.isinf(d.bottleneck_time)
        assert d.walk_time == pytest.approx(u.remaining_distance / u.speed)
        r = reachable(large_table().space, (u.x, u.y), d.walk_time, 1.0, P, large_table().positions)
        best = np.argmax(np.where(r.reachable, large_table().safety, -np.inf))
        assert d.destination == pytest.approx(tuple(large_table().positions[best]))


def test_safe_user_with_less_time_than_the_bottleneck_aims_for_safety() -> None:
    small = UserState(
        user_id="s", table=small_table(), x=0.45, y=2.5, heading=math.pi, remaining_distance=40
    )
    near_target = UserState(
        user_id="n", table=large_table(), x=6.0, y=6.0, heading=0.0, remaining_distance=1.5
    )
    _, d = MultiUserController(P).on_common_reset([small, near_target])
    assert d.role is Role.SAFETY and d.walk_time == pytest.approx(1.5)


def test_fallback_to_the_longest_path_when_no_cell_is_reachable() -> None:
    # The tiny room's user bottlenecks within a fraction of a second: nobody can reach a
    # skeleton cell that fast, so the other user walks their own longest path.
    tiny = UserState(
        user_id="t", table=tiny_table(), x=0.5, y=0.5, heading=0.0, remaining_distance=30
    )
    other = UserState(
        user_id="o", table=large_table(), x=6.25, y=6.25, heading=0.0, remaining_distance=30
    )
    d_tiny, d_other = MultiUserController(P).on_common_reset([tiny, other])
    assert d_tiny.role is Role.BOTTLENECK
    assert d_tiny.walk_time < 0.5
    assert d_other.role is Role.LONGEST
    assert d_other.destination is None
    assert d_other.walk_time == pytest.approx(_pi(large_table(), 6.25, 6.25))


def test_decisions_are_deterministic_and_follow_input_order() -> None:
    rng = np.random.default_rng(5)
    users = []
    for i in range(6):
        table = small_table() if i % 2 else large_table()
        x, y = table.positions[rng.integers(len(table))]
        users.append(
            UserState(
                user_id=str(i),
                table=table,
                x=x,
                y=y,
                heading=0.0,
                speed=0.8 + 0.1 * i,
                remaining_distance=float(rng.uniform(1, 20)),
            )
        )
    c = MultiUserController(P)
    first = c.on_common_reset(users)
    assert first == c.on_common_reset(users)
    assert [d.user_id for d in first] == [u.user_id for u in users]
    assert sum(d.role is Role.BOTTLENECK for d in first) <= 1
    assert c.on_common_reset([]) == []


def test_segment_start_takes_the_longest_candidate() -> None:
    u = UserState(
        user_id="a", table=large_table(), x=2.0, y=6.0, heading=0.3, remaining_distance=5.0
    )
    d = MultiUserController(P).on_segment_start(u)
    t, best = max_walk_time(large_table().space, np.array([[2.0, 6.0, 0.3]]), 1.0, P)
    assert d.role is Role.LONGEST and d.reset_heading is None
    assert d.curvature == P.curvatures[best[0]]
    assert d.walk_time == pytest.approx(t[0])


def test_segment_start_skeleton_variant_lands_on_its_destination() -> None:
    params = ControllerParams(segment_policy="skeleton")
    u = UserState(
        user_id="a", table=large_table(), x=2.0, y=6.0, heading=0.3, remaining_distance=4.0
    )
    d = MultiUserController(params).on_segment_start(u)
    assert d.role is Role.SAFETY and d.destination is not None
    assert params.gain_t_min <= d.translation_gain <= params.gain_t_max
    s = d.walk_time * u.speed / d.translation_gain
    ex, ey = path_points(u.x, u.y, u.heading, d.curvature, np.array([s]))
    assert math.hypot(ex[0] - d.destination[0], ey[0] - d.destination[1]) < 0.01


def _random_users(rng: np.random.Generator, tables: list[SkeletonTable], n: int) -> list[UserState]:
    users = []
    for i in range(n):
        t = tables[int(rng.integers(len(tables)))]
        c = t.space.clearance(P.buffer)
        minx, miny, maxx, maxy = t.space.walkable.bounds
        while True:
            x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
            if c.inside(x, y):
                break
        users.append(
            UserState(
                user_id=str(i),
                table=t,
                x=float(x),
                y=float(y),
                heading=float(rng.uniform(0, 2 * math.pi)),
                speed=float(rng.uniform(0.6, 1.4)),
                remaining_distance=float(rng.uniform(0.5, 20)),
            )
        )
    return users


def test_shortlisted_pi_and_cells_match_brute_force() -> None:
    from rdw_core.contact import contact_distance
    from tests.spaces import holed, irregular

    tables = [SkeletonTable.build(s, P) for s in (holed(), irregular())] + [small_table()]
    controller = MultiUserController(P)
    rng = np.random.default_rng(8)
    for _ in range(40):
        users = _random_users(rng, tables, int(rng.integers(1, 7)))
        got = controller._longest_from_positions(users)
        for u, lg in zip(users, got, strict=True):
            lengths = contact_distance(
                u.space.clearance(P.buffer), u.x, u.y, P.headings[:, None], P.curvatures[None, :]
            )
            j, c = divmod(int(np.argmax(lengths)), lengths.shape[1])
            assert lg.time == float(lengths[j, c]) * P.gain_t_max / u.speed
            assert (lg.heading, lg.curvature) == (P.headings[j], P.curvatures[c])
        plans = {
            i: (float(rng.uniform(0.5, 6)), Role.SAFETY if i % 2 else Role.ESCAPE)
            for i in range(len(users))
        }
        cells = controller._best_cells(users, plans)
        for i, u in enumerate(users):
            t, role = plans[i]
            r = reachable(u.space, (u.x, u.y), t, u.speed, P, u.table.positions)
            score = u.table.escapability if role is Role.ESCAPE else u.table.safety
            if not r.reachable.any():
                assert i not in cells
                continue
            best = int(np.argmax(np.where(r.reachable, score, -np.inf)))
            assert cells[i].destination == tuple(u.table.positions[best])
            assert cells[i].reset_heading == r.heading[best]
            assert cells[i].translation_gain == r.gain[best]


@pytest.mark.parametrize(("x", "y"), [(-3.0, 1.5), (4.2, 4.4), (1.5, -0.3), (2.0, 2.0)])
def test_a_user_with_every_path_due_at_once_is_sent_back_in(x: float, y: float) -> None:
    # Outside a 3 x 3 room (or, at (2, 2), standing on the obstacle of an L-shaped one),
    # every walk is zero long: the reset heading leads straight back to clear floor,
    # rather than the first candidate's, whatever way that points.
    room = PhysicalSpace(
        [(0, 0), (3, 0), (3, 3), (0, 3)], [[(1.5, 1.5), (3, 1.5), (3, 3), (1.5, 3)]]
    )
    table = SkeletonTable.build(room, P)
    user = UserState(user_id="a", table=table, x=x, y=y, heading=0.0, remaining_distance=30)
    [decision] = MultiUserController(P).on_common_reset([user])
    assert decision.walk_time == 0.0 and decision.reset_heading is not None
    core = room.walkable.buffer(-P.buffer)
    step = 0.05
    h = decision.reset_heading
    before = core.distance(shapely.Point(x, y))
    after = core.distance(shapely.Point(x + step * math.cos(h), y + step * math.sin(h)))
    assert after < before - 0.9 * step  # straight toward the nearest clear point
    assert safe_heading(table, P.buffer, x, y) == pytest.approx(h)
