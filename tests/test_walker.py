"""The path model shared by the simulator and the bot headsets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clients.sim_client.bot import Bot
from rdw_core.space import PhysicalSpace
from rdw_sim.seeding import children, np_random
from rdw_sim.walker import Walker, move_on_arc, random_start, random_turn_target, turn_toward


def test_random_turn_targets_follow_the_path_model() -> None:
    rng = np_random(0)
    d, turns = [], []
    for _ in range(4000):
        tx, ty = random_turn_target(rng, 1.0, 2.0, 0.5)
        d.append(math.hypot(tx - 1.0, ty - 2.0))
        turns.append(math.remainder(math.atan2(ty - 2.0, tx - 1.0) - 0.5, 2 * math.pi))
    assert min(d) >= 2.0 and max(d) <= 8.0
    assert np.mean(d) == pytest.approx(5.0, abs=0.1)
    assert np.mean(np.abs(turns)) == pytest.approx(math.pi / 2, abs=0.05)


def test_an_arc_bends_the_physical_path() -> None:
    x, y, h = np.zeros(1), np.zeros(1), np.zeros(1)
    for _ in range(100):
        x, y, h = move_on_arc(x, y, h, np.full(1, 0.01), np.full(1, 1 / 7.5))
    phi = 1.0 / 7.5
    assert (x[0], y[0]) == pytest.approx((7.5 * math.sin(phi), 7.5 * (1 - math.cos(phi))))
    assert h[0] == pytest.approx(phi)


def test_walker_turns_first_then_walks_at_speed_and_the_gain_shortens_the_walk() -> None:
    walker = Walker((0.0, 0.0, 0.0))
    dt = 0.02
    steps = 0
    while not walker.step((0.0, 3.0), dt, 0.0, 1.26):
        steps += 1
        assert steps < 1000
    # A quarter turn at 90 deg/s takes 1 s, then 3 m at 1 m/s takes 3 s.
    assert steps * dt == pytest.approx(4.0, abs=0.1)
    assert walker.virtual[1] == pytest.approx(3.0, abs=0.06)
    assert walker.physical[1] == pytest.approx(walker.virtual[1] / 1.26, abs=1e-9)
    heading, left = turn_toward(np.zeros(1), np.full(1, math.pi / 2), 0.1)
    assert heading[0] == pytest.approx(0.1) and left[0] == pytest.approx(math.pi / 2 - 0.1)


def test_starts_keep_their_margin_and_seeds_are_not_used_up() -> None:
    space = PhysicalSpace([(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)])
    clearance = space.clearance(0.4)
    rng = np_random(3)
    for _ in range(200):
        x, y, _ = random_start(rng, clearance, 0.45)
        assert clearance.wall_distance(np.array([x]), np.array([y]))[0] > 0.45
    seq = np.random.SeedSequence(7)
    first = [c.generate_state(1)[0] for c in children(seq, 3)]
    assert first == [c.generate_state(1)[0] for c in children(seq, 3)]
    assert first == [c.generate_state(1)[0] for c in np.random.SeedSequence(7).spawn(3)]


def test_the_walker_steps_as_the_array_model_does() -> None:
    """The bots' float Walker against plan_step / move_on_arc / move_virtual / finish_step
    on arrays of one user, over turns, walks, drifts and arrivals with changing gains."""
    from rdw_sim.walker import TURN, finish_step, move_virtual, plan_step

    rng = np.random.default_rng(4)
    walker = Walker((1.0, 2.0, 0.3), speed=1.1, turn_rate=2.0)
    p = np.array([[1.0], [2.0], [0.3]])
    v = np.array([[0.0], [0.0], [0.3]])
    phase = np.full(1, TURN, dtype=np.int8)
    target = (3.0, 4.0)
    reached_count = 0
    for i in range(3000):
        dt = float(rng.uniform(0.005, 0.06))
        k, g_t, g_r = float(rng.choice([0.0, 0.13, -0.1])), float(rng.uniform(0.86, 1.26)), 1.2
        if i % 400 == 399:
            walker.face_virtually(float(v[2, 0]) + 0.5)  # a folded reset turns it virtually
            v[2] += 0.5
        w = plan_step(
            phase, v[0], v[1], v[2], np.array([target[0]]), np.array([target[1]]),
            np.ones(1, dtype=bool), 1.1, 2.0, dt,
        )  # fmt: skip
        px, py, h2 = move_on_arc(p[0], p[1], p[2], w.adv / g_t, np.array([k]))
        p = np.stack([px, py, h2 + w.rot / g_r])
        v = np.stack(move_virtual(v[0], v[1], v[2], w))
        finish_step(phase, w)
        reached = walker.step(target, dt, k, g_t, g_r)
        assert reached == bool(w.reached[0]) and walker.phase == phase[0]
        np.testing.assert_allclose(walker.physical, p[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(walker.virtual, v[:, 0], rtol=0, atol=1e-9)
        if reached:
            reached_count += 1
            target = random_turn_target(rng, *walker.virtual)
    assert reached_count >= 10  # walked, arrived and turned again many times
    left = walker.turn_physically(walker.ph + 1.0, 0.25)
    assert left == pytest.approx(0.75)


@pytest.mark.parametrize(
    "bad", [{"translation": 0.0}, {"rotation": 0.0}, {"translation": -1.0}, {"curvature": math.nan}]
)
def test_a_bot_counts_gains_it_cannot_walk_under_and_keeps_its_own(bad: dict[str, float]) -> None:
    bot = Bot("http://127.0.0.1:9", "rm_x", "sp_x")
    good = {"type": "gains", "segment": 1, "curvature": 0.1, "translation": 1.2, "rotation": 0.9}
    bot.handle(good)
    bot.handle({**good, "segment": 2, **bad})
    assert bot.stats.errors["bad_gains"] == 1
    assert (bot.curvature, bot.translation, bot.rotation) == (0.1, 1.2, 0.9)
