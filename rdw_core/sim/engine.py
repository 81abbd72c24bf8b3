"""The lockstep simulator: every trial of one (rooms, method) pair at once.

Per trial: ``n`` users, each in their own room, share an open virtual plane. Each user
follows OpenRDW's RandomTurn path (turn in place at ``pi/2`` rad/s until facing the
waypoint within 1 degree, then walk at 1 m/s, waypoint reached within 0.05 m). When any
user is due a reset, every user of that trial freezes in the virtual world, turns
physically to the heading its method chooses, and all resume together when the last one
is done (the locomotion fairness constraint). A trial ends when every user has walked
more than ``distance`` virtual metres.

Seeding: ``seeds`` are :class:`numpy.random.SeedSequence` objects, one per trial; each
spawns one stream per user for its start pose and path, so a trial's numbers depend on its
seed alone, not on which other trials share the batch, nor on the method.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rdw_core.params import ControllerParams
from rdw_core.sim.geometry import SlotGeometry
from rdw_core.sim.methods import Method, make_method
from rdw_core.space import PhysicalSpace
from rdw_core.walker import FACING_TOLERANCE, WAYPOINT_REACHED, random_turn_target

TURN, WALK, RESET_TURN, RESET_WAIT = 0, 1, 2, 3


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


@dataclass(frozen=True)
class TrialResult:
    """Metrics of one trial. Per-user arrays are ``(n,)``."""

    common_resets: int
    resets_triggered: tuple[int, ...]
    virtual_distance: tuple[float, ...]
    physical_distance: tuple[float, ...]
    mean_translation_gain: tuple[float, ...]
    injected_rotation: tuple[float, ...]  # radians, curvature and rotation together
    sim_time: float
    completed: bool

    @property
    def distance_between_resets(self) -> float:
        """Mean virtual distance per user between common resets."""
        return float(np.mean(self.virtual_distance)) / max(1, self.common_resets)


class Batch:
    """State of ``T`` trials x ``n`` users, and what methods read from it."""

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
            raise ValueError(f"speeds has {len(config.speeds)} entries for {n} users")
        self.speed = (
            np.array(config.speeds, dtype=float) if config.speeds else np.full(n, config.speed)
        )
        self.rngs = [
            [np.random.Generator(np.random.PCG64(s)) for s in seq.spawn(n)] for seq in seeds
        ]
        self.px = np.zeros(self.shape)
        self.py = np.zeros(self.shape)
        self.ph = np.zeros(self.shape)
        for i in range(t):
            for j in range(n):
                self.px[i, j], self.py[i, j], self.ph[i, j] = self._start(self.rngs[i][j], j)
        self.vx = np.zeros(self.shape)
        self.vy = np.zeros(self.shape)
        self.vh = self.ph.copy()
        self.tx = np.zeros(self.shape)
        self.ty = np.zeros(self.shape)
        for i in range(t):
            for j in range(n):
                self._new_target(i, j)
        self.phase = np.full(self.shape, TURN, dtype=np.int8)
        self.saved_phase = self.phase.copy()
        self.kappa = np.zeros(self.shape)
        self.gain = np.ones(self.shape)
        self.next_kappa = np.zeros(self.shape)
        self.next_gain = np.ones(self.shape)
        self.reset_heading = np.zeros(self.shape)
        self.step_distance = np.zeros(self.shape)
        self.turn_step = np.zeros(self.shape)
        self.virtual = np.zeros(self.shape)
        self.physical = np.zeros(self.shape)
        self.gain_weighted = np.zeros(self.shape)
        self.injected = np.zeros(self.shape)
        self.triggered = np.zeros(self.shape, dtype=np.int64)
        self.common = np.zeros(t, dtype=np.int64)
        self.in_reset = np.zeros(t, dtype=bool)
        self.live = np.ones(t, dtype=bool)
        self.end_time = np.full(t, np.nan)

    def _start(self, rng: np.random.Generator, j: int) -> tuple[float, float, float]:
        space = self.geo.spaces[j]
        clearance = self.geo.clearances[j]
        minx, miny, maxx, maxy = space.walkable.bounds
        while True:
            x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
            if (
                clearance.inside(x, y)
                and clearance.wall_distance(np.array([x]), np.array([y]))[0]
                > self.params.buffer + 0.05
            ):
                return float(x), float(y), float(rng.uniform(-math.pi, math.pi))

    def _new_target(self, i: int, j: int) -> None:
        self.tx[i, j], self.ty[i, j] = random_turn_target(
            self.rngs[i][j], float(self.vx[i, j]), float(self.vy[i, j]), float(self.vh[i, j])
        )

    def remaining(self, i: int, j: int) -> float:
        return (
            math.hypot(self.tx[i, j] - self.vx[i, j], self.ty[i, j] - self.vy[i, j])
            - WAYPOINT_REACHED
        )


def simulate(
    spaces: Sequence[PhysicalSpace],
    method: str | Method,
    seeds: Sequence[np.random.SeedSequence],
    params: ControllerParams | None = None,
    config: SimConfig | None = None,
    on_step: Callable[[Batch], None] | None = None,
) -> list[TrialResult]:
    """Run one trial per seed, all in lockstep; results in seed order.

    ``on_step``, if given, sees the batch after every step (tests use it to watch).
    """
    params = params or ControllerParams()
    config = config or SimConfig()
    m = make_method(method) if isinstance(method, str) else method
    b = Batch(spaces, seeds, params, config)
    m.setup(b)
    dt = config.dt
    step = 0
    max_steps = int(config.max_time / dt)
    g_lo, g_hi = params.gain_t_min, params.gain_t_max
    k_hi = 1.0 / params.min_radius
    while b.live.any() and step < max_steps:
        step += 1
        live = b.live[:, None]
        moving = live & (b.phase <= WALK)
        # Own motion: turn toward the waypoint, or walk to it.
        bearing = (
            np.remainder(np.arctan2(b.ty - b.vy, b.tx - b.vx) - b.vh + np.pi, 2 * np.pi) - np.pi
        )
        # A walker that no longer faces its waypoint within 1 degree stops and turns again.
        drifted = moving & (b.phase == WALK) & (np.abs(bearing) > FACING_TOLERANCE)
        b.phase[drifted] = TURN
        turning = moving & (b.phase == TURN)
        rot = np.where(
            turning, np.clip(bearing, -config.turn_rate * dt, config.turn_rate * dt), 0.0
        )
        walking = moving & (b.phase == WALK)
        to_go = np.hypot(b.tx - b.vx, b.ty - b.vy)
        adv = np.where(walking, np.minimum(b.speed * dt, to_go), 0.0)
        if m.per_step:
            steer, gain = m.steer(b, dt)
            steer = np.where(moving, steer, 0.0)
            gain = np.clip(gain, g_lo, g_hi)
            s = adv / gain
            b.px += s * np.cos(b.ph)
            b.py += s * np.sin(b.ph)
            b.ph += rot + steer
            b.injected += np.abs(steer)
        else:
            gain = b.gain
            s = adv / gain
            k = b.kappa
            bent = np.abs(k) > 1e-12
            h2 = b.ph + k * s
            safe_k = np.where(bent, k, 1.0)
            b.px += np.where(bent, (np.sin(h2) - np.sin(b.ph)) / safe_k, s * np.cos(b.ph))
            b.py += np.where(bent, -(np.cos(h2) - np.cos(b.ph)) / safe_k, s * np.sin(b.ph))
            b.ph = h2 + rot
            b.injected += np.abs(k * s)
        b.vh += rot
        b.vx += adv * np.cos(b.vh)
        b.vy += adv * np.sin(b.vh)
        b.virtual += adv
        b.physical += s
        b.gain_weighted += adv * gain
        b.step_distance = s
        b.turn_step = rot
        # Events of the paths: facing the waypoint starts a segment; reaching it, a turn.
        started = turning & (np.abs(bearing - rot) <= FACING_TOLERANCE)
        reached = walking & (to_go - adv <= WAYPOINT_REACHED)
        b.phase[started] = WALK
        b.phase[reached] = TURN
        for i, j in zip(*np.nonzero(reached), strict=True):
            b._new_target(int(i), int(j))
        if not m.per_step:
            for i, j in zip(*np.nonzero(started), strict=True):
                kk, gg = m.segment_start(b, int(i), int(j))
                b.kappa[i, j] = float(np.clip(kk, -k_hi, k_hi))
                b.gain[i, j] = float(np.clip(gg, g_lo, g_hi))
        # Common resets.
        due = np.asarray(b.geo.reset_due(b.px, b.py, b.ph), dtype=bool) & moving
        trial_due = due.any(axis=1) & ~b.in_reset & b.live
        if trial_due.any():
            ts = np.flatnonzero(trial_due).astype(np.intp)
            b.triggered[ts] += due[ts]
            b.common[ts] += 1
            b.in_reset[ts] = True
            b.saved_phase[ts] = b.phase[ts]
            b.phase[ts] = RESET_TURN
            if m.per_step:
                b.reset_heading[ts] = m.reset_headings(b, ts)
            else:
                for t in ts:
                    heads, curvs, gains = m.common_reset(b, int(t))
                    b.reset_heading[t] = heads
                    b.next_kappa[t] = np.clip(curvs, -k_hi, k_hi)
                    b.next_gain[t] = np.clip(gains, g_lo, g_hi)
        resetting = b.phase == RESET_TURN
        if resetting.any():
            diff = np.remainder(b.reset_heading - b.ph + np.pi, 2 * np.pi) - np.pi
            turn = np.clip(diff, -config.turn_rate * dt, config.turn_rate * dt)
            b.ph = np.where(resetting, b.ph + turn, b.ph)
            done = resetting & (np.abs(diff - turn) <= 1e-9)
            b.phase[done] = RESET_WAIT
            over = b.in_reset & (b.phase == RESET_WAIT).all(axis=1)
            if over.any():
                ts = np.nonzero(over)[0]
                b.phase[ts] = b.saved_phase[ts]
                b.in_reset[ts] = False
                if not m.per_step:
                    walk = b.phase[ts] == WALK
                    b.kappa[ts] = np.where(walk, b.next_kappa[ts], b.kappa[ts])
                    b.gain[ts] = np.where(walk, b.next_gain[ts], b.gain[ts])
        if on_step is not None:
            on_step(b)
        finished = b.live & ~b.in_reset & (b.virtual > config.distance).all(axis=1)
        if finished.any():
            b.live[finished] = False
            b.end_time[finished] = step * dt
    return _results(b, step * dt)


def _results(b: Batch, elapsed: float) -> list[TrialResult]:
    out = []
    for i in range(b.shape[0]):
        completed = not b.live[i]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_gain = np.where(b.virtual[i] > 0, b.gain_weighted[i] / b.virtual[i], 1.0)
        out.append(
            TrialResult(
                common_resets=int(b.common[i]),
                resets_triggered=tuple(int(v) for v in b.triggered[i]),
                virtual_distance=tuple(float(v) for v in b.virtual[i]),
                physical_distance=tuple(float(v) for v in b.physical[i]),
                mean_translation_gain=tuple(float(v) for v in mean_gain),
                injected_rotation=tuple(float(v) for v in b.injected[i]),
                sim_time=float(b.end_time[i]) if completed else elapsed,
                completed=completed,
            )
        )
    return out
