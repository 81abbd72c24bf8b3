"""The pure room's per-pose cost: ``Room.handle`` for one player walking in a 5 m room,
and in a room of 44 edges (a 40-point star around a square obstacle) (a benchmark, not a
test). Every pose is inside the room and not due a reset, the path every pose of a live
game takes. Run: .venv/bin/python bench/bench_room.py
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from server.room.protocol import Pose
from server.room.room import Room

POSES = 20_000
RATE = 90.0


def star_room() -> PhysicalSpace:
    n = 40
    ring = [
        (5 + 4.5 * (1 if i % 2 else 0.8) * math.cos(2 * math.pi * i / n),
         5 + 4.5 * (1 if i % 2 else 0.8) * math.sin(2 * math.pi * i / n))
        for i in range(n)
    ]  # fmt: skip
    return PhysicalSpace(ring, [[(4, 4), (6, 4), (6, 6), (4, 6)]])


def main() -> None:
    square = PhysicalSpace.rectangle(5, 5)
    # The square: to and fro across its middle; the star: round the ring between the
    # obstacle and the outer wall.
    walk(square, "5 m room", lambda i: (2.5 + 0.3 * math.sin(i / 50), 2.5))
    walk(
        star_room(),
        "44-edge room",
        lambda i: (5 + 2.7 * math.cos(i / 400), 5 + 2.7 * math.sin(i / 400)),
    )


def walk(space: PhysicalSpace, name: str, at: Callable[[int], tuple[float, float]]) -> None:
    params = ControllerParams()
    table = SkeletonTable.build(space, params)
    # As the service does when it loads a table (server.shell.service._loaded).
    table.space.clearance(params.buffer).prepare_one_pose_checks()
    best = math.inf
    for _ in range(3):
        room = Room("rm_bench", tokens=lambda: "token")
        room.reserve_seat("pl", "bench", "sp", table, 0.0)
        room.connect("pl", "nonce", 0.0)
        poses = [
            Pose.model_validate(
                {
                    "type": "pose",
                    "seq": i + 1,
                    "t": 0.0,
                    "physical": {"x": at(i)[0], "y": at(i)[1], "heading": 0.0},
                    "virtual": {"x": i * 0.01, "y": 0.0, "heading": 0.0},
                }
            )
            for i in range(POSES)
        ]
        t0 = time.perf_counter()
        for i, pose in enumerate(poses):
            room.handle("pl", pose, 1.0 + i / RATE)
        best = min(best, (time.perf_counter() - t0) / POSES)
    print(f"Room.handle: {best * 1e6:.2f} us per pose (best of 3 x {POSES} poses, {name})")


if __name__ == "__main__":
    main()
