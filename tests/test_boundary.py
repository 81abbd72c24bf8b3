"""The reset rule: its vectorised, one-pose and stacked forms agree, and with OpenRDW's
rule over every corner (the fast paths checked against a slow reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from rdw_core.boundary import CLEAR_CELLS, COS_VERTEX_RULE, Clearance, ClearanceStack
from rdw_core.space import PhysicalSpace
from tests.spaces import disc, holed, irregular, l_shape

B = 0.4
ROOMS = [
    PhysicalSpace.rectangle(5, 5),
    l_shape(),
    holed(),
    irregular(),
    disc(3.0, 7),
    # Short edges beside a right-angled corner: the corner's own rule is needed there.
    PhysicalSpace([(0, 0), (3, 0), (3, 0.2), (3.3, 0.2), (3.3, 3), (0, 3)]),
    # An obstacle within a buffer of a room corner.
    PhysicalSpace(
        [(0, 0), (4, 0), (4, 4), (0, 4)], [[(0.5, 0.1), (1.5, 0.1), (1.5, 0.3), (0.5, 0.3)]]
    ),
]
ROOMS += [
    # A saw-tooth wall: sharp corners, each within a buffer of its neighbours' edges.
    PhysicalSpace(
        [(x, 2.0 * (i % 2)) for i, x in enumerate(np.linspace(0, 9, 40))] + [(9, 6), (0, 6)]
    ),
    # A slot narrower than the buffer, open at one end.
    PhysicalSpace([(0, 0), (2, 0), (2, 0.1), (0.05, 0.1), (0.05, 0.3), (2, 0.3), (2, 2), (0, 2)]),
]
CLEARANCES = [r.clearance(B) for r in ROOMS]


def openrdw_rule(c: Clearance, x: float, y: float, h: float) -> bool:
    """The rule as OpenRDW states it: every edge, every ring vertex, and outside."""
    hx, hy = math.cos(h), math.sin(h)
    for a, d, n, l2 in zip(c.edge_a, c.edge_d, c.edge_n, c.edge_len2, strict=True):
        px, py = x - a[0], y - a[1]
        u = (px * d[0] + py * d[1]) / l2
        dist = px * n[0] + py * n[1]
        if 0 <= u <= 1 and -1e-9 <= dist <= B and hx * n[0] + hy * n[1] < 0:
            return True
        vx, vy = -px, -py  # every edge start is a vertex
        r = math.hypot(vx, vy)
        if r <= B and (vx * hx + vy * hy) / max(r, 1e-12) > COS_VERTEX_RULE:
            return True
    return not bool(c.inside(x, y))


poses = st.tuples(
    st.integers(0, len(ROOMS) - 1),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(-math.pi, math.pi),
)


def _place(room: int, fx: float, fy: float) -> tuple[float, float]:
    minx, miny, maxx, maxy = ROOMS[room].walkable.bounds
    return minx - 0.3 + fx * (maxx - minx + 0.6), miny - 0.3 + fy * (maxy - miny + 0.6)


@settings(max_examples=400, deadline=None)
@given(st.lists(poses, min_size=1, max_size=20))
def test_every_form_of_the_rule_agrees_with_openrdw(
    batch: list[tuple[int, float, float, float]],
) -> None:
    for room, fx, fy, h in batch:
        c = CLEARANCES[room]
        x, y = _place(room, fx, fy)
        want = openrdw_rule(c, x, y, h)
        assert c.reset_due_one(x, y, h) is want
        assert bool(c.reset_due(np.array([x]), np.array([y]), np.array([h]))[0]) is want


def test_the_stacked_form_agrees_near_every_wall() -> None:
    rng = np.random.Generator(np.random.PCG64(5))
    stack = ClearanceStack(tuple(CLEARANCES))
    pts = [
        np.array([_place(i, *rng.uniform(0, 1, 2)) for _ in range(3000)]) for i in range(len(ROOMS))
    ]
    x = np.stack([p[:, 0] for p in pts], axis=1)  # (3000, rooms): a room per column
    y = np.stack([p[:, 1] for p in pts], axis=1)
    h = rng.uniform(-math.pi, math.pi, x.shape)
    got = stack.reset_due_slots(x, y, h)
    for j, c in enumerate(CLEARANCES):
        want = [
            openrdw_rule(c, float(a), float(b), float(t))
            for a, b, t in zip(x[:, j], y[:, j], h[:, j], strict=True)
        ]
        assert got[:, j].tolist() == want
        assert 0 < sum(want) < len(want)  # the sample meets the rule both ways


def test_the_heading_not_due_is_the_nearest_one_clear_of_the_rule() -> None:
    c = PhysicalSpace.rectangle(4, 4).clearance(B)
    assert c.heading_not_due(2.0, 2.0, 1.0) == 1.0  # in the middle: nothing is due
    # 0.2 m from the left wall facing it: every heading with a part toward the wall is
    # due; the nearest that is not lies a quarter turn away (left first, on a tie).
    h = c.heading_not_due(0.2, 2.0, math.pi)
    assert not c.reset_due(np.array([0.2]), np.array([2.0]), np.array([h]))[0]
    assert abs(math.remainder(h - math.pi, 2 * math.pi)) == pytest.approx(math.pi / 2)
    # In a corner the way out is the diagonal's side: still the nearest free heading.
    h = c.heading_not_due(0.2, 0.2, -3 * math.pi / 4)
    assert not c.reset_due(np.array([0.2]), np.array([0.2]), np.array([h]))[0]
    # Outside the room every heading is due: the way back in.
    assert c.heading_not_due(-1.0, 2.0, math.pi) == pytest.approx(0.0, abs=1e-9)


def test_the_one_point_test_agrees_with_shapely_on_and_off_the_walls() -> None:
    """``inside_one`` (plain Python) against shapely's ``intersects_xy``: random points in
    and around every room (holes included, and a room in two parts), and points on the
    walls, which count as inside: every vertex, and a point on every axis-aligned edge."""
    from shapely.geometry import MultiPolygon, Polygon

    two_parts = Clearance(
        MultiPolygon(
            [Polygon([(0, 0), (2, 0), (2, 2), (0, 2)]), Polygon([(3, 0), (5, 1), (3, 2)])]
        ),
        B,
    )
    rng = np.random.Generator(np.random.PCG64(7))
    for c in [*CLEARANCES, two_parts]:
        minx, miny, maxx, maxy = c.region.bounds
        x = rng.uniform(minx - 0.3, maxx + 0.3, 2000)
        y = rng.uniform(miny - 0.3, maxy + 0.3, 2000)
        # Every vertex, and a point on every axis-aligned edge (exactly on it in floats).
        u = rng.uniform(0, 1, len(c.edge_a))
        on = c.edge_a + u[:, None] * c.edge_d * (np.abs(c.edge_d).min(axis=1) == 0)[:, None]
        x = np.concatenate([x, c.edge_a[:, 0], on[:, 0]])
        y = np.concatenate([y, c.edge_a[:, 1], on[:, 1]])
        want = c.inside(x, y).tolist()
        assert [c.inside_one(float(a), float(b)) for a, b in zip(x, y, strict=True)] == want
        assert 0 < sum(want) < len(want)


def test_the_one_point_test_agrees_with_shapely_within_rounding_of_a_slanted_wall() -> None:
    """Points computed onto slanted walls (``a + t (b - a)``) lie within an ulp of them,
    either side: there the cross product's sign is not to be trusted, and shapely's exact
    predicate decides, so the two still agree (a reviewer found 169 of 1,200 points on a
    star room's walls decided differently before)."""
    from tests.spaces import star

    rng = np.random.Generator(np.random.PCG64(3))
    for space in (star(), disc(3.0, 64), irregular()):
        c = space.clearance(0.2)
        t = rng.uniform(0, 1, (20, len(c.edge_a)))
        x = (c.edge_a[:, 0] + t * c.edge_d[:, 0]).ravel()
        y = (c.edge_a[:, 1] + t * c.edge_d[:, 1]).ravel()
        want = c.inside(x, y).tolist()
        assert [c.inside_one(float(a), float(b)) for a, b in zip(x, y, strict=True)] == want
    star_clearance = star().clearance(0.2)
    assert star_clearance.inside_one(-1.5345794949927087, 1.8354194343225796) is bool(
        star_clearance.inside(-1.5345794949927087, 1.8354194343225796)
    )


def test_a_clear_cell_is_inside_and_farther_than_the_buffer_from_every_wall() -> None:
    """clear_at, the one-pose checks' shortcut, against shapely: every point it calls clear
    (random ones, and the grid's own cell corners, where rounding picks the cell) is inside
    and more than the buffer from the boundary; it calls a good part of the floor clear, so
    the shortcut is taken; and with it the one-pose checks still agree with the vectorised
    ones. Before prepare_one_pose_checks nothing is clear (nothing builds it by the way)."""
    from shapely.geometry import MultiPolygon, Polygon

    from tests.spaces import pillars, star

    two_parts = MultiPolygon(
        [Polygon([(0, 0), (2, 0), (2, 2), (0, 2)]), Polygon([(3, 0), (5, 1), (3, 2)])]
    )
    rooms = [*(c.region for c in CLEARANCES), star().walkable, pillars(3, 6.0).walkable]
    rng = np.random.Generator(np.random.PCG64(13))
    for region in [*rooms, two_parts]:
        for buffer in (0.05, B):
            c = Clearance(region, buffer)
            minx, miny, maxx, maxy = region.bounds
            size = max(maxx - minx, maxy - miny) / CLEAR_CELLS
            corners_x, corners_y = np.meshgrid(np.arange(minx, maxx + size, size),
                                               np.arange(miny, maxy + size, size))  # fmt: skip
            x = np.concatenate([rng.uniform(minx - 0.3, maxx + 0.3, 3000), corners_x.ravel()])
            y = np.concatenate([rng.uniform(miny - 0.3, maxy + 0.3, 3000), corners_y.ravel()])
            h = rng.uniform(-math.pi, math.pi, len(x))
            assert not any(c.clear_at(float(a), float(b)) for a, b in zip(x, y, strict=True))
            c.prepare_one_pose_checks()
            clear = np.array([c.clear_at(float(a), float(b)) for a, b in zip(x, y, strict=True)])
            assert clear[:3000].mean() > 0.05, (region.bounds, buffer)
            points = shapely.points(x[clear], y[clear])
            assert shapely.intersects(region, points).all()
            assert (shapely.distance(region.boundary, points) > buffer).all()
            pairs = list(zip(x.tolist(), y.tolist(), h.tolist(), strict=True))
            assert [c.inside_one(a, b) for a, b, _ in pairs] == c.inside(x, y).tolist()
            assert [c.reset_due_one(a, b, t) for a, b, t in pairs] == c.reset_due(x, y, h).tolist()
    assert not c.clear_at(math.nan, 1.0) and not c.clear_at(math.inf, 1.0)
