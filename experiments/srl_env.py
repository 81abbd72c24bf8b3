"""A Gymnasium vector environment for SRL: users of FairWalk's simulator, stepped together.

Each of the ``num_envs`` sub-environments is one user alone in a copy of the room, walking
the simulator's RandomTurn path with R2G resets. One step is one SRL decision interval
(0.4 s): the observation is what :class:`~rdw_sim.methods.srl.SRL` feeds its policy (the
last 10 states, 30 numbers in [0, 1]), the action is the policy's mean ``(g_t, g_r, g_c)``
in [-1, 1], and the reward is the virtual distance walked in the interval, less
:data:`RESET_PENALTY` metres for each reset it brought: distance walked between resets.
Episodes last ``horizon`` seconds and all end together (truncated); the next step resets
them (Gymnasium's next-step autoreset).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode

from rdw_core.params import ControllerParams, FloatArray
from rdw_core.space import PhysicalSpace
from rdw_sim.batch import SimConfig
from rdw_sim.engine import Simulation
from rdw_sim.methods.srl import ACTION_SIZE, OBSERVATION_SIZE, SRL, SrlPolicy
from rdw_sim.seeding import children

RESET_PENALTY = 2.0  # m: about what a reset's turn in place costs a 1 m/s walker


class _Driven(SRL):
    """SRL whose actions come from outside (the environment's caller)."""

    def __init__(self) -> None:
        super().__init__(policies=[_PLACEHOLDER])
        self.pending = np.zeros((1, 1, ACTION_SIZE))

    def decide(self, observations: FloatArray) -> FloatArray:
        return np.broadcast_to(self.pending, (*observations.shape[:-1], ACTION_SIZE))


_PLACEHOLDER = SrlPolicy(
    "1x1", 1.0, ((np.zeros((OBSERVATION_SIZE, ACTION_SIZE)), np.zeros(ACTION_SIZE)),)
)


class SrlVectorEnv(gymnasium.vector.VectorEnv[FloatArray, FloatArray, FloatArray]):
    """``num_envs`` users in copies of ``room``; ``seed`` seeds every episode's paths."""

    def __init__(
        self,
        room: PhysicalSpace,
        num_envs: int,
        *,
        horizon: float = 120.0,
        params: ControllerParams | None = None,
        dt: float = SimConfig().dt,
    ) -> None:
        self.metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}
        self.room = room
        self.num_envs = num_envs
        self.horizon = horizon
        self.params = params or ControllerParams()
        self.config = SimConfig(dt=dt, distance=np.inf, max_time=horizon + 1.0)
        self.single_observation_space = gymnasium.spaces.Box(
            0.0, 1.0, (OBSERVATION_SIZE,), np.float64
        )
        self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float64)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._episode_seed = np.random.SeedSequence(0)
        self._episodes = 0
        self._sim: Simulation | None = None
        self._method = _Driven()  # replaced by each reset; typed here
        self._ended = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """New episodes; ``options["seeds"]`` (one SeedSequence per sub-environment) gives
        each its own paths, else they come from ``seed`` (or the seed given before)."""
        if seed is not None:
            self._episode_seed = np.random.SeedSequence(seed)
            self._episodes = 0
        if options and "seeds" in options:
            seeds = list(options["seeds"])
        else:
            episode = children(self._episode_seed, self._episodes + 1)[self._episodes]
            seeds = children(episode, self.num_envs)
            self._episodes += 1
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} sub-environments")
        self._method = _Driven()
        self._sim = Simulation([self.room], self._method, seeds, self.params, self.config)
        self._ended = False
        return self._observe(), {}

    def step(
        self, actions: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, dict[str, Any]]:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, ACTION_SIZE):
            raise ValueError(
                f"actions of shape {actions.shape}, not {(self.num_envs, ACTION_SIZE)}"
            )
        no = np.zeros(self.num_envs, dtype=bool)
        if self._sim is None or self._ended:
            obs, _ = self.reset()
            return obs, np.zeros(self.num_envs), no, no.copy(), {}
        sim, b = self._sim, self._sim.batch
        self._method.pending = actions[:, None, :]
        walked, resets = b.virtual[:, 0].copy(), b.triggered[:, 0].copy()
        for _ in range(self._method.every):
            sim.step()
        reward = b.virtual[:, 0] - walked - RESET_PENALTY * (b.triggered[:, 0] - resets)
        self._ended = sim.steps * self.config.dt >= self.horizon - 1e-9
        truncated = np.full(self.num_envs, self._ended)
        return self._observe(), reward, no, truncated, {}

    def _observe(self) -> FloatArray:
        assert self._sim is not None
        obs = self._method.observations(self._sim.batch)[:, 0]
        return np.asarray(np.clip(obs, 0.0, 1.0))
