from __future__ import annotations

import math

import numpy as np
import pytest

from rdw_core.walker import Body, Walker, random_turn_target, turn_toward


def test_random_turn_targets_follow_the_path_model() -> None:
    rng = np.random.default_rng(0)
    d, turns = [], []
    for _ in range(4000):
        tx, ty = random_turn_target(rng, 1.0, 2.0, 0.5)
        d.append(math.hypot(tx - 1.0, ty - 2.0))
        turns.append(math.remainder(math.atan2(ty - 2.0, tx - 1.0) - 0.5, 2 * math.pi))
    assert min(d) >= 2.0 and max(d) <= 8.0
    assert np.mean(d) == pytest.approx(5.0, abs=0.1)
    assert np.mean(np.abs(turns)) == pytest.approx(math.pi / 2, abs=0.05)


def test_straight_virtual_walk_bends_the_physical_path() -> None:
    body = Body(0, 0, 0, 0, 0, 0)
    for _ in range(100):
        body.walk(0.01, 1 / 7.5, 1.0)
    assert (body.vx, body.vy, body.vh) == pytest.approx((1.0, 0.0, 0.0))
    phi = 1.0 / 7.5
    assert (body.px, body.py) == pytest.approx((7.5 * math.sin(phi), 7.5 * (1 - math.cos(phi))))
    assert body.ph == pytest.approx(phi)


def test_translation_gain_shortens_the_physical_walk() -> None:
    body = Body(0, 0, 0, 0, 0, 0)
    body.walk(1.26, 0.0, 1.26)
    assert body.px == pytest.approx(1.0) and body.vx == pytest.approx(1.26)


def test_walker_turns_first_then_walks_at_speed() -> None:
    body = Body(0, 0, 0, 0, 0, 0)
    walker = Walker()
    dt = 0.02
    steps = 0
    while not walker.step(body, (0.0, 3.0), dt, 0.0, 1.0):
        steps += 1
        assert steps < 1000
    # A quarter turn at 90 deg/s takes 1 s, then 3 m at 1 m/s takes 3 s.
    assert steps * dt == pytest.approx(4.0, abs=0.1)
    assert turn_toward(0.0, math.pi / 2, 0.1) == pytest.approx(0.1)
