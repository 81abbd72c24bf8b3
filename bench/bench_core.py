"""Benchmark of rdw_core's hot paths (a benchmark, not a test).

Prints skeleton-table build times, max_walk_time throughput and on_common_reset latency.
Run: .venv/bin/python bench/bench_core.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from rdw_core import ControllerParams, MultiUserController, PhysicalSpace, SkeletonTable, UserState
from rdw_core.contact import contact_distance, contact_distance_reference
from rdw_core.timespan import max_walk_time
from rdw_sim.methods.fairwalk import turn_rotation_gain

P = ControllerParams()
SQUARE = PhysicalSpace.rectangle(5, 5, name="5 m square")
OBSTACLE_ROOM = PhysicalSpace(
    [(0, 0), (10, 0), (10, 10), (0, 10)],
    [
        [(2, 2), (3, 2), (3, 3), (2, 3)],
        [(7, 2), (8, 2), (8, 3), (7, 3)],
        [(2, 7), (3, 7), (3, 8), (2, 8)],
        [(6.5, 6.5), (7.5, 6.5), (7.5, 7.5), (6.5, 7.5)],
    ],
    name="10 m room, four obstacles",
)


def timed(fn: object, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()  # type: ignore[operator]
        out.append(time.perf_counter() - t)
    return out


def bench_tables() -> None:
    for space in (SQUARE, OBSTACLE_ROOM):
        SkeletonTable.build(space, P)  # warm caches of the space itself
        runs = timed(lambda s=space: SkeletonTable.build(s, P), 7)
        n = len(SkeletonTable.build(space, P))
        print(
            f"SkeletonTable.build  {space.name:<28} {n:4d} cells x {P.orientations} headings:"
            f" median {statistics.median(runs) * 1e3:7.1f} ms  (min {min(runs) * 1e3:.1f})"
        )


def bench_max_walk_time() -> None:
    rng = np.random.default_rng(0)
    table = SkeletonTable.build(OBSTACLE_ROOM, P)
    cells = table.positions[rng.integers(len(table), size=20_000)]
    poses = np.c_[
        cells + rng.uniform(-0.2, 0.2, cells.shape), rng.uniform(0, 2 * np.pi, len(cells))
    ]
    for space, name in ((OBSTACLE_ROOM, OBSTACLE_ROOM.name), (SQUARE, SQUARE.name)):
        p = (
            poses
            if space is OBSTACLE_ROOM
            else np.c_[rng.uniform(0.5, 4.5, (20_000, 2)), poses[:, 2]]
        )
        runs = timed(lambda s=space, q=p: max_walk_time(s, q, 1.0, P), 3)
        rate = len(p) / statistics.median(runs)
        print(
            f"max_walk_time        {name:<28} {rate:12,.0f} poses/s ({2 * P.k + 1} candidates each)"
        )


def bench_contact_kernel() -> None:
    """The compiled contact kernel against its numpy reference, on the same poses."""
    rng = np.random.default_rng(3)
    for space in (OBSTACLE_ROOM, SQUARE):
        cl = space.clearance(P.buffer)
        x0, y0, x1, y1 = space.walkable.bounds
        xy = rng.uniform((x0, y0), (x1, y1), (2_000, 2))
        args = (xy[:, 0:1], xy[:, 1:2], rng.uniform(0, 2 * np.pi, (2_000, 1)), P.curvatures)
        contact_distance(cl, *args)  # compiled (or loaded) before timing
        fast = statistics.median(timed(lambda c=cl, a=args: contact_distance(c, *a), 7))
        slow = statistics.median(timed(lambda c=cl, a=args: contact_distance_reference(c, *a), 7))
        paths = 2_000 * len(P.curvatures)
        print(
            f"contact_distance     {space.name:<28} {paths / fast:12,.0f} paths/s compiled,"
            f" {paths / slow:10,.0f} numpy: {slow / fast:4.1f}x"
        )


def bench_decisions() -> None:
    rng = np.random.default_rng(1)
    tables = {
        "5 m squares": [SkeletonTable.build(SQUARE, P)],
        "mixed (square + obstacle room)": [
            SkeletonTable.build(SQUARE, P),
            SkeletonTable.build(OBSTACLE_ROOM, P),
        ],
        "obstacle rooms": [SkeletonTable.build(OBSTACLE_ROOM, P)],
    }
    controller = MultiUserController(P)
    for label, pool in tables.items():
        for n in (2, 6, 16):
            lat = []
            for _ in range(300):
                users = []
                for i in range(n):
                    t = pool[i % len(pool)]
                    x, y = t.positions[rng.integers(len(t))]
                    users.append(
                        UserState(
                            user_id=str(i),
                            table=t,
                            x=float(x),
                            y=float(y),
                            heading=float(rng.uniform(0, 2 * np.pi)),
                            remaining_distance=float(rng.uniform(1, 8)),
                        )
                    )
                t0 = time.perf_counter()
                controller.on_common_reset(users)
                lat.append(time.perf_counter() - t0)
            p50, p99 = np.percentile(lat[20:], [50, 99]) * 1e3
            print(
                f"on_common_reset      {label:<32} {n:2d} users:"
                f" p50 {p50:6.2f} ms  p99 {p99:6.2f} ms"
            )


def bench_turns() -> None:
    """FairWalk's rotation gain for a turn (its one decision beyond the paper's)."""
    rng = np.random.default_rng(2)
    for space in (SQUARE, OBSTACLE_ROOM):
        table = SkeletonTable.build(space, P)
        clearance = space.clearance(P.buffer)
        lat = []
        for _ in range(300):
            x, y = table.positions[rng.integers(len(table))]
            h, turn = rng.uniform(-np.pi, np.pi, 2)
            t0 = time.perf_counter()
            turn_rotation_gain(clearance, float(x), float(y), float(h), float(turn), P)
            lat.append(time.perf_counter() - t0)
        p50, p99 = np.percentile(lat[20:], [50, 99]) * 1e3
        print(
            f"turn_rotation_gain   {space.name:<32}         : p50 {p50:6.2f} ms  p99 {p99:6.2f} ms"
        )


if __name__ == "__main__":
    bench_tables()
    bench_contact_kernel()
    bench_max_walk_time()
    bench_decisions()
    bench_turns()
