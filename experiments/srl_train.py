"""``fairwalk train-srl``: train an SRL policy on the simulator, by an evolution strategy.

Why not PPO from stable-baselines3, as the SRL paper did: here it installs torch with the
whole CUDA stack (several GB) for a 2-core machine without a GPU. CMA-ES (pycma, the
reference implementation) trains this small policy in minutes on numpy alone: every
generation, each candidate's weights drive its own slice of :class:`SrlVectorEnv`'s users,
all candidates walking the same paths (common random numbers), and the candidates are
ranked by mean reward. ``--steps`` counts environment steps (user decisions) in all.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rdw_core import libm
from rdw_core.params import FloatArray
from rdw_core.space import PhysicalSpace
from rdw_sim.methods.srl import ACTION_SIZE, OBSERVATION_SIZE, SrlPolicy, room_width
from rdw_sim.seeding import children

HIDDEN = 16  # one hidden layer of tanh units


def layer_shapes(hidden: int = HIDDEN) -> list[tuple[int, int]]:
    return [(OBSERVATION_SIZE, hidden), (hidden, ACTION_SIZE)]


def unflatten(x: FloatArray, hidden: int = HIDDEN) -> tuple[tuple[FloatArray, FloatArray], ...]:
    """A flat parameter vector as (weight, bias) layers."""
    layers, i = [], 0
    for rows, cols in layer_shapes(hidden):
        w = x[i : i + rows * cols].reshape(rows, cols)
        i += rows * cols
        b = x[i : i + cols]
        i += cols
        layers.append((np.array(w), np.array(b)))
    return tuple(layers)


def parameter_count(hidden: int = HIDDEN) -> int:
    return sum(r * c + c for r, c in layer_shapes(hidden))


def act_many(candidates: FloatArray, obs: FloatArray, hidden: int = HIDDEN) -> FloatArray:
    """Actions ``(P, E, 3)`` of ``P`` candidates ``(P, params)`` on their own ``(P, E, 30)``."""
    h = obs
    i = 0
    for rows, cols in layer_shapes(hidden):
        w = candidates[:, i : i + rows * cols].reshape(-1, rows, cols)
        i += rows * cols
        b = candidates[:, i : i + cols]
        i += cols
        # The C library's tanh, as the policy's own inference uses: numpy's rounds by the
        # CPU (its AVX-512 loop), and a training run would then depend on the machine.
        h = libm.tanh(np.einsum("per,prc->pec", h, w) + b[:, None, :])
    return np.asarray(h)


def parse_room(text: str) -> tuple[str, PhysicalSpace]:
    if room_width(text) is None:
        raise ValueError(f"--room takes WxD in metres, like 5x5; got {text!r}")
    w, _, d = text.partition("x")
    return text, PhysicalSpace.rectangle(float(w), float(d), name=f"{text} m")


def train(
    room_name: str,
    room: PhysicalSpace,
    *,
    seed: int,
    steps: int,
    population: int = 16,
    users: int = 8,
    horizon: float = 120.0,
    sigma: float = 0.5,
    command: str = "",
    progress: bool = True,
) -> SrlPolicy:
    """CMA-ES over the policy's weights; the returned policy is the final mean."""
    import cma

    from experiments.srl_env import SrlVectorEnv

    env = SrlVectorEnv(room, population * users, horizon=horizon)
    per_generation = population * users * round(horizon / 0.4)
    generations = max(1, math.ceil(steps / per_generation))
    es = cma.CMAEvolutionStrategy(
        np.zeros(parameter_count()),
        sigma,
        {"popsize": population, "seed": seed + 1, "CMA_diagonal": True, "verbose": -9},
    )
    curve: list[list[float]] = []
    t0 = time.perf_counter()
    for g in range(generations):
        candidates = np.array(es.ask())
        # The same paths for every candidate: users seeded by generation, not by candidate.
        paths = children(children(seed, g + 1)[g], users)
        obs, _ = env.reset(options={"seeds": paths * population})
        total = np.zeros(population * users)
        truncated = np.zeros(population * users, dtype=bool)
        while not truncated.all():
            actions = act_many(candidates, obs.reshape(population, users, -1))
            obs, reward, _, truncated, _ = env.step(actions.reshape(-1, ACTION_SIZE))
            total += reward
        fitness = total.reshape(population, users).mean(axis=1)
        es.tell(list(candidates), list(-fitness))  # CMA-ES minimises
        curve.append([(g + 1) * per_generation, float(fitness.mean()), float(fitness.max())])
        if progress:
            print(
                f"\rgeneration {g + 1}/{generations}: reward mean {fitness.mean():7.1f}, "
                f"best {fitness.max():7.1f}  ({time.perf_counter() - t0:5.0f} s)",
                end="",
                file=sys.stderr,
                flush=True,
            )
    if progress:
        print(file=sys.stderr)
    training: dict[str, Any] = {
        "command": command,
        "seed": seed,
        "steps": generations * per_generation,
        "optimiser": f"CMA-ES (pycma {cma.__version__}), diagonal, population {population}",
        "users_per_candidate": users,
        "horizon_s": horizon,
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "curve": {"columns": ["steps", "reward_mean", "reward_best"], "rows": curve},
    }
    mean = np.asarray(es.mean, dtype=np.float64)
    return SrlPolicy(room_name, float(room_width(room_name) or 0.0), unflatten(mean), training)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--room", required=True, help="room size class, WxD metres (e.g. 5x5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=200_000, help="environment steps in all")
    p.add_argument("--population", type=int, default=16, help="CMA-ES candidates a generation")
    p.add_argument("--users", type=int, default=8, help="users each candidate steers")
    p.add_argument("--horizon", type=float, default=120.0, help="episode length, seconds")
    p.add_argument("--out", type=Path, required=True, help="where the policy file goes")


def run(args: argparse.Namespace) -> int:
    try:
        import cma  # noqa: F401
        import gymnasium  # noqa: F401
    except ImportError as exc:
        print(
            f"fairwalk train-srl: {exc.name} is missing; install the training extra: "
            "pip install -e '.[train]'",
            file=sys.stderr,
        )
        return 2
    try:
        name, room = parse_room(args.room)
    except ValueError as exc:
        print(f"fairwalk train-srl: {exc}", file=sys.stderr)
        return 2
    command = "fairwalk train-srl " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    policy = train(
        name,
        room,
        seed=args.seed,
        steps=args.steps,
        population=args.population,
        users=args.users,
        horizon=args.horizon,
        command=command,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    policy.save(args.out)
    rows = policy.training["curve"]["rows"]
    print(f"wrote {args.out}: final generation reward mean {rows[-1][1]:.1f} m per user")
    return 0
