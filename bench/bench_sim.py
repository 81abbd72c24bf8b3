"""Simulator throughput per method, and the step-size check (a benchmark, not a test).

One batch per method: 3 users in 5 m squares (experiment A-3), 100 trials in lockstep,
until every user has walked 100 virtual metres, at the default step (SimConfig().dt).
Then the mean common resets at dt = 0.02 s (OpenRDW's 50 Hz) and at the default, for
every method, on 40 trials of 200 m: the default step is only fine if they agree.
Run: .venv/bin/python bench/bench_sim.py
"""

from __future__ import annotations

import time

import numpy as np

from rdw_core.space import PhysicalSpace
from rdw_sim import METHODS, SimConfig, simulate

TRIALS = 100
USERS = 3


def main() -> None:
    spaces = [PhysicalSpace.rectangle(5, 5)] * USERS
    seeds = np.random.SeedSequence(0).spawn(TRIALS)
    config = SimConfig(distance=100.0)
    print(f"dt = {config.dt} s, {USERS} users in 5 m squares, {TRIALS} trials of 100 m")
    for method in METHODS:
        t0 = time.perf_counter()
        results = simulate(spaces, method, seeds, config=config)
        wall = time.perf_counter() - t0
        user_steps = sum(r.sim_time for r in results) / config.dt * USERS
        rate = user_steps / wall
        print(f"{method:<14} {rate:12,.0f} user-steps/s  ({wall:5.1f} s for {TRIALS} trials)")
    # One trial of one user, as openrdw_py runs it (800-1,200 user-steps/s at dt 1/60):
    # the rate counted in steps of 1/60 s of simulated time, to compare like with like.
    print("one trial, one user in a 5 m square, 400 m; simulated seconds per wall second")
    for method in METHODS:
        t0 = time.perf_counter()
        (r,) = simulate([spaces[0]], method, seeds[:1], config=SimConfig(distance=400.0))
        wall = time.perf_counter() - t0
        per_60 = r.sim_time * 60 / wall
        print(
            f"{method:<14} {r.sim_time / wall:8,.0f} x real time = {per_60:9,.0f} user-steps/s"
            f" at dt 1/60 ({per_60 / 1000:5.1f} x openrdw_py's ~1,000)"
        )
    print("step-size check: mean common resets over 40 trials of 200 m")
    check = np.random.SeedSequence(5).spawn(40)
    for method in METHODS:
        fine, default = (
            np.mean(
                [
                    r.common_resets
                    for r in simulate(
                        spaces, method, check, config=SimConfig(dt=dt, distance=200.0)
                    )
                ]
            )
            for dt in (0.02, SimConfig().dt)
        )
        print(
            f"{method:<14} dt 0.02: {fine:7.2f}   dt {SimConfig().dt}: {default:7.2f}"
            f"   difference {100 * (default - fine) / fine:+5.1f} %"
        )


if __name__ == "__main__":
    main()
