"""DAPF's steering-target search in rooms of many corners (a benchmark, not a test).

The compiled search (``rdw_sim.methods.kernels.widest_rectangles``) against the pair-table
reference it replaced (``apf.widest_rectangles_reference``), on the same points, checked
equal; then one DAPF trial of one user in a disc of 1,000 corners, in simulated seconds
per wall second.
Run: .venv/bin/python bench/bench_dapf.py
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from rdw_core.params import ControllerParams
from rdw_sim import SimConfig, simulate
from rdw_sim.batch import Batch
from rdw_sim.methods import apf, kernels
from tests.spaces import disc


def _best_of(fn: Callable[..., object], args: tuple[object, ...], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    print("rectangle search, 4 points per call; best of 5")
    for corners in (16, 128, 1000):
        room = disc(3.0, corners)
        m = apf.DAPF()
        seeds = np.random.SeedSequence(0).spawn(1)
        m.setup(Batch([room], seeds, ControllerParams(), SimConfig()))
        x = rng.uniform(-2.5, 2.5, (4, 1))
        y = rng.uniform(-2.5, 2.5, (4, 1))
        args = (m.corner_x, m.corner_y, m.corners, x, y)
        got = kernels.widest_rectangles(*args)
        want = apf.widest_rectangles_reference(*args)
        assert np.array_equal(got[0], want[0]), "the kernel's areas are not the reference's"
        fast = _best_of(kernels.widest_rectangles, args, 5)
        slow = _best_of(apf.widest_rectangles_reference, args, 5)
        print(
            f"{corners:5d} corners: kernel {fast * 1e3:9.3f} ms, pair table {slow * 1e3:9.3f} ms"
            f"  ({slow / fast:6.1f}x)"
        )
    room = disc(3.0, 1000)
    config = SimConfig(distance=48.0)
    t0 = time.perf_counter()
    (r,) = simulate([room], "dapf", np.random.SeedSequence(1).spawn(1), config=config)
    wall = time.perf_counter() - t0
    print(
        f"dapf, one user in a disc of 1,000 corners: {r.sim_time:.1f} simulated s"
        f" in {wall:.1f} s ({r.sim_time / wall:.1f} x real time)"
    )


if __name__ == "__main__":
    main()
