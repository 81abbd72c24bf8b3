"""The compiled contact kernel against its numpy reference (rdw_core.contact).

The two compute the same formulas; numpy's own arctan2 and hypot differ from the C
library's by an ulp now and then, so lengths are compared to a relative 1e-12, while which
paths are due at once (0) and which never trigger (inf) must agree exactly.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from rdw_core.boundary import stack_clearances
from rdw_core.contact import contact_distance, contact_distance_reference
from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from tests.spaces import disc, holed, irregular, l_shape, square

P = ControllerParams()


def agree(fast: np.ndarray, slow: np.ndarray) -> None:
    assert fast.shape == slow.shape
    np.testing.assert_array_equal(fast == 0.0, slow == 0.0)
    np.testing.assert_array_equal(np.isinf(fast), np.isinf(slow))
    finite = np.isfinite(slow)
    np.testing.assert_allclose(fast[finite], slow[finite], rtol=1e-12, atol=1e-12)


def poses_near_walls(space: PhysicalSpace, n: int, rng: np.random.Generator) -> np.ndarray:
    """Half the poses within a few buffers of an edge (where due-at-start, turn-backs and
    corner circles decide), half anywhere in the bounding box (outside included)."""
    cl = space.clearance(P.buffer)
    edge = rng.integers(len(cl.edge_a), size=n // 2)
    t = rng.uniform(0, 1, n // 2)[:, None]
    off = rng.uniform(-0.5, 3, n // 2)[:, None] * P.buffer
    near = cl.edge_a[edge] + t * cl.edge_d[edge] + off * cl.edge_n[edge]
    x0, y0, x1, y1 = space.walkable.bounds
    anywhere = rng.uniform((x0 - 0.3, y0 - 0.3), (x1 + 0.3, y1 + 0.3), (n - n // 2, 2))
    xy = np.concatenate([near, anywhere])
    return np.asarray(np.c_[xy, rng.uniform(-2 * np.pi, 2 * np.pi, n)])


@pytest.mark.parametrize("make", [square, disc, l_shape, holed, irregular])
def test_every_candidate_path_agrees_with_the_reference(make: Callable[[], PhysicalSpace]) -> None:
    space = make()
    rng = np.random.default_rng(7)
    poses = poses_near_walls(space, 300, rng)
    cl = space.clearance(P.buffer)
    args = (poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], P.curvatures[None, :])
    fast = contact_distance(cl, *args)
    agree(fast, contact_distance_reference(cl, *args))
    # The cases that matter are all there: due at once, clear for a whole circle, and hits.
    assert (fast == 0).any() and np.isfinite(fast).any() and (fast > 0).any()


def test_one_curvature_per_pose_and_scalars_agree() -> None:
    cl = l_shape().clearance(P.buffer)
    rng = np.random.default_rng(3)
    poses = poses_near_walls(l_shape(), 400, rng)
    k = rng.choice(P.curvatures, len(poses))
    agree(
        contact_distance(cl, poses[:, 0], poses[:, 1], poses[:, 2], k),
        contact_distance_reference(cl, poses[:, 0], poses[:, 1], poses[:, 2], k),
    )
    one = contact_distance(cl, 1.0, 1.0, 0.3, 0.1)
    assert one.shape == () and one == pytest.approx(
        float(contact_distance_reference(cl, 1.0, 1.0, 0.3, 0.1)), rel=1e-12
    )


def test_a_stack_of_rooms_agrees_room_by_room() -> None:
    spaces = (square(), holed(), irregular())
    stack = stack_clearances(tuple(s.clearance(P.buffer) for s in spaces))
    rng = np.random.default_rng(11)
    poses = np.stack([poses_near_walls(s, 200, rng) for s in spaces])  # (G, N, 3)
    args = (poses[..., 0:1], poses[..., 1:2], poses[..., 2:3], P.curvatures)
    fast = contact_distance(stack, *args)
    agree(fast, contact_distance_reference(stack, *args))
    for g, s in enumerate(spaces):
        x, y, h = (a[g] for a in args[:3])
        agree(fast[g], contact_distance(s.clearance(P.buffer), x, y, h, P.curvatures))


def test_a_stack_needs_the_room_index_first() -> None:
    stack = stack_clearances((square().clearance(P.buffer), holed().clearance(P.buffer)))
    with pytest.raises(RdwError, match="space index on their first axis"):
        contact_distance(stack, np.ones(3), np.ones(3), np.zeros(3), 0.0)


def test_every_call_uses_the_one_compiled_signature() -> None:
    """Views, scalars, broadcasts and stacks are all passed as one array type, so no call
    in a live service makes numba compile again (compile_now compiles that one)."""
    from rdw_core.contact_kernel import compile_now, contact_lengths

    compile_now()
    cl = holed().clearance(P.buffer)
    view = np.broadcast_to(np.linspace(1, 9, 5)[:, None], (5, 3))  # read-only
    contact_distance(cl, view, view[::-1], view.T.T, P.curvatures[:3])
    contact_distance(cl, 1.0, 2.0, 0.5, np.float32(0.1))
    stack = stack_clearances((square().clearance(P.buffer), cl))
    contact_distance(stack, np.ones((2, 1)), np.ones((2, 4)), 0.0, 0.0)
    assert len(contact_lengths.signatures) == 1


def test_without_a_writable_cache_folder_the_kernel_compiles_in_memory() -> None:
    """numba refuses cache=True when no folder is writable (a read-only install with no
    home); the kernel module still imports and computes, uncached."""
    import subprocess
    import sys

    code = (
        "import numba.core.caching as caching\n"
        "caching.CacheImpl._locator_classes = []  # as if none were writable\n"
        "from rdw_core.contact_kernel import contact_lengths\n"
        "from rdw_core.contact import contact_distance\n"
        "from rdw_core.space import PhysicalSpace\n"
        "assert type(contact_lengths._cache).__name__ == 'NullCache'\n"
        "cl = PhysicalSpace.rectangle(5, 5).clearance(0.2)\n"
        "print(float(contact_distance(cl, 1.0, 2.5, 0.0, 0.0)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    assert float(out) == pytest.approx(3.8)  # to the wall at x = 5, less the 0.2 m buffer


@pytest.mark.parametrize("seed", range(6))
def test_rooms_never_seen_agree_with_the_reference(seed: int) -> None:
    """Random star-shaped rooms (non-convex, reflex corners, short and long edges), some
    with a hole: the kernel has no case the hand-made rooms happened to miss."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(5, 40))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = rng.uniform(1.5, 6.0, n)
    outline = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    holes = []
    if seed % 2:
        c = rng.uniform(-0.3, 0.3, 2)
        holes.append([tuple(c + d) for d in ((0, 0), (0.6, 0), (0.6, 0.5), (0, 0.5))])
    try:
        space = PhysicalSpace(outline, holes)
    except RdwError:  # a hole that does not fit this outline: the outline alone
        space = PhysicalSpace(outline)
    poses = poses_near_walls(space, 200, rng)
    cl = space.clearance(P.buffer)
    args = (poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], P.curvatures[None, :])
    agree(contact_distance(cl, *args), contact_distance_reference(cl, *args))


