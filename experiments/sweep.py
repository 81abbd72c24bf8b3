"""Run configurations x methods x trials over worker processes, deterministically.

Each (configuration, method) pair is one job: all its trials run in lockstep in one
process. Trial seeds come from ``SeedSequence(seed).spawn`` per configuration and trial,
shared by every method (common random numbers: every method sees the same paths and
start poses), so the numbers do not depend on the number of workers, nor on where they run:
the jobs go to a local process pool, or to a Dask distributed cluster (``scheduler``).
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.configs import Configuration
from experiments.errors import SchedulerError
from rdw_core.params import ControllerParams
from rdw_sim import SimConfig, TrialResult, simulate
from rdw_sim.seeding import children


@dataclass(frozen=True)
class JobResult:
    configuration: str
    method: str
    trials: list[TrialResult]
    wall_time: float


PLANNING = ("bottleneck", "fairwalk")


def trial_seeds(seed: int, config_index: int, trials: int) -> list[np.random.SeedSequence]:
    per_config = children(seed, config_index + 1)[config_index]
    return children(per_config, trials)


def _job(
    args: tuple[Configuration, int, str, int, int, SimConfig, ControllerParams],
) -> JobResult:
    config, index, method, seed, trials, sim, params = args
    t0 = time.perf_counter()
    results = simulate(config.spaces, method, trial_seeds(seed, index, trials), params, sim)
    return JobResult(config.name, method, results, time.perf_counter() - t0)


def run_sweep(
    configs: Sequence[Configuration],
    methods: Sequence[str],
    *,
    trials: int,
    seed: int,
    workers: int,
    sim: SimConfig | None = None,
    params: ControllerParams | None = None,
    progress: bool = True,
    indexes: Sequence[int] | None = None,
    scheduler: str | None = None,
    scheduler_timeout: float = 5.0,
) -> list[JobResult]:
    """Every (configuration, method) job. Trial seeds depend on a configuration's index;
    ``indexes`` gives each configuration's index in the sweep whose seeds are wanted
    (default: its position in ``configs``). With ``scheduler`` (``tcp://HOST:PORT``) the
    jobs run on that Dask cluster's workers instead of ``workers`` local processes, after
    waiting at most ``scheduler_timeout`` seconds for it to answer."""
    sim = sim or SimConfig()
    params = params or ControllerParams()
    where = list(indexes) if indexes is not None else list(range(len(configs)))
    jobs = [
        (c, i, m, seed, trials, sim, params)
        for c, i in zip(configs, where, strict=True)
        for m in methods
    ]
    # Longest first (more users; the planning methods call the controller at every reset)
    # so the last worker is not left alone.
    order = sorted(
        range(len(jobs)),
        key=lambda k: -(jobs[k][0].users * (4 if jobs[k][2] in PLANNING else 1)),
    )
    results: dict[int, JobResult] = {}
    t0 = time.perf_counter()
    if scheduler is not None:
        for done, (k, res) in enumerate(_on_dask(scheduler, jobs, order, scheduler_timeout), 1):
            results[k] = res
            _progress(progress, done, len(jobs), t0)
    elif workers <= 1:
        for done, k in enumerate(order, 1):
            results[k] = _job(jobs[k])
            _progress(progress, done, len(jobs), t0)
    else:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            it = pool.imap_unordered(_indexed, [(k, jobs[k]) for k in order])
            for done, (k, res) in enumerate(it, 1):
                results[k] = res
                _progress(progress, done, len(jobs), t0)
    if progress:
        print(file=sys.stderr)
    return [results[k] for k in range(len(jobs))]


def _on_dask(
    address: str, jobs: list[Any], order: list[int], timeout: float
) -> Iterator[tuple[int, JobResult]]:
    """Run ``jobs`` on the Dask cluster at ``address``, longest first (by priority); yield
    (index, result) as each finishes. Workers need this project installed."""
    from distributed import Client, as_completed

    try:
        client = Client(address, timeout=f"{timeout}s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    with client:
        try:
            client.wait_for_workers(1, timeout=30)
        except TimeoutError:
            raise SchedulerError(f"the Dask scheduler at {address} has no workers") from None
        futures = {
            client.submit(_job, jobs[k], pure=False, priority=len(order) - rank): k
            for rank, k in enumerate(order)
        }
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            yield futures[future], future.result()


def _indexed(item: tuple[int, Any]) -> tuple[int, JobResult]:
    return item[0], _job(item[1])


def _progress(on: bool, done: int, total: int, t0: float) -> None:
    if not on:
        return
    width = 30
    filled = int(width * done / total)
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done)
    print(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} jobs  "
        f"{elapsed:6.0f} s elapsed, ~{eta:5.0f} s left",
        end="",
        file=sys.stderr,
        flush=True,
    )
