"""SRL: the policy's interface as the authors run it, its files, and the committed policies."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest

from experiments.srl_env import RESET_PENALTY, SrlVectorEnv
from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim import SimConfig, simulate
from rdw_sim.batch import Batch
from rdw_sim.methods.srl import (
    SRL,
    PolicyFileError,
    SrlPolicy,
    committed_policies,
    map_actions,
    nearest_policy,
)

P = ControllerParams()
SQUARE = PhysicalSpace.rectangle(5, 5)


def _policy(room: str = "5x5", inputs: int = 30, outputs: int = 3) -> SrlPolicy:
    rng = np.random.default_rng(0)
    layers = (
        (rng.normal(size=(inputs, 8)), rng.normal(size=8)),
        (rng.normal(size=(8, outputs)), rng.normal(size=outputs)),
    )
    width = sum(float(s) for s in room.split("x")) / 2
    return SrlPolicy(room, width, layers, {"seed": 3})


def test_the_environment_has_the_authors_shapes_and_ranges() -> None:
    env = SrlVectorEnv(SQUARE, 6, horizon=4.0)
    assert env.single_observation_space.shape == (30,)  # 10 states of (x, y, heading)
    assert env.single_action_space.shape == (3,)  # g_t, g_r, g_c
    box = env.single_action_space
    assert isinstance(box, gymnasium.spaces.Box)
    assert float(box.low.min()) == -1.0 and float(box.high.max()) == 1.0
    obs, _ = env.reset(seed=1)
    assert obs.shape == (6, 30) and env.observation_space.contains(obs)
    # At the start the history is ten copies of the start state, as after a reset.
    states = obs.reshape(6, 10, 3)
    assert np.allclose(states, states[:, :1])
    steps, total = 0, np.zeros(6)
    truncated = np.zeros(6, dtype=bool)
    while not truncated.any():
        obs, reward, terminated, truncated, _ = env.step(np.ones((6, 3)))
        assert env.observation_space.contains(obs) and not terminated.any()
        total += reward
        steps += 1
    assert steps == 10 and truncated.all()  # 4 s of 0.4 s decisions, all end together
    # Walking at most 1 m/s, less a penalty per reset.
    assert (total <= 4.0 + 1e-9).all() and (total > -RESET_PENALTY * 10).all()
    # The next step starts new episodes (Gymnasium's next-step autoreset).
    obs, reward, _, truncated, _ = env.step(np.zeros((6, 3)))
    assert not truncated.any() and (reward == 0).all()
    with pytest.raises(ValueError, match="actions of shape"):
        env.step(np.zeros((5, 3)))


def test_the_same_seeds_give_the_same_episode() -> None:
    def episode() -> np.ndarray:
        env = SrlVectorEnv(SQUARE, 3, horizon=8.0)
        env.reset(seed=7)
        rewards = [env.step(np.full((3, 3), 0.5))[1] for _ in range(20)]
        return np.array(rewards)

    assert np.array_equal(episode(), episode())


def test_actions_map_linearly_onto_the_gain_ranges() -> None:
    lo = map_actions(np.array([-1.0, -1.0, -1.0]), P)
    hi = map_actions(np.array([1.0, 1.0, 1.0]), P)
    mid = map_actions(np.zeros(3), P)
    assert np.allclose(lo, [P.gain_t_min, P.gain_r_min, -1 / P.min_radius])
    assert np.allclose(hi, [P.gain_t_max, P.gain_r_max, 1 / P.min_radius])
    assert np.allclose(mid, (lo + hi) / 2)
    assert np.allclose(map_actions(np.array([5.0, -5.0, 0.0]), P)[:2], [hi[0], lo[1]])


def test_a_policy_file_round_trips(tmp_path: Path) -> None:
    policy = _policy()
    path = tmp_path / "p.json"
    policy.save(path)
    back = SrlPolicy.load(path, room="5x5")
    obs = np.random.default_rng(1).uniform(0, 1, (4, 30))
    assert np.array_equal(back.act(obs), policy.act(obs))
    assert back.training == {"seed": 3} and back.width == 5.0


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (lambda d: d.update(format="other"), "not a policy file"),
        (lambda d: d["layers"][0].update(weight=[[0.0] * 8] * 29), "do not take 30 inputs"),
        (lambda d: d["layers"].pop(), "8 outputs, not 3"),
        (lambda d: d["layers"][1].update(bias=[0.0, 1.0]), "do not take 8 inputs"),
        (lambda d: d.update(room="big"), "not of the form WxD"),
        (lambda d: d.update(width=7.0), "not the mean side"),
        (lambda d: d["layers"][0]["bias"].__setitem__(0, math.inf), "must be finite"),
    ],
)
def test_a_wrong_policy_file_is_refused_with_its_problem(
    tmp_path: Path, change: object, problem: str
) -> None:
    data = json.loads(json.dumps(_policy().to_dict()))
    change(data)  # type: ignore[operator]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data).replace("Infinity", "1e999"))
    with pytest.raises(PolicyFileError, match=problem) as err:
        SrlPolicy.load(path)
    assert str(path) in str(err.value)


def test_a_policy_for_another_room_class_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    _policy("2.5x5").save(path)
    with pytest.raises(PolicyFileError, match=r"a policy for room 2\.5x5, not for 5x5"):
        SrlPolicy.load(path, room="5x5")
    (tmp_path / "junk.json").write_text("{")
    with pytest.raises(PolicyFileError, match="not valid JSON"):
        SrlPolicy.load(tmp_path / "junk.json")


def test_committed_policies_load_and_each_room_gets_the_nearest() -> None:
    policies = committed_policies()
    assert len(policies) >= 2
    for p in policies:
        curve = p.training["curve"]["rows"]
        assert p.training["command"].startswith("fairwalk train-srl") and len(curve) > 1
    widths = [p.width for p in policies]
    assert nearest_policy(policies, 4.9).width == min(widths, key=lambda w: abs(w - 4.9))


def test_srl_runs_in_the_simulator_within_the_gain_limits() -> None:
    srl = SRL()
    spaces = [SQUARE, PhysicalSpace.rectangle(2.5, 5)]
    seen = {"steps": 0}

    def watch(b: Batch) -> None:
        g = srl.gains
        assert ((g[..., 0] >= P.gain_t_min) & (g[..., 0] <= P.gain_t_max)).all()
        assert ((g[..., 1] >= P.gain_r_min) & (g[..., 1] <= P.gain_r_max)).all()
        assert (np.abs(g[..., 2]) <= 1 / P.min_radius + 1e-12).all()
        for j, s in enumerate(spaces):
            assert s.clearance(0.0).inside(b.px[:, j], b.py[:, j]).all()
        seen["steps"] += 1

    results = simulate(
        spaces, srl, np.random.SeedSequence(2).spawn(3), P, SimConfig(distance=30), watch
    )
    assert all(r.completed for r in results) and seen["steps"] > 100
    assert len({tuple(g) for g in srl.gains.reshape(-1, 3).round(6)}) > 1  # it steers


def test_srl_beats_no_redirection_for_one_user() -> None:
    # A policy that does not beat `none` alone in a room is a bug, not a result.
    seeds = np.random.SeedSequence(11).spawn(6)
    config = SimConfig(distance=150)

    def resets(method: str) -> float:
        return float(
            np.mean([r.common_resets for r in simulate([SQUARE], method, seeds, P, config)])
        )

    assert resets("srl") < 0.9 * resets("none")