def test_the_kernel_compiles_in_the_path_models_own_tolerances() -> None:
    # Written in the kernel's file too, since numba's cache is keyed on that file alone.
    from rdw_core import contact_kernel, tolerances

    assert contact_kernel.AT_START == tolerances.AT_START
    assert contact_kernel.TINY_CURVATURE == tolerances.TINY_CURVATURE


@pytest.mark.parametrize("make", [square, l_shape, holed, irregular])
def test_a_single_pose_is_tested_inside_as_an_array_of_them_is(
    make: Callable[[], PhysicalSpace],
) -> None:
    # One position takes the plain-Python inside test; arrays take shapely's.
    space = make()
    cl = space.clearance(P.buffer)
    rng = np.random.default_rng(3)
    poses = poses_near_walls(space, 200, rng)
    corners = np.c_[cl.edge_a, np.zeros(len(cl.edge_a))]  # on the boundary exactly
    for x, y, h in np.concatenate([poses, corners]):
        one = contact_distance(cl, float(x), float(y), float(h), P.curvatures)
        many = contact_distance(cl, np.array([x]), np.array([y]), np.array([h]), P.curvatures)
        np.testing.assert_array_equal(one, many[0] if many.ndim > 1 else many, strict=False)
    outside = contact_distance(cl, -50.0, -50.0, 0.0, P.curvatures)
    assert (outside == 0).all()


