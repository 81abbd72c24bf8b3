"""The lockstep simulator: every trial of one (rooms, method) pair at once.

Per trial: ``n`` users, each in their own room, share an open virtual plane and walk the
RandomTurn path (:mod:`rdw_sim.walker`). When any user is due a reset, every user of that
trial freezes in the virtual world, turns physically to the heading its method chooses,
and all resume together when the last one is done (the locomotion fairness constraint).
A trial ends when every user has walked more than ``distance`` virtual metres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rdw_core import libm
from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim.batch import RESET_TURN, RESET_WAIT, Batch, SimConfig
from rdw_sim.methods import Method, PlanningMethod, SteeringMethod, make_method
from rdw_sim.methods.base import IndexArray
from rdw_sim.walker import (
    TURN,
    WALK,
    BoolArray,
    WalkStep,
    clip,
    finish_step,
    move_on_arc,
    move_virtual,
    plan_step,
    some,
    turn_toward,
)


@dataclass(frozen=True)
class TrialResult:
    """Metrics of one trial. Per-user tuples have ``n`` entries."""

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
    sim = Simulation(spaces, method, seeds, params, config)
    while not sim.done:
        sim.step()
        if on_step is not None:
            on_step(sim.batch)
    return sim.results()


class Simulation:
    """The lockstep simulation, one :meth:`step` at a time (:func:`simulate` runs it to
    the end; a training environment steps it between its own decisions)."""

    def __init__(
        self,
        spaces: Sequence[PhysicalSpace],
        method: str | Method,
        seeds: Sequence[np.random.SeedSequence],
        params: ControllerParams | None = None,
        config: SimConfig | None = None,
    ) -> None:
        self.params = params or ControllerParams()
        self.config = config or SimConfig()
        self.method = make_method(method) if isinstance(method, str) else method
        self.batch = b = Batch(spaces, seeds, self.params, self.config)
        self.method.setup(b)
        if isinstance(self.method, PlanningMethod):  # all start by turning to a waypoint
            for i, j in np.ndindex(*b.shape):
                b.rot_gain[i, j] = _rotation_gain(b, self.method.turn_start(b, i, j))
        self.steps = 0
        self.max_steps = int(self.config.max_time / self.config.dt)

    @property
    def done(self) -> bool:
        """Every trial has finished, or the time limit is up."""
        return not some(self.batch.live) or self.steps >= self.max_steps

    def step(self) -> None:
        b, m = self.batch, self.method
        self.steps += 1
        moving = b.live[:, None] & (b.phase <= WALK)
        _walk(b, m, moving)
        _start_common_resets(b, m, moving)
        _turn_for_resets(b, m)
        finished = b.live & ~b.in_reset & (b.virtual > self.config.distance).all(axis=1)
        if some(finished):
            b.live[finished] = False
            b.end_time[finished] = self.steps * self.config.dt

    def results(self) -> list[TrialResult]:
        """Each trial's metrics, in seed order (unfinished trials as they stand)."""
        return _results(self.batch, self.steps * self.config.dt)


def _walk(b: Batch, m: Method, moving: BoolArray) -> None:
    """Own motion and its redirection: turn toward the waypoint, or walk to it."""
    config, params = b.config, b.params
    dt = config.dt
    w = plan_step(b.phase, b.vx, b.vy, b.vh, b.tx, b.ty, moving, b.speed, config.turn_rate, dt)
    g_lo, g_hi = params.gain_t_min, params.gain_t_max
    if isinstance(m, SteeringMethod):
        # Steering methods see this step's own motion, as OpenRDW's redirectors see the
        # frame's head motion: the user's own (virtual) turn and virtual advance.
        b.turn_step = w.rot
        b.walk_advance = w.adv
        steer, gain = m.steer(b, dt)
        steer = np.where(moving, steer, 0.0)
        gain = clip(gain, g_lo, g_hi)
        s = w.adv / gain
        b.px += s * libm.cos(b.ph)
        b.py += s * libm.sin(b.ph)
        b.ph += w.rot + steer
        b.injected += np.abs(steer)
    else:
        gain = b.gain
        s = w.adv / gain
        b.px, b.py, h2 = move_on_arc(b.px, b.py, b.ph, s, b.kappa)
        # An own turn under rotation gain g_r (virtual / physical) turns 1 / g_r as far.
        physical_turn = w.rot / b.rot_gain
        b.ph = h2 + physical_turn
        b.injected += np.abs(b.kappa * s) + np.abs(physical_turn - w.rot)
    b.vx, b.vy, b.vh = move_virtual(b.vx, b.vy, b.vh, w)
    b.virtual += w.adv
    b.physical += s
    b.gain_weighted += w.adv * gain
    b.step_distance = s
    b.turn_step = w.rot
    finish_step(b.phase, w)
    if isinstance(m, PlanningMethod):
        # A planned rotation gain is for the turn toward a new waypoint only: not for the
        # small turns that correct a drift on the way (plan_step sends drifted walkers
        # back). Steering methods never set one.
        b.rot_gain[w.started] = 1.0
    _new_waypoints_and_segments(b, m, w)


