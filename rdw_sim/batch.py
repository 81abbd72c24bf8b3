"""The state of ``T`` trials x ``n`` users, and what methods read from it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim.errors import InvalidSetupError
from rdw_sim.geometry import SlotGeometry
from rdw_sim.seeding import children, np_random
from rdw_sim.walker import TURN, WAYPOINT_REACHED, random_start, random_turn_target

# The fairness constraint's phases, after the walker's own TURN and WALK.
RESET_TURN, RESET_WAIT = 2, 3
# A start pose keeps this much more than the buffer from every wall.
START_MARGIN = 0.05


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    # 20 steps a second: mean common resets at dt = 0.02 (OpenRDW's rate) and 0.05 agree
    # within 1.5 % for every method (bench/bench_sim.py prints the comparison).
    dt: float = 0.05
    distance: float = 400.0  # virtual metres every user must exceed
    speed: float = 1.0
    speeds: tuple[float, ...] | None = None  # per-user virtual speeds; default: all ``speed``
    turn_rate: float = math.pi / 2
    max_time: float = 7200.0  # simulated seconds before a trial is cut off

    def __post_init__(self) -> None:
        for name in ("dt", "speed", "turn_rate", "distance", "max_time"):
            value = getattr(self, name)
            # distance and max_time may be infinite: an episode that never ends by itself
            # (the SRL environment's).
            finite = name not in ("distance", "max_time")
            if not (isinstance(value, int | float) and value > 0) or (
                finite and not math.isfinite(value)
            ):
                kind = "a finite number" if finite else "a number"
                raise InvalidSetupError(f"{name}={value!r} must be {kind} above 0")
        if self.speeds is not None and not all(
            isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in self.speeds
        ):
            raise InvalidSetupError(f"speeds={self.speeds!r} must all be finite and above 0")


# The longest step, as a share of the reset buffer, that a simulation takes.
STEP_SHARE = 0.9


def fitting_dt(buffer: float, max_speed: float, gain_t_min: float, preferred: float) -> float:
    """``preferred``, or the largest step (to the millisecond) whose walk stays under 90 %
    of the reset buffer: a user must not cross the buffer, and the wall, in one step."""
    if buffer <= 0:
        return preferred  # no buffer to keep: the trigger fires once a user is outside
    limit = STEP_SHARE * buffer * gain_t_min / max_speed
    return preferred if preferred <= limit else max(1e-3, math.floor(limit * 1000) / 1000)


class Batch:
    """State of ``T`` trials x ``n`` users; every array is ``(T, n)`` unless said.

    Each trial's seed spawns one stream per user for its start pose and path, so a
    trial's numbers depend on its seed alone, not on the batch nor on the method.
    """

    def __init__(
        self,
        spaces: Sequence[PhysicalSpace],
        seeds: Sequence[np.random.SeedSequence],
        params: ControllerParams,
        config: SimConfig,
    ) -> None:
        self.params = params
        self.config = config
        self.geo = SlotGeometry(spaces, params.buffer)
        t, n = len(seeds), len(spaces)
        self.shape = (t, n)
        if config.speeds is not None and len(config.speeds) != n:
            raise InvalidSetupError(f"speeds has {len(config.speeds)} entries for {n} users")
        self.speed = (
            np.array(config.speeds, dtype=float) if config.speeds else np.full(n, config.speed)
        )
        top = float(self.speed.max())
        step = top * config.dt / params.gain_t_min
        if params.buffer > 0 and step > STEP_SHARE * params.buffer:
            fits = fitting_dt(params.buffer, top, params.gain_t_min, config.dt)
            raise InvalidSetupError(
                f"a step of {step:.3f} m (dt {config.dt} s) is more than {STEP_SHARE:.0%} of "
                f"the {params.buffer} m reset buffer; use dt <= {fits}"
            )
        self.rngs = [[np_random(s) for s in children(seq, n)] for seq in seeds]
        self.px = np.zeros(self.shape)
        self.py = np.zeros(self.shape)
        self.ph = np.zeros(self.shape)
        margin = params.buffer + START_MARGIN
        for i in range(t):
            for j in range(n):
                self.px[i, j], self.py[i, j], self.ph[i, j] = random_start(
                    self.rngs[i][j], self.geo.clearances[j], margin
                )
        self.vx = np.zeros(self.shape)
        self.vy = np.zeros(self.shape)
        self.vh = self.ph.copy()
        self.tx = np.zeros(self.shape)
        self.ty = np.zeros(self.shape)
        for i in range(t):
            for j in range(n):
                self.new_target(i, j)
        self.phase = np.full(self.shape, TURN, dtype=np.int8)
        self.saved_phase = self.phase.copy()
        self.kappa = np.zeros(self.shape)  # held curvature and gain of planning methods
        self.gain = np.ones(self.shape)
        self.rot_gain = np.ones(self.shape)  # rotation gain of each user's own turn
        self.next_kappa = np.zeros(self.shape)  # what they hold after the open reset
        self.next_gain = np.ones(self.shape)
        self.reset_heading = np.zeros(self.shape)
        self.step_distance = np.zeros(self.shape)  # physical metres of the last step
        self.turn_step = np.zeros(self.shape)  # the users' own rotation on the last step
        self.walk_advance = np.zeros(self.shape)  # their virtual metres on the last step
        self.due = np.zeros(self.shape, dtype=bool)  # who was due at the latest reset start
        self.virtual = np.zeros(self.shape)
        self.physical = np.zeros(self.shape)
        self.gain_weighted = np.zeros(self.shape)
        self.injected = np.zeros(self.shape)
        self.triggered = np.zeros(self.shape, dtype=np.int64)
        self.common = np.zeros(t, dtype=np.int64)  # (T,)
        self.in_reset = np.zeros(t, dtype=bool)  # (T,)
        self.live = np.ones(t, dtype=bool)  # (T,)
        self.end_time = np.full(t, np.nan)  # (T,)

    def new_target(self, i: int, j: int) -> None:
        self.tx[i, j], self.ty[i, j] = random_turn_target(
            self.rngs[i][j], float(self.vx[i, j]), float(self.vy[i, j]), float(self.vh[i, j])
        )

    def remaining(self, i: int, j: int) -> float:
        """Virtual metres from user ``j`` of trial ``i`` to where their waypoint counts."""
        return (
            math.hypot(self.tx[i, j] - self.vx[i, j], self.ty[i, j] - self.vy[i, j])
            - WAYPOINT_REACHED
        )