def _octagon() -> PhysicalSpace:
    a = np.linspace(0, 2 * np.pi, 8, endpoint=False) + np.pi / 8
    return PhysicalSpace(np.c_[2 + 2.2 * np.cos(a), 2 + 2.2 * np.sin(a)])


def test_in_an_octagons_bands_no_decision_is_due_at_once_or_endless() -> None:
    """Near an obtuse corner the kernel's model missed the rule (a path from one wall's
    band into the next one's; OpenRDW's corner test), and walks of ``inf`` won the argmax:
    the controller and the fallback sent headings due where the player stood."""
    from rdw_core.controller import MultiUserController, UserState
    from rdw_core.skeleton import SkeletonTable
    from server.room.resets import safe_heading

    space = _octagon()
    clearance = space.clearance(P.buffer)
    table = SkeletonTable.build(space, P)
    controller = MultiUserController(P)
    rng = np.random.default_rng(0)
    checked = 0
    while checked < 60:
        x, y = rng.uniform(-0.2, 4.2, size=2)
        near = clearance.wall_distance(np.array([x]), np.array([y]))[0] <= P.buffer
        if not (clearance.inside_one(x, y) and near):
            continue
        checked += 1
        user = UserState(user_id="a", table=table, x=x, y=y, heading=0.0)
        (d,) = controller.on_common_reset([user])
        assert np.isfinite(d.walk_time), (x, y)
        assert d.reset_heading is not None
        if d.walk_time > 0:  # somewhere to walk: the heading sent is not due where they stand
            assert not clearance.reset_due_one(x, y, d.reset_heading), (x, y, d)
        assert not clearance.reset_due_one(x, y, safe_heading(table, P.buffer, x, y)), (x, y)


def test_on_a_corner_the_way_out_is_due_at_once() -> None:
    room = square(4.0)
    clearance = room.clearance(P.buffer)
    headings = np.linspace(-np.pi, np.pi, 72, endpoint=False)
    for x, y in [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]:
        for trace in (contact_distance, contact_distance_reference):
            got = trace(clearance, x, y, headings, np.zeros_like(headings))
            due = clearance.reset_due(np.full(72, x), np.full(72, y), headings)
            np.testing.assert_array_equal(got == 0.0, due)  # the rule's own answer
            assert np.isfinite(got).all()


def test_the_rules_walk_agrees_with_the_kernel_and_leaves_a_clear_circle_endless() -> None:
    from rdw_core.contact import _march

    room = PhysicalSpace.rectangle(6.0, 5.0)
    clearance = room.clearance(P.buffer)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(1.0, 5.0, 40), rng.uniform(1.0, 4.0, 40)
    h, k = rng.uniform(-np.pi, np.pi, 40), rng.choice(P.curvatures, 40)
    exact = contact_distance(clearance, x, y, h, k)
    np.testing.assert_allclose(_march(clearance, x, y, h, k), exact, atol=1e-4)
    big = PhysicalSpace.rectangle(40.0, 40.0).clearance(P.buffer)
    k_max = 1.0 / P.min_radius
    assert np.isinf(contact_distance(big, 20.0, 20.0, 0.0, k_max))  # a 7.5 m circle fits
