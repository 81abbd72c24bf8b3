"""Re-run the first trials of a committed sweep and compare them, row for row.

Trial seeds depend only on (seed, configuration index, trial index), so the first ``k``
trials of a job reproduce the first ``k`` rows of the full sweep's ``trials.csv``::

    python -m experiments.reproduce --trials 2 --methods none bottleneck
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path

from experiments.configs import configurations
from experiments.report import trial_rows
from experiments.sweep import run_sweep

COMMITTED = Path(__file__).parent / "results" / "trials.csv"


def differences(
    committed: Path,
    *,
    trials: int,
    methods: Sequence[str] | None = None,
    names: Sequence[str] | None = None,
    seed: int = 0,
    workers: int = 1,
) -> list[tuple[list[str], list[str]]]:
    """(committed row, new row) for every reproduced trial that differs."""
    with committed.open(newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    want = {(r[0], r[2], int(r[3])): r for r in rows if int(r[3]) < trials}
    configs = configurations("all")
    chosen = [c for c in configs if names is None or c.name in names]
    all_methods = list(dict.fromkeys(r[2] for r in rows))
    picked = [m for m in all_methods if methods is None or m in methods]
    # Keep each configuration's index in the full sweep: it picks the trial seeds.
    results = run_sweep(
        chosen, picked, trials=trials, seed=seed, workers=workers, progress=False,
        indexes=[configs.index(c) for c in chosen],
    )  # fmt: skip
    out = []
    for row in trial_rows(results, chosen):
        old = want.get((row[0], row[2], int(row[3])))
        if old != row:
            out.append((old or [], row))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--methods", nargs="+", default=None)
    p.add_argument("--configs", nargs="+", default=None)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--csv", type=Path, default=COMMITTED)
    args = p.parse_args(argv)
    diff = differences(
        args.csv, trials=args.trials, methods=args.methods, names=args.configs,
        workers=args.workers,
    )  # fmt: skip
    for old, new in diff:
        print("committed:", ",".join(old), "\nnow:      ", ",".join(new))
    print(f"{len(diff)} rows differ")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
