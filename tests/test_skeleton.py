from __future__ import annotations

import numpy as np
import pytest

from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable, build_cost
from rdw_core.space import PhysicalSpace
from rdw_core.timespan import max_walk_time
from tests.spaces import holed, pillars, square

P = ControllerParams()


def test_cells_have_clearance_and_sit_on_the_grid() -> None:
    table = SkeletonTable.build(square(), P)
    # 5 m square, 0.4 m buffer: centres 0.75 .. 4.25 in 0.5 m steps, 8 x 8.
    assert len(table) == 64
    np.testing.assert_allclose(np.unique(table.positions[:, 0]), np.arange(0.75, 4.3, 0.5))


def test_no_cell_inside_an_obstacle() -> None:
    space = holed()
    table = SkeletonTable.build(space, P)
    c = space.clearance(P.buffer)
    assert (c.wall_distance(table.positions[:, 0], table.positions[:, 1]) >= P.buffer).all()
    assert c.inside(table.positions[:, 0], table.positions[:, 1]).all()


def test_scores_match_the_definitions() -> None:
    space = square()
    table = SkeletonTable.build(space, P)
    i = 10
    poses = np.c_[np.repeat(table.positions[i : i + 1], P.orientations, axis=0), P.headings]
    t, _ = max_walk_time(space, poses, 1.0, P)
    np.testing.assert_allclose(table.t_max[i], t)
    assert table.escapability[i] == pytest.approx(t.max())
    assert table.safety[i] == pytest.approx(len(t) / np.sum(1 / t))
    assert table.best_heading[i] == pytest.approx(P.headings[np.argmax(t)])
    assert (table.safety <= table.escapability + 1e-12).all()


def test_centre_is_safest_in_a_square() -> None:
    table = SkeletonTable.build(square(), P)
    best = table.positions[np.argmax(table.safety)]
    assert np.abs(best - 2.5).max() <= 0.25 + 1e-9


def test_bytes_round_trip_and_key_check() -> None:
    space = holed()
    table = SkeletonTable.build(space, P)
    again = SkeletonTable.from_bytes(table.to_bytes(), space, P)
    np.testing.assert_array_equal(again.t_max, table.t_max)
    np.testing.assert_array_equal(again.positions, table.positions)
    assert again.key == table.key
    with pytest.raises(RdwError, match="another space or parameters"):
        SkeletonTable.from_bytes(table.to_bytes(), space, ControllerParams(delta=0.25))
    with pytest.raises(RdwError, match="truncated"):
        SkeletonTable.from_bytes(b"FW", space, P)
    with pytest.raises(RdwError, match="wrong length"):
        SkeletonTable.from_bytes(table.to_bytes()[:-2], space, P)


def test_key_depends_on_what_the_table_uses() -> None:
    a = SkeletonTable.build(square(), P).key
    assert a == SkeletonTable.build(square(), P).key
    assert a != SkeletonTable.build(square(), ControllerParams(buffer=0.3)).key
    assert a != SkeletonTable.build(square(6.0), P).key


@pytest.mark.parametrize("room", [square(5), holed(), pillars(5, 10)], ids=lambda r: r.name)
def test_the_build_cost_counts_the_cells_the_table_builds(room: PhysicalSpace) -> None:
    # A dense pillar room leaves little floor a buffer from every post: counted as the
    # whole floor it was estimated 3.2x too costly (refusing what builds in 8 s).
    table = SkeletonTable.build(room, P)
    c = room.clearance(P.buffer)
    per_cell = P.orientations * len(P.curvatures) * (len(c.edge_a) + len(c.reflex) + 9)
    assert build_cost(room, P) / per_cell == pytest.approx(len(table.positions), rel=0.2)
