"""The comparison methods' compiled steering loops (rdw_sim.methods.kernels) against the numpy
they replace (each method with ``compiled = False``), bit for bit: on random poses step by
step, and over whole trials in rooms of every kind."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim import SimConfig, simulate
from rdw_sim.batch import Batch
from rdw_sim.methods import forces, kernels, make_method
from rdw_sim.methods.base import SteeringMethod
from rdw_sim.walker import WALK
from tests.bits import same_bits
from tests.spaces import disc, holed, irregular, l_shape, square

P = ControllerParams()
COMPILED = ["none", "s2c", "s2o", "zigzag", "thomas-apf", "messinger-apf", "dapf", "srl"]
ROOMS: list[Callable[[], PhysicalSpace]] = [square, l_shape, holed, irregular, disc]


def test_the_constants_are_the_references() -> None:
    assert kernels.WALKING_SPEED == forces.WALKING_SPEED
    assert kernels.ROTATING_RATE == forces.ROTATING_RATE
    assert kernels.WALK == WALK
    assert kernels._TINY == forces._TINY


def _method(name: str, compiled: bool) -> SteeringMethod:
    m = make_method(name)
    assert isinstance(m, SteeringMethod) and hasattr(m, "compiled")
    m.compiled = compiled
    return m


def _random_batch(rng: np.random.Generator, spaces: list[PhysicalSpace]) -> Batch:
    b = Batch(spaces, np.random.SeedSequence(int(rng.integers(1 << 30))).spawn(6), P, SimConfig())
    for name in ("px", "py"):
        lo = min(s.walkable.bounds[0 if name == "px" else 1] for s in spaces)
        hi = max(s.walkable.bounds[2 if name == "px" else 3] for s in spaces)
        setattr(b, name, rng.uniform(lo - 0.5, hi + 0.5, b.shape))
    b.ph = rng.uniform(-7, 7, b.shape)
    b.phase = rng.integers(0, 4, b.shape).astype(np.int8)
    b.live = rng.random(b.shape[0]) < 0.8
    # Own turns of every size (some under OpenRDW's 15 deg/s), walks of every speed.
    b.turn_step = np.where(rng.random(b.shape) < 0.5, rng.uniform(-0.08, 0.08, b.shape), 0.0)
    b.walk_advance = np.where(b.turn_step == 0, rng.uniform(0, 0.06, b.shape), 0.0)
    return b


@pytest.mark.parametrize("name", COMPILED)
def test_each_step_is_the_numpy_step(name: str) -> None:
    rng = np.random.default_rng(2)
    spaces = [square(), l_shape(), holed()]
    for _ in range(10):
        b = _random_batch(rng, spaces)
        fast, slow = _method(name, True), _method(name, False)
        fast.setup(b)
        slow.setup(b)
        for _ in range(30):  # the methods' memories (smoothing, S2C's temporary target) too
            steer_f, gain_f = fast.steer(b, 0.05)
            steer_s, gain_s = slow.steer(b, 0.05)
            same_bits(steer_f, steer_s)
            same_bits(gain_f, gain_s)
            b.due = rng.random(b.shape) < 0.3
            ts = np.flatnonzero(rng.random(b.shape[0]) < 0.5)
            heads_f, heads_s = fast.reset_headings(b, ts), slow.reset_headings(b, ts)
            same_bits(heads_f, heads_s)
            b.ph = b.ph + steer_f + b.turn_step
            b.px = b.px + b.walk_advance * np.cos(b.ph)
            b.py = b.py + b.walk_advance * np.sin(b.ph)
        assert np.count_nonzero(steer_f) > 0 or name == "none"  # none steers nowhere


@pytest.mark.parametrize("name", COMPILED)
@pytest.mark.parametrize("room", ROOMS)
def test_whole_trials_are_the_numpy_trials(name: str, room: Callable[[], PhysicalSpace]) -> None:
    spaces = [room(), PhysicalSpace.rectangle(4, 6)]
    seeds = np.random.SeedSequence(8).spawn(2)
    config = SimConfig(distance=40.0)
    fast = simulate(spaces, _method(name, True), seeds, P, config)
    slow = simulate(spaces, _method(name, False), seeds, P, config)
    assert fast == slow
    assert all(r.common_resets > 0 for r in fast)


def test_a_target_dead_behind_steers_as_unitys_sign_of_zero() -> None:
    # Mathf.Sign(0) = +1: the temporary target of a centre dead behind goes one way only.
    b = Batch([square()], np.random.SeedSequence(0).spawn(1), P, SimConfig())
    b.px[:], b.py[:], b.ph[:] = 2.5, 1.0, -math.pi / 2  # facing away from the centre
    b.phase[:] = WALK
    fast, slow = _method("s2c", True), _method("s2c", False)
    fast.setup(b)
    slow.setup(b)
    tf, ts = fast.pick_target(b), slow.pick_target(b)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(tf, ts, strict=True)
    # 4 m to the right (clockwise), as Sign(0) = +1 turns in Unity: not the centre.
    assert tf[0][0, 0] == pytest.approx(2.5 - 4.0) and tf[1][0, 0] == pytest.approx(1.0)