def _new_waypoints_and_segments(b: Batch, m: Method, w: WalkStep) -> None:
    # Most steps neither reach a waypoint nor start a segment: asked first, cheaply.
    reached = list(zip(*np.nonzero(w.reached), strict=True)) if some(w.reached) else []
    for i, j in reached:
        b.new_target(int(i), int(j))
    if isinstance(m, PlanningMethod):
        for i, j in reached:
            b.rot_gain[i, j] = _rotation_gain(b, m.turn_start(b, int(i), int(j)))
        if some(w.started):
            k_hi = 1.0 / b.params.min_radius
            for i, j in zip(*np.nonzero(w.started), strict=True):
                kk, gg = m.segment_start(b, int(i), int(j))
                b.kappa[i, j] = float(np.clip(kk, -k_hi, k_hi))
                b.gain[i, j] = float(np.clip(gg, b.params.gain_t_min, b.params.gain_t_max))


def _rotation_gain(b: Batch, g: float) -> float:
    return float(np.clip(g, b.params.gain_r_min, b.params.gain_r_max))


# Batches of at most this many users test the reset rule pose by pose, in plain Python:
# numpy's cost per call is most of a step's for one trial (the same rule, the same
# answers; tests hold the two forms to each other).
POSE_BY_POSE = 8


def _due(b: Batch) -> BoolArray:
    """Who is due a reset where they stand, facing where they face."""
    if b.px.size > POSE_BY_POSE:
        return np.asarray(b.geo.reset_due(b.px, b.py, b.ph), dtype=bool)
    due = np.zeros(b.shape, dtype=np.bool_)
    rows = zip(b.px.tolist(), b.py.tolist(), b.ph.tolist(), strict=True)
    for i, (xs, ys, hs) in enumerate(rows):
        for j, (room, x, y, h) in enumerate(zip(b.geo.clearances, xs, ys, hs, strict=True)):
            due[i, j] = room.reset_due_one(x, y, h)
    return due


def _start_common_resets(b: Batch, m: Method, moving: BoolArray) -> None:
    """A trial in which any moving user is due starts a common reset for all its users."""
    due = _due(b) & moving
    trial_due = due.any(axis=1) & ~b.in_reset & b.live
    if not some(trial_due):
        return
    ts = np.flatnonzero(trial_due).astype(np.intp)
    b.due = due
    b.triggered[ts] += due[ts]
    b.common[ts] += 1
    b.in_reset[ts] = True
    b.saved_phase[ts] = b.phase[ts]
    b.phase[ts] = RESET_TURN
    if isinstance(m, SteeringMethod):
        b.reset_heading[ts] = m.reset_headings(b, ts)
    elif isinstance(m, PlanningMethod):
        k_hi = 1.0 / b.params.min_radius
        for t in ts:
            heads, curvs, gains = m.common_reset(b, int(t))
            b.reset_heading[t] = heads
            b.next_kappa[t] = np.clip(curvs, -k_hi, k_hi)
            b.next_gain[t] = np.clip(gains, b.params.gain_t_min, b.params.gain_t_max)
    _turn_where_not_due(b, ts)


def _turn_where_not_due(b: Batch, ts: IndexArray) -> None:
    """A reset heading still due where its user stands would start the next common reset
    at the first step, and the next, for ever: R2G's, in the spikes of a star-shaped room,
    held every baseline there to a reset every two seconds and no walk at all. Such a user
    turns to the nearest heading that is not due instead, and walks off it with neutral
    gains (a planning method's were planned for the heading it chose); any other heading
    is kept as the method chose it."""
    heads = b.reset_heading[ts]
    due = np.asarray(b.geo.reset_due(b.px[ts], b.py[ts], heads), dtype=bool)
    for i, j in zip(*np.nonzero(due), strict=True):
        t = int(ts[i])
        b.reset_heading[t, j] = b.geo.clearances[j].heading_not_due(
            float(b.px[t, j]), float(b.py[t, j]), float(heads[i, j])
        )
        b.next_kappa[t, j] = 0.0
        b.next_gain[t, j] = 1.0


def _turn_for_resets(b: Batch, m: Method) -> None:
    """Resetting users turn in place; a trial resumes when all of its users are done."""
    resetting = b.phase == RESET_TURN
    if not some(resetting):
        return
    max_turn = b.config.turn_rate * b.config.dt
    turned, left = turn_toward(b.ph, b.reset_heading, max_turn)
    b.ph = np.where(resetting, turned, b.ph)
    b.phase[resetting & (np.abs(left) <= 1e-9)] = RESET_WAIT
    over = b.in_reset & (b.phase == RESET_WAIT).all(axis=1)
    if not some(over):
        return
    ts = np.nonzero(over)[0]
    # The authors' SeparateSpace_Resetter folds a pending own turn into the reset: a user
    # caught turning toward their waypoint walks off facing it virtually and along the
    # reset heading physically, so the gains planned for that heading apply. Done for
    # every method alike, so none is charged a turn the others skip (OpenRDW2's
    # R2G_Resetter, which the baselines use there, leaves the turn to finish after it).
    turning = b.saved_phase[ts] == TURN
    if some(turning):
        tt, jj = ts[np.nonzero(turning)[0]], np.nonzero(turning)[1]
        b.vh[tt, jj] = libm.arctan2(b.ty[tt, jj] - b.vy[tt, jj], b.tx[tt, jj] - b.vx[tt, jj])
        b.rot_gain[tt, jj] = 1.0
    b.phase[ts] = WALK
    b.in_reset[ts] = False
    if isinstance(m, PlanningMethod):
        b.kappa[ts] = b.next_kappa[ts]
        b.gain[ts] = b.next_gain[ts]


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
