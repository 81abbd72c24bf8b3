"""The simulator: the fairness constraint, the trigger rule, gain limits, determinism, and
each method bending the path the way its definition says."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments.configs import Configuration
from experiments.sweep import run_sweep
from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim import METHODS, SimConfig, simulate
from rdw_sim.batch import RESET_TURN, RESET_WAIT, Batch
from rdw_sim.geometry import SlotGeometry
from rdw_sim.methods import SteeringMethod, make_method
from rdw_sim.methods.apf import ThomasAPF
from rdw_sim.methods.forces import reset_to_gradient
from rdw_sim.methods.steer_to import S2C
from tests.spaces import disc, holed, irregular, l_shape

P = ControllerParams()
SQUARE = PhysicalSpace.rectangle(5, 5)
SHORT = SimConfig(distance=40.0)


def _batch(x: float, y: float, h: float, space: PhysicalSpace = SQUARE) -> Batch:
    b = Batch([space], np.random.SeedSequence(0).spawn(1), P, SimConfig())
    b.px[:] = x
    b.py[:] = y
    b.ph[:] = h
    b.step_distance[:] = 0.02
    return b


def test_slot_rule_matches_the_room_rule() -> None:
    rng = np.random.default_rng(2)
    for space in (holed(), irregular(), l_shape(), disc(3.0, 7)):
        geo = SlotGeometry([space], P.buffer)
        minx, miny, maxx, maxy = space.walkable.bounds
        x = rng.uniform(minx, maxx, (20000, 1))
        y = rng.uniform(miny, maxy, (20000, 1))
        h = rng.uniform(-np.pi, np.pi, (20000, 1))
        c = space.clearance(P.buffer)
        want = c.reset_due(x[:, 0], y[:, 0], h[:, 0])
        got = geo.reset_due(x, y, h)[:, 0]
        np.testing.assert_array_equal(got, want)
        assert got[~c.inside(x[:, 0], y[:, 0])].all()  # outside the room is always due


def test_trigger_rule_on_hand_made_poses() -> None:
    geo = SlotGeometry([SQUARE], P.buffer)
    x = np.array([[0.3], [0.3], [2.5], [4.75]])
    y = np.array([[2.5], [2.5], [2.5], [4.75]])
    h = np.array([[np.pi], [0.0], [0.0], [np.pi / 4]])
    assert geo.reset_due(x, y, h)[:, 0].tolist() == [True, False, False, True]


@pytest.mark.parametrize("method", ["none", "s2c", "messinger-apf", "bottleneck"])
def test_a_common_reset_freezes_every_virtual_position(method: str) -> None:
    frozen: dict[int, np.ndarray] = {}
    seen = {"resets": 0}

    def watch(b: Batch) -> None:
        for t in range(b.shape[0]):
            if b.in_reset[t]:
                pos = np.c_[b.vx[t], b.vy[t]]
                if t in frozen:
                    np.testing.assert_array_equal(pos, frozen[t])
                else:
                    frozen[t] = pos.copy()
                    seen["resets"] += 1
                assert ((b.phase[t] == RESET_TURN) | (b.phase[t] == RESET_WAIT)).all()
            else:
                frozen.pop(t, None)

    spaces = [PhysicalSpace.rectangle(2.5, 5), SQUARE, PhysicalSpace.rectangle(8, 8)]
    simulate(spaces, method, np.random.SeedSequence(3).spawn(3), P, SHORT, on_step=watch)
    assert seen["resets"] > 3


@pytest.mark.parametrize("method", METHODS)
def test_gains_stay_inside_the_limits_and_users_inside_their_rooms(method: str) -> None:
    spaces = [PhysicalSpace.rectangle(2.5, 5), irregular()]
    geo_spaces = [s.clearance(P.buffer) for s in spaces]
    worst = {"steer": 0.0, "outside": 0}

    def watch(b: Batch) -> None:
        assert (b.gain >= P.gain_t_min - 1e-12).all() and (b.gain <= P.gain_t_max + 1e-12).all()
        assert (np.abs(b.kappa) <= 1 / P.min_radius + 1e-12).all()
        for j, c in enumerate(geo_spaces):
            worst["outside"] += int((~c.inside(b.px[:, j], b.py[:, j])).sum())

    results = simulate(spaces, method, np.random.SeedSequence(4).spawn(2), P, SHORT, on_step=watch)
    assert worst["outside"] == 0
    for r in results:
        assert r.completed and min(r.virtual_distance) > 40.0
        assert all(P.gain_t_min - 1e-9 <= g <= P.gain_t_max + 1e-9 for g in r.mean_translation_gain)


def test_per_step_steering_is_bounded() -> None:
    # OpenRDW2's limits (Redirector.cs:43-82): a rotation gain of 0.8..1.49 on the user's
    # own turn, or a curvature of at most 1/R over the physical step, never both at once.
    rng = np.random.default_rng(1)
    for name in ("s2c", "s2o", "zigzag", "thomas-apf", "messinger-apf", "dapf"):
        m = make_method(name)
        assert isinstance(m, SteeringMethod)
        b = _batch(1.0, 1.0, 0.3)
        m.setup(b)
        for _ in range(50):
            b.turn_step[:] = rng.uniform(-math.pi / 2, math.pi / 2) * 0.02
            b.walk_advance[:] = rng.uniform(0.0, 0.03)
            steer, gain = m.steer(b, 0.02)
            bound = np.maximum(np.abs(b.turn_step) * (1 - 1 / 1.49), b.walk_advance / gain / 7.5)
            assert (np.abs(steer) <= bound + 1e-12).all(), name
            assert (gain >= P.gain_t_min).all() and (gain <= P.gain_t_max).all()


def test_s2c_steers_toward_the_centre() -> None:
    # Walking +y at x = 1.5: the centre (2.5, 2.5) is on the right, so steer clockwise.
    for x, sign in ((1.5, -1.0), (3.5, 1.0)):
        m = S2C()
        b = _batch(x, 1.0, math.pi / 2)
        b.walk_advance[:] = 0.05
        m.setup(b)
        steer, _ = m.steer(b, 0.05)
        assert steer[0, 0] == pytest.approx(sign * 0.05 / P.min_radius)


@pytest.mark.parametrize("name", ["thomas-apf", "messinger-apf", "dapf"])
def test_apf_pushes_a_user_walking_along_a_wall_away_from_it(name: str) -> None:
    m = make_method(name)
    assert isinstance(m, ThomasAPF)
    b = _batch(1.0, 0.6, 0.0)  # along the bottom wall (y = 0), heading +x
    b.walk_advance[:] = 0.05
    m.setup(b)
    steer, _ = m.steer(b, 0.05)
    assert steer[0, 0] > 0  # turns left, away from y = 0
    heading = m.reset_headings(b, np.array([0]))[0, 0]
    assert math.sin(heading) > 0.3


def test_r2g_faces_away_from_the_nearest_wall() -> None:
    b = _batch(4.6, 2.0, 0.0)  # at the right wall, facing it
    h = reset_to_gradient(b, np.array([0]))[0, 0]
    assert math.cos(h) < -0.7


@pytest.mark.parametrize("method", METHODS)
def test_a_trial_depends_on_its_seed_alone(method: str) -> None:
    # DAPF once told a reset from a step by the shape of the poses, so a batch of one
    # trial (where every reset is all of the batch) walked other paths than in a sweep.
    spaces = (SQUARE, PhysicalSpace.rectangle(3, 3))
    seeds = np.random.SeedSequence(4).spawn(5)
    config = SimConfig(distance=15.0)
    alone = simulate(spaces, method, seeds[:1], P, config)
    together = simulate(spaces, method, seeds, P, config)
    assert alone[0] == together[0]
    assert simulate(spaces, method, seeds[:1], P, config) == alone  # seeds are not used up


def test_same_seed_same_numbers_whatever_the_workers() -> None:
    configs = [Configuration("tiny", "test", (SQUARE, PhysicalSpace.rectangle(3, 3)))]
    methods = ["none", "s2c", "bottleneck"]
    one = run_sweep(
        configs, methods, trials=3, seed=9, workers=1, sim=SimConfig(distance=20), progress=False
    )
    two = run_sweep(
        configs, methods, trials=3, seed=9, workers=2, sim=SimConfig(distance=20), progress=False
    )
    assert [r.trials for r in one] == [r.trials for r in two]
    other = run_sweep(
        configs,
        methods[:1],
        trials=3,
        seed=10,
        workers=1,
        sim=SimConfig(distance=20),
        progress=False,
    )
    assert other[0].trials != one[0].trials


def test_a_bad_spaces_file_names_the_file_and_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "bowtie.json"
    bad.write_text('{"boundary": [[0, 0], [2, 2], [2, 0], [0, 2]]}')
    broken = tmp_path / "broken.json"
    broken.write_text("{nope")
    for path, problem in ((bad, "self-intersecting"), (broken, "not valid JSON")):
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "fairwalk",
                "sim",
                "--spaces",
                str(path),
                "--method",
                "none",
                "--trials",
                "1",
                "--out",
                str(tmp_path / "out"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2
        assert str(path) in proc.stderr and problem in proc.stderr


def test_per_user_speeds_change_who_walks_how_far_in_the_same_time() -> None:
    spaces = [PhysicalSpace.rectangle(8, 8)] * 2
    cfg = SimConfig(distance=30.0, speeds=(1.0, 0.5))
    (r,) = simulate(spaces, "none", np.random.SeedSequence(1).spawn(1), P, cfg)
    fast, slow = r.virtual_distance
    assert slow > 30.0 and fast > 1.6 * slow  # the slow one sets the trial's length
    with pytest.raises(ValueError, match="speeds"):
        simulate(spaces, "none", np.random.SeedSequence(1).spawn(1), P, SimConfig(speeds=(1.0,)))
