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
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rdw_core import libm
from rdw_core.params import ControllerParams, FloatArray
from rdw_core.space import PhysicalSpace
from rdw_sim.batch import RESET_TURN, Batch, SimConfig
from rdw_sim.methods import Method, PlanningMethod, SteeringMethod, make_method
from rdw_sim.methods.base import IndexArray
from rdw_sim.walker import TURN, WALK, BoolArray, WalkStep, some

if TYPE_CHECKING:
    from rdw_sim.step_kernel import SlotRules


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


def compile_now() -> None:
    """Compile (or load from numba's cache) the step's loops for the types they are given,
    by running two short trials: ``make test`` does this once, before the suite's workers
    start together and would each compile the same loops."""
    for method in ("none", "bottleneck"):
        seeds = np.random.SeedSequence(0).spawn(1)
        simulate([PhysicalSpace.rectangle(3, 3)], method, seeds, config=SimConfig(distance=5))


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
        from rdw_sim import step_kernel  # numba: only where a simulation runs

        self.kernel = step_kernel
        self.rules = step_kernel.SlotRules.of(b.geo.clearances)

    @property
    def done(self) -> bool:
        """Every trial has finished, or the time limit is up."""
        return not some(self.batch.live) or self.steps >= self.max_steps

    def step(self) -> None:
        b, m = self.batch, self.method
        self.steps += 1
        k = self.kernel
        moving = _walk(b, m, k)
        due, maybe = k.reset_rule(b.px, b.py, b.ph, moving, *self.rules.arrays, self.rules.buffer)
        if maybe:
            _start_common_resets(
                b, m, _undecided_resolved(b, due, k.UNDECIDED, b.px, b.py), k, self.rules
            )
        over, resumed = k.turn_in_place(
            b.ph, b.reset_heading, b.phase, b.in_reset, b.config.turn_rate * b.config.dt
        )
        if resumed:
            _resume(b, m, np.flatnonzero(over))
        finished, count = k.finishing(b.live, b.in_reset, b.virtual, self.config.distance)
        if count:
            b.live[finished] = False
            b.end_time[finished] = self.steps * self.config.dt

    def results(self) -> list[TrialResult]:
        """Each trial's metrics, in seed order (unfinished trials as they stand)."""
        return _results(self.batch, self.steps * self.config.dt)


def _walk(b: Batch, m: Method, kernel: ModuleType) -> BoolArray:
    """Own motion and its redirection: turn toward the waypoint, or walk to it. Gives who
    moved (the users of live trials that are not in a reset)."""
    config, params = b.config, b.params
    dt = config.dt
    moving, rot, adv, started, reached, events = kernel.plan(
        b.live, b.phase, b.vx, b.vy, b.vh, b.tx, b.ty, b.speed, config.turn_rate, dt
    )
    if isinstance(m, SteeringMethod):
        # Steering methods see this step's own motion, as OpenRDW's redirectors see the
        # frame's head motion: the user's own (virtual) turn and virtual advance.
        b.turn_step = rot
        b.walk_advance = adv
        steer, gain = m.steer(b, dt)
        s, gain = kernel.move_steered(
            b.px, b.py, b.ph, _full(steer, b), _full(gain, b), moving,
            params.gain_t_min, params.gain_t_max, rot, adv, b.injected,
        )  # fmt: skip
    else:
        gain = b.gain
        s = kernel.move_planned(b.px, b.py, b.ph, b.kappa, gain, b.rot_gain, rot, adv, b.injected)
    kernel.move_virtually(
        b.vx, b.vy, b.vh, b.phase, rot, adv, s, gain, started, reached,
        b.virtual, b.physical, b.gain_weighted,
    )  # fmt: skip
    b.step_distance = s
    b.turn_step = rot
    w = WalkStep(rot, adv, started, reached)
    if isinstance(m, PlanningMethod):
        # A planned rotation gain is for the turn toward a new waypoint only: not for the
        # small turns that correct a drift on the way (plan_step sends drifted walkers
        # back). Steering methods never set one.
        b.rot_gain[started] = 1.0
    if events:
        _new_waypoints_and_segments(b, m, w)
    return np.asarray(moving)


def _full(values: FloatArray, b: Batch) -> FloatArray:
    """A method's ``(T, n)`` float64 array as the kernels take it."""
    if values.dtype == np.float64 and values.shape == b.shape:
        return values
    return np.asarray(np.broadcast_to(np.asarray(values, dtype=np.float64), b.shape))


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


def _undecided_resolved(
    b: Batch, due: npt.NDArray[np.int8], undecided: int, x: FloatArray, y: FloatArray
) -> BoolArray:
    """The reset rule's answers for points ``(x, y)`` (rows of users, user ``j`` in slot
    ``j``'s room) with each UNDECIDED one decided: the point lies within rounding of an
    edge's line, and shapely's exact predicate says whether it is inside."""
    for t, j in zip(*np.nonzero(due == undecided), strict=True):
        due[t, j] = not b.geo.clearances[j].inside(float(x[t, j]), float(y[t, j]))
    return np.asarray(due, dtype=bool)


def _start_common_resets(
    b: Batch, m: Method, due: BoolArray, kernel: ModuleType, rules: SlotRules
) -> None:
    """A trial in which any moving user is ``due`` starts a common reset for all its
    users (``kernel`` and ``rules``: the reset rule, as :meth:`Simulation.step` has it)."""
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
    _turn_where_not_due(b, ts, kernel, rules)


def _turn_where_not_due(b: Batch, ts: IndexArray, kernel: ModuleType, rules: SlotRules) -> None:
    """A reset heading still due where its user stands would start the next common reset
    at the first step, and the next, for ever: R2G's, in the spikes of a star-shaped room,
    held every baseline there to a reset every two seconds and no walk at all. Such a user
    turns to the nearest heading that is not due instead, and walks off it with neutral
    gains (a planning method's were planned for the heading it chose); any other heading
    is kept as the method chose it."""
    heads = b.reset_heading[ts]
    # The reset rule's own loop, as every step asks it (a numpy pass over every edge cost
    # a fifth of a steering method's whole trial).
    px, py = b.px[ts], b.py[ts]
    everyone = np.ones(heads.shape, dtype=np.bool_)
    codes, count = kernel.reset_rule(px, py, heads, everyone, *rules.arrays, rules.buffer)
    if not count:
        return
    due = _undecided_resolved(b, codes, kernel.UNDECIDED, px, py)
    for i, j in zip(*np.nonzero(due), strict=True):
        t = int(ts[i])
        x, y = float(px[i, j]), float(py[i, j])
        b.reset_heading[t, j] = b.geo.clearances[j].heading_not_due(x, y, float(heads[i, j]))
        b.next_kappa[t, j] = 0.0
        b.next_gain[t, j] = 1.0


def _resume(b: Batch, m: Method, ts: IndexArray) -> None:
    """Trials ``ts``, whose users have all turned to their reset headings, walk on (the
    fairness constraint: together, once the last one is done)."""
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
