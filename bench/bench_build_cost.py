"""How well build_cost predicts SkeletonTable.build's time (a benchmark, not a test).

Each room: the estimate, the seconds it took to compute, the build's seconds, and the
seconds per unit, which is what the service's budget (max_build_cost) is counted in. The
estimate is useful where that column stays put from empty rooms to pillar forests. The
baseline is the estimate before it (the whole floor's area for the cells, no work of a
candidate's own), in the same units.
Run: .venv/bin/python bench/bench_build_cost.py
"""

from __future__ import annotations

import time

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable, build_cost
from rdw_core.space import PhysicalSpace
from tests.spaces import disc, holed, irregular, pillars


def area_cost(space: PhysicalSpace, params: ControllerParams) -> float:
    """The estimate before: every delta^2 of floor a cell, and edge tests alone."""
    clearance = space.clearance(params.buffer)
    cells = max(1.0, space.walkable.area / params.delta**2)
    tests = max(1, len(clearance.edge_a) + len(clearance.reflex))
    return float(cells * params.orientations * len(params.curvatures) * tests)


def main() -> None:
    params = ControllerParams()
    SkeletonTable.build(PhysicalSpace.rectangle(3, 3), params)  # the kernel loaded
    rooms = [
        ("10 m square", PhysicalSpace.rectangle(10, 10)),
        ("30 m square", PhysicalSpace.rectangle(30, 30)),
        ("holed 10 m", holed()),
        ("irregular", irregular()),
        ("disc, 256 edges", disc(5.0, 256)),
        ("25 pillars, 10 m", pillars(5, 10)),
        ("100 pillars, 15 m", pillars(10, 15)),
        ("400 pillars, 20 m", pillars(20, 20)),
    ]
    per_unit, per_area_unit = [], []
    for name, room in rooms:
        t0 = time.perf_counter()
        cost = build_cost(room, params)
        estimate_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        SkeletonTable.build(room, params)
        build_s = time.perf_counter() - t0
        per_unit.append(build_s / cost)
        per_area_unit.append(build_s / area_cost(room, params))
        print(
            f"{name:<18} cost {cost:9.3g} ({1000 * estimate_s:5.1f} ms)  build {build_s:6.2f} s"
            f"  {build_s / cost:.3g} s per unit (before: {per_area_unit[-1]:.3g})"
        )
    for label, rates in (("s per unit", per_unit), ("before", per_area_unit)):
        lo, hi = min(rates), max(rates)
        print(f"{label:<10} from {lo:.3g} to {hi:.3g}: a spread of {hi / lo:.1f}x")


if __name__ == "__main__":
    main()
