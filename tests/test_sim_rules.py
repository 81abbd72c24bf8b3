"""Rules every method keeps in the simulator: the 0.05 m buffer, the folded reset turn,
rotation gains within their limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim import METHODS, SimConfig, simulate
from rdw_sim.batch import RESET_TURN, START_MARGIN, Batch, fitting_dt
from rdw_sim.methods.fairwalk import FairWalk
from rdw_sim.walker import TURN, WALK, random_start
from tests.spaces import irregular, star

P = ControllerParams()
TIGHT = ControllerParams(buffer=0.05)  # the buffer of OpenRDW2's shipped scene


@pytest.mark.parametrize("method", METHODS)
def test_no_user_ever_leaves_the_room_at_a_005_m_buffer(method: str) -> None:
    spaces = [PhysicalSpace.rectangle(2.5, 5), irregular()]
    rooms = [s.clearance(0.0) for s in spaces]  # the room itself, no buffer
    dt = fitting_dt(TIGHT.buffer, 1.0, TIGHT.gain_t_min, SimConfig().dt)
    assert dt < SimConfig().dt  # a 0.05 s step would carry a user 0.058 m
    seen = {"outside": 0, "steps": 0}

    def watch(b: Batch) -> None:
        for j, room in enumerate(rooms):
            seen["outside"] += int((~room.inside(b.px[:, j], b.py[:, j])).sum())
        seen["steps"] += 1

    config = SimConfig(distance=30.0, dt=dt)
    results = simulate(spaces, method, np.random.SeedSequence(8).spawn(2), TIGHT, config, watch)
    assert seen["outside"] == 0 and seen["steps"] > 100
    assert all(r.completed and r.common_resets > 0 for r in results)


def test_a_step_through_the_buffer_is_refused() -> None:
    with pytest.raises(ValueError, match=r"reset buffer; use dt <= 0\.038"):
        simulate([PhysicalSpace.rectangle(3, 3)], "none", [np.random.SeedSequence(1)], TIGHT)


@pytest.mark.parametrize("method", ["none", "thomas-apf", "bottleneck", "fairwalk"])
def test_a_user_caught_turning_walks_off_along_the_reset_heading(method: str) -> None:
    # Watch every reset: a user who was turning toward their waypoint when it began
    # leaves it walking (the turn folded in), facing the waypoint virtually and the
    # method's heading physically.
    spaces = [PhysicalSpace.rectangle(3, 3), PhysicalSpace.rectangle(5, 5)]
    before: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    folded = []

    def watch(b: Batch) -> None:
        if before:
            in_reset, phase, heading = before.pop()
            for t in np.flatnonzero(in_reset & ~b.in_reset):  # resets that ended this step
                for j in np.flatnonzero(phase[t] == TURN):
                    assert b.phase[t, j] == WALK
                    bearing = math.atan2(b.ty[t, j] - b.vy[t, j], b.tx[t, j] - b.vx[t, j])
                    assert abs(math.remainder(bearing - b.vh[t, j], 2 * math.pi)) < 1e-9
                    # Not walked yet: facing the heading the reset turned them to.
                    off = math.remainder(b.ph[t, j] - heading[t, j], 2 * math.pi)
                    assert abs(off) < 1e-9
                    folded.append((t, j))
        # saved_phase holds, during a reset, each user's phase when it began.
        before.append((b.in_reset.copy(), b.saved_phase.copy(), b.reset_heading.copy()))

    config = SimConfig(distance=60)
    simulate(spaces, method, np.random.SeedSequence(5).spawn(4), None, config, watch)
    assert folded


def test_fairwalk_turns_users_within_the_rotation_gain_limits() -> None:
    P = ControllerParams()
    gains: set[float] = set()

    class Recorded(FairWalk):
        """The planner's own choices, before the engine's clip could hide one out of range."""

        def turn_start(self, batch: Batch, t: int, j: int) -> float:
            gain = super().turn_start(batch, t, j)
            gains.add(round(gain, 6))
            return gain

    def watch(b: Batch) -> None:
        assert ((b.rot_gain >= P.gain_r_min) & (b.rot_gain <= P.gain_r_max)).all()

    spaces = [PhysicalSpace.rectangle(3, 3), irregular()]
    simulate(
        spaces, Recorded(), np.random.SeedSequence(6).spawn(3), P, SimConfig(distance=40), watch
    )
    planned = gains - {1.0}
    assert planned and min(planned) >= P.gain_r_min and max(planned) <= P.gain_r_max
    # Both ends of the range get used: turning further (0.8) and less far (1.49).
    assert min(planned) < 1.0 < max(planned)


def test_a_corridor_too_narrow_for_the_start_margin_still_starts_clear_of_the_buffer() -> None:
    # 0.9 m wide: the deepest point is 0.45 m from the walls, no more than the start
    # margin (buffer + 0.05 m), so no pose could ever be drawn at that margin.
    corridor = PhysicalSpace.rectangle(0.9, 6)
    clearance = corridor.clearance(P.buffer)
    assert clearance.deepest() == pytest.approx(0.45, abs=1e-3)
    rng = np.random.default_rng(0)
    starts = [random_start(rng, clearance, P.buffer + START_MARGIN) for _ in range(50)]
    x, y = np.array([s[0] for s in starts]), np.array([s[1] for s in starts])
    assert clearance.inside(x, y).all()
    assert (clearance.wall_distance(x, y) > P.buffer).all()
    # A room wide enough keeps the margin it was asked for.
    square = PhysicalSpace.rectangle(3, 3).clearance(P.buffer)
    far = [random_start(rng, square, P.buffer + START_MARGIN) for _ in range(50)]
    near = square.wall_distance(np.array([s[0] for s in far]), np.array([s[1] for s in far]))
    assert (near > P.buffer + START_MARGIN).all()
    for method in ("none", "s2c", "bottleneck"):
        (r,) = simulate([corridor], method, np.random.SeedSequence(2).spawn(1),
                        config=SimConfig(distance=10.0))  # fmt: skip
        assert r.completed and r.common_resets > 0


@pytest.mark.parametrize("method", METHODS)
def test_no_reset_turns_a_user_to_a_heading_that_is_due_at_once(method: str) -> None:
    # R2G's heading in a star's spikes pointed at a wall within the buffer: the next
    # reset began at the first step, for ever (300 resets in 600 s, no metre walked).
    spaces = [star(), PhysicalSpace.rectangle(5, 5)]
    seen = {"resetting": 0}

    def watch(b: Batch) -> None:
        turning = b.phase == RESET_TURN  # in place: the position is where the reset began
        if turning.any():
            due = b.geo.reset_due(b.px, b.py, b.reset_heading)
            assert not (due & turning).any()
            seen["resetting"] += int(turning.sum())

    config = SimConfig(distance=15.0, max_time=300.0)
    (r,) = simulate(spaces, method, np.random.SeedSequence(1).spawn(1), P, config, watch)
    assert seen["resetting"] > 0
    assert r.completed and r.common_resets < 40, r
