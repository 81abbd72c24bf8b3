"""The pure room's per-pose cost: ``Room.handle`` for one player walking in a 5 m room
(a benchmark, not a test). Every pose is inside the room and not due a reset, the path
every pose of a live game takes. Run: .venv/bin/python bench/bench_room.py
"""

from __future__ import annotations

import math
import time

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from server.room.protocol import Pose
from server.room.room import Room

POSES = 20_000
RATE = 90.0


def main() -> None:
    table = SkeletonTable.build(PhysicalSpace.rectangle(5, 5), ControllerParams())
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
                    "physical": {"x": 2.5 + 0.3 * math.sin(i / 50), "y": 2.5, "heading": 0.0},
                    "virtual": {"x": i * 0.01, "y": 0.0, "heading": 0.0},
                }
            )
            for i in range(POSES)
        ]
        t0 = time.perf_counter()
        for i, pose in enumerate(poses):
            room.handle("pl", pose, 1.0 + i / RATE)
        best = min(best, (time.perf_counter() - t0) / POSES)
    print(f"Room.handle: {best * 1e6:.2f} us per pose (best of 3 x {POSES} poses, 5 m room)")


if __name__ == "__main__":
    main()
