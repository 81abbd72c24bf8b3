from __future__ import annotations

import numpy as np
import pytest

from rdw_core.errors import InvalidSpaceError
from rdw_core.space import PhysicalSpace
from tests.spaces import holed, irregular

SQUARE = [(0, 0), (4, 0), (4, 4), (0, 4)]


@pytest.mark.parametrize(
    ("boundary", "obstacles", "message"),
    [
        ([(0, 0), (1, 0)], [], "at least 3"),
        ([(0, 0), (1, 0), (float("nan"), 1)], [], "non-finite"),
        ([(0, 0), (1, 0), (float("inf"), 1)], [], "non-finite"),
        ([(0, 0), (2, 2), (2, 0), (0, 2)], [], "self-intersecting"),
        ([(0, 0), (1, 1), (2, 2)], [], "zero area"),
        (SQUARE, [[(3, 3), (5, 3), (5, 5), (3, 5)]], "obstacle 0 is not inside"),
        ([(0, 0), (150, 0), (150, 5), (0, 5)], [], "150.0 m across"),
        ([(0, 0), (0.5, 0), (0.5, 0.5), (0, 0.5)], [], "nothing walkable"),
        (SQUARE, [[(0, 0), (4, 0), (4, 4), (0, 4)]], "cover the whole space"),
        ("not points", [], "list of \\[x, y\\] points"),
        ([(0, 0, 0), (1, 0, 0), (1, 1, 0)], [], "list of \\[x, y\\] points"),
        ([("0", "0"), ("4", "0"), ("4", "4")], [], "given as numbers"),
        ([(0, 0.5), (4, 0), (4, True)], [], "given as numbers"),
    ],
)
def test_invalid_spaces_say_what_is_wrong(
    boundary: object, obstacles: list[object], message: str
) -> None:
    with pytest.raises(InvalidSpaceError, match=message):
        PhysicalSpace(boundary, obstacles)  # type: ignore[arg-type]


def test_too_many_vertices() -> None:
    a = np.linspace(0, 2 * np.pi, 10_001, endpoint=False)
    with pytest.raises(InvalidSpaceError, match="10001 vertices"):
        PhysicalSpace(np.c_[10 * np.cos(a), 10 * np.sin(a)])


def test_overlapping_obstacles_are_merged() -> None:
    space = PhysicalSpace(
        [(0, 0), (10, 0), (10, 10), (0, 10)],
        [[(2, 2), (5, 2), (5, 5), (2, 5)], [(4, 4), (7, 4), (7, 7), (4, 7)]],
    )
    assert len(space.obstacles) == 1
    assert space.area == pytest.approx(100 - 9 - 9 + 1)


def test_winding_and_closing_point_do_not_matter() -> None:
    a = PhysicalSpace([(0, 0), (4, 0), (4, 3), (0, 3)])
    b = PhysicalSpace([(0, 0), (0, 3), (4, 3), (4, 0), (0, 0)])
    assert a.area == b.area == pytest.approx(12)
    assert a.content_key == b.content_key


def test_round_trip_through_plain_data() -> None:
    for space in (holed(), irregular()):
        again = PhysicalSpace.from_dict(space.to_dict())
        assert again.content_key == space.content_key
        assert again.name == space.name
        assert again.area == pytest.approx(space.area)


def test_obstacles_around_a_courtyard_read_back_with_the_courtyard() -> None:
    # Four bars that merge into one block with a hole: the merged outline alone would
    # fill the 4 x 4 m courtyard in (and a table built from it would fit another room).
    bars = [
        [(3, 3), (9, 3), (9, 4), (3, 4)],
        [(3, 8), (9, 8), (9, 9), (3, 9)],
        [(3, 3), (4, 3), (4, 9), (3, 9)],
        [(8, 3), (9, 3), (9, 9), (8, 9)],
    ]
    space = PhysicalSpace([(0, 0), (12, 0), (12, 12), (0, 12)], bars)
    assert len(space.obstacles) == 1
    assert space.area == pytest.approx(144 - 36 + 16)
    again = PhysicalSpace.from_dict(space.to_dict())
    assert again.content_key == space.content_key
    assert again.area == pytest.approx(space.area)


def test_from_dict_rejects_missing_boundary() -> None:
    with pytest.raises(InvalidSpaceError, match="no 'boundary'"):
        PhysicalSpace.from_dict({"obstacles": []})


def test_smaller_buffer_admits_a_small_room() -> None:
    with pytest.raises(InvalidSpaceError):
        PhysicalSpace.rectangle(0.7, 0.7)
    assert PhysicalSpace([(0, 0), (0.7, 0), (0.7, 0.7), (0, 0.7)], buffer=0.2).area > 0


def test_reset_rule_on_hand_made_poses() -> None:
    c = PhysicalSpace.rectangle(5, 5).clearance(0.4)
    x = np.array([0.3, 0.3, 2.5, 0.3, 4.8])
    y = np.array([2.5, 2.5, 2.5, 0.3, 4.8])
    heading = np.array([np.pi, 0.0, np.pi, -3 * np.pi / 4, np.pi / 4])
    # toward the left wall; away from it; far from walls; into a corner; into a corner
    assert c.reset_due(x, y, heading).tolist() == [True, False, False, True, True]


def test_one_pose_fast_path_matches_the_vectorised_rule() -> None:
    from tests.spaces import holed, irregular

    rng = np.random.default_rng(11)
    for space in (holed(), irregular(), PhysicalSpace.rectangle(3, 3)):
        c = space.clearance(0.4)
        minx, miny, maxx, maxy = space.walkable.bounds
        x = rng.uniform(minx - 0.3, maxx + 0.3, 3000)
        y = rng.uniform(miny - 0.3, maxy + 0.3, 3000)
        h = rng.uniform(-np.pi, np.pi, 3000)
        fast = [
            c.reset_due_one(float(a), float(b), float(t)) for a, b, t in zip(x, y, h, strict=True)
        ]
        assert fast == c.reset_due(x, y, h).tolist()
        assert 0 < sum(fast) < len(fast)
