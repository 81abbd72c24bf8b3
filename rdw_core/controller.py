"""Sec. 3.3: the multi-user controller that plans around the bottleneck user.

At a common reset every user is analysed: the remaining time ``tau_i`` to their virtual
target and ``Pi(u_i)``, the longest walk from their position over the skeleton
orientations. Users with ``Pi < tau`` are unsafe; the unsafe user with the smallest ``Pi``
is the bottleneck ``u*`` and walks its longest path, so the next common reset comes as late
as it can. Every other user whose ``tau`` exceeds ``Pi(u*)`` is sent to the reachable
skeleton position of largest escapability ``L`` within ``Pi(u*)`` (their own longest path
when none is reachable); users who will reach their target first, or everyone when nobody
is unsafe, go to the reachable position of largest safety ``H`` within ``tau_i``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from rdw_core import libm
from rdw_core.boundary import FAR, Clearance, stack_clearances
from rdw_core.contact import contact_distance
from rdw_core.params import ControllerParams, FloatArray
from rdw_core.reach import displacement_window, reachable_many
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace

# How many paths per user are traced exactly after the outline bound (of 30 x 21).
_SHORTLIST = 48
# How many skeleton cells per user are traced first, best-scoring first.
_CELL_CHUNK = 16


class Role(enum.StrEnum):
    """Why a user got their decision."""

    BOTTLENECK = "bottleneck"  # the user expected to cause the next common reset
    ESCAPE = "escape"  # sent to the most escapable place within the bottleneck time
    SAFETY = "safety"  # sent to the safest place within their remaining time
    LONGEST = "longest"  # walks the longest path from where they stand


@dataclass(frozen=True, kw_only=True)
class UserState:
    """What the controller knows of one user at a decision.

    ``x``, ``y``, ``heading`` are the physical pose; ``speed`` the virtual walking speed in
    m/s; ``remaining_distance`` the virtual distance to the current target (``inf`` when
    unknown). ``table`` is the skeleton table of the user's space.
    """

    user_id: str
    table: SkeletonTable
    x: float
    y: float
    heading: float
    speed: float = 1.0
    remaining_distance: float = math.inf

    @property
    def space(self) -> PhysicalSpace:
        return self.table.space


@dataclass(frozen=True, kw_only=True)
class Decision:
    """Gains for a user's next walk segment and, at a common reset, the heading to turn to.

    ``curvature`` is signed ``1/r`` (positive steers left), ``translation_gain`` is
    virtual/physical, ``walk_time`` the planned seconds of walking before a reset,
    ``destination`` the physical skeleton position aimed at (None for the longest walk),
    ``bottleneck_time`` the predicted time to the next common reset (``inf`` if none).
    """

    user_id: str
    role: Role
    reset_heading: float | None
    curvature: float
    translation_gain: float
    walk_time: float
    destination: tuple[float, float] | None
    bottleneck_time: float


@dataclass(frozen=True)
class _Longest:
    time: float
    heading: float
    curvature: float


class MultiUserController:
    """The bottleneck strategy over users in separate spaces. Stateless between calls."""

    def __init__(self, params: ControllerParams | None = None) -> None:
        self.params = params or ControllerParams()

    # -- at a common reset ---------------------------------------------------------------

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]:
        """One decision per user, in the order given, for a synchronised reset.

        Two batched kernel calls serve every user: one for ``Pi``, one for reachability.
        """
        if not users:
            return []
        longest = self._longest_from_positions(users)
        tau = [u.remaining_distance / u.speed for u in users]
        unsafe = [i for i, (lg, t) in enumerate(zip(longest, tau, strict=True)) if lg.time < t]
        star = min(unsafe, key=lambda i: longest[i].time) if unsafe else None
        t_star = longest[star].time if star is not None else math.inf
        # Everyone but the bottleneck aims at a skeleton cell: the most escapable one within
        # the bottleneck time when they will still be walking then, else the safest one
        # within their own remaining time.
        plans: dict[int, tuple[float, Role]] = {}
        for i, t in enumerate(tau):
            if i == star:
                continue
            plans[i] = (t_star, Role.ESCAPE) if t > t_star else (t, Role.SAFETY)
        cells = self._best_cells(users, plans)
        decisions = []
        for i, (u, lg) in enumerate(zip(users, longest, strict=True)):
            if i == star:
                decisions.append(self._walk_longest(u, lg, Role.BOTTLENECK, t_star))
            elif i in cells:
                decisions.append(replace(cells[i], bottleneck_time=t_star))
            else:
                decisions.append(self._walk_longest(u, lg, Role.LONGEST, t_star))
        return decisions

    # -- at the start of a walk segment --------------------------------------------------

    def on_segment_start(self, user: UserState) -> Decision:
        """Gains for a user who has just turned toward a new target (no reset heading)."""
        p = self.params
        lengths = contact_distance(
            user.space.clearance(p.buffer), user.x, user.y, user.heading, p.curvatures
        )
        times = lengths * p.gain_t_max / user.speed
        best = int(np.argmax(times))
        longest = Decision(
            user_id=user.user_id,
            role=Role.LONGEST,
            reset_heading=None,
            curvature=float(p.curvatures[best]),
            translation_gain=p.gain_t_max,
            walk_time=float(times[best]),
            destination=None,
            bottleneck_time=math.inf,
        )
        if p.segment_policy == "longest":
            return longest
        return self._steer_to_skeleton(user) or longest

    # -- the pieces ----------------------------------------------------------------------

    def _longest_from_positions(self, users: Sequence[UserState]) -> list[_Longest]:
        """``Pi(u)`` per user: the longest walk over skeleton orientations from where they are.

        Rooms with free-standing obstacles are done in two passes, with the same answer as
        one: contact lengths against the outline alone bound each path from above, so only
        the ``_SHORTLIST`` paths with the highest bounds are traced against the whole room;
        when the best of them beats every bound left out it is the maximum (else every path
        is traced). Ties go to the first path in (heading, curvature) order, as argmax does.
        """
        p = self.params
        headings = p.headings
        n_curv = len(p.curvatures)
        xs = np.array([u.x for u in users])[:, None, None]
        ys = np.array([u.y for u in users])[:, None, None]
        full = tuple(u.space.clearance(p.buffer) for u in users)
        outline = tuple(u.space.outline_clearance(p.buffer) for u in users)
        bound = contact_distance(
            stack_clearances(outline), xs, ys, headings[None, :, None], p.curvatures[None, None, :]
        ).reshape(len(users), -1)
        flat = bound
        if any(o is not f for o, f in zip(outline, full, strict=True)):
            flat = self._trace_shortlist(users, full, bound)
        best = np.argmax(flat, axis=1)
        j, c = np.divmod(best, n_curv)
        out = []
        for g, u in enumerate(users):
            time = float(flat[g, best[g]]) * p.gain_t_max / u.speed
            if time > 0:
                out.append(_Longest(time, float(headings[j[g]]), float(p.curvatures[c[g]])))
            else:  # every path is due at once (outside the room, say): the first says nothing
                out.append(_Longest(0.0, full[g].inward_heading(u.x, u.y), 0.0))
        return out

    def _trace_shortlist(
        self, users: Sequence[UserState], full: tuple[Clearance, ...], bound: FloatArray
    ) -> FloatArray:
        """Exact contact lengths where they can matter; ``-inf`` where they cannot win.

        Paths are traced in order of falling bound, in chunks that double, until for each
        user the best traced length beats the highest bound not yet traced.
        """
        p = self.params
        n_curv = len(p.curvatures)
        total = bound.shape[1]
        order = np.argsort(-bound, axis=1, kind="stable")
        xs = np.array([u.x for u in users])
        ys = np.array([u.y for u in users])
        flat = np.full(bound.shape, -np.inf)
        active = np.arange(len(users))
        lo, size = 0, _SHORTLIST
        while len(active):
            hi = min(total, lo + size)
            pick = order[active, lo:hi]
            exact = contact_distance(
                stack_clearances(tuple(full[g] for g in active)),
                xs[active, None],
                ys[active, None],
                p.headings[pick // n_curv],
                p.curvatures[pick % n_curv],
            )
            rows = flat[active]
            np.put_along_axis(rows, pick, exact, axis=1)
            flat[active] = rows
            if hi == total:
                break
            left_out = np.take_along_axis(bound[active], order[active, hi : hi + 1], axis=1)[:, 0]
            active = active[~(rows.max(axis=1) > left_out)]
            lo, size = hi, 2 * size
        return flat

    def _walk_longest(
        self, user: UserState, lg: _Longest, role: Role, bottleneck_time: float
    ) -> Decision:
        return Decision(
            user_id=user.user_id,
            role=role,
            reset_heading=lg.heading,
            curvature=lg.curvature,
            translation_gain=self.params.gain_t_max,
            walk_time=lg.time,
            destination=None,
            bottleneck_time=bottleneck_time,
        )

    def _best_cells(
        self, users: Sequence[UserState], plans: dict[int, tuple[float, Role]]
    ) -> dict[int, Decision]:
        """For each planned user, the best reachable skeleton cell, where there is one.

        ``plans`` maps a user's index to (time budget, role); the role picks the score:
        escapability ``L`` for ESCAPE, safety ``H`` for SAFETY.
        """
        todo = [
            i for i, (t, _) in plans.items() if math.isfinite(t) and t > 0 and len(users[i].table)
        ]
        if not todo:
            return {}
        points, scores, real = _padded_cells(users, todo, plans)
        found = self._first_reachable(
            [users[i] for i in todo], [plans[i][0] for i in todo], points, scores, real
        )
        out = {}
        for g, i in enumerate(todo):
            if g not in found:
                continue
            c, heading, curvature, gain = found[g]
            out[i] = Decision(
                user_id=users[i].user_id,
                role=plans[i][1],
                reset_heading=heading,
                curvature=curvature,
                translation_gain=gain,
                walk_time=plans[i][0],
                destination=(float(points[g, c, 0]), float(points[g, c, 1])),
                bottleneck_time=math.inf,
            )
        return out

    def _first_reachable(
        self,
        users: Sequence[UserState],
        budgets_s: Sequence[float],
        points: FloatArray,
        scores: FloatArray,
        real: npt.NDArray[np.bool_],
    ) -> dict[int, tuple[int, float, float, float]]:
        """Per user (by position), the best-scoring reachable cell and how to reach it:
        (cell, heading, curvature, gain).

        Cells outside the displacement window cannot be reached; of the rest, the
        best-scoring are traced first, in doubling chunks, until each user has a reachable
        one. The first reachable cell in (score, index) order is what argmax over all
        would pick.
        """
        p = self.params
        width = points.shape[1]
        origins = np.array([(u.x, u.y) for u in users])
        budgets = np.array(budgets_s)
        speeds = np.array([u.speed for u in users])
        _, s_min, s_max, _ = displacement_window(budgets[:, None], speeds[:, None], p)
        dist = np.hypot(points[..., 0] - origins[:, 0:1], points[..., 1] - origins[:, 1:2])
        viable = real & (dist >= s_min) & (dist <= s_max) & (dist > 0)
        order = np.argsort(-np.where(viable, scores, -np.inf), axis=1, kind="stable")
        n_viable = viable.sum(axis=1)
        full = tuple(u.space.clearance(p.buffer) for u in users)
        found: dict[int, tuple[int, float, float, float]] = {}
        active = np.flatnonzero(n_viable > 0)
        lo, size = 0, _CELL_CHUNK
        while len(active):
            hi = min(width, lo + size)
            cells = order[active, lo:hi]
            reach = reachable_many(
                stack_clearances(tuple(full[k] for k in active)),
                origins[active],
                budgets[active],
                speeds[active],
                p,
                np.take_along_axis(points[active], cells[..., None], axis=1),
            )
            still = []
            for row, k in enumerate(active.tolist()):
                hits = np.flatnonzero(reach.reachable[row])
                if len(hits):
                    h = int(hits[0])
                    found[k] = (
                        int(cells[row, h]),
                        float(reach.heading[row, h]),
                        float(reach.curvature[row, h]),
                        float(reach.gain[row, h]),
                    )
                elif hi < n_viable[k]:
                    still.append(k)
            active = np.array(still, dtype=np.intp)
            lo, size = hi, 2 * size
        return found

    def _steer_to_skeleton(self, user: UserState) -> Decision | None:
        """The authors' variant: the circle tangent to the heading through a skeleton cell."""
        p = self.params
        table = user.table
        tau = user.remaining_distance / user.speed
        if not len(table) or not math.isfinite(tau) or tau <= 0:
            return None
        c, s = math.cos(user.heading), math.sin(user.heading)
        rx = table.positions[:, 0] - user.x
        ry = table.positions[:, 1] - user.y
        lx, ly = rx * c + ry * s, ry * c - rx * s
        d2 = lx * lx + ly * ly
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = np.where(d2 > 0, 2.0 * ly / d2, np.inf)
            phi = np.mod(libm.arctan2(np.abs(kappa) * lx, 1.0 - kappa * ly), 2 * np.pi)
            arc = np.where(np.abs(kappa) > 1e-12, phi / np.abs(kappa), lx)
            gain = user.speed * tau / arc
        ok = (np.abs(kappa) <= 1.0 / p.min_radius) & (arc > 0)
        ok &= (gain >= p.gain_t_min) & (gain <= p.gain_t_max)
        if not ok.any():
            return None
        clear = contact_distance(
            user.space.clearance(p.buffer), user.x, user.y, user.heading, np.where(ok, kappa, 0.0)
        )
        ok &= clear >= arc
        if not ok.any():
            return None
        i = int(np.argmax(np.where(ok, table.safety, -np.inf)))
        return Decision(
            user_id=user.user_id,
            role=Role.SAFETY,
            reset_heading=None,
            curvature=float(kappa[i]),
            translation_gain=float(gain[i]),
            walk_time=tau,
            destination=(float(table.positions[i, 0]), float(table.positions[i, 1])),
            bottleneck_time=math.inf,
        )


def _padded_cells(
    users: Sequence[UserState], todo: Sequence[int], plans: dict[int, tuple[float, Role]]
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Skeleton cells ``(G, W, 2)``, their scores ``(G, W)`` for each user's role, and
    which are real: tables shorter than the longest are padded with cells never viable."""
    width = max(len(users[i].table) for i in todo)
    points = np.full((len(todo), width, 2), FAR)
    scores = np.full((len(todo), width), -np.inf)
    real = np.zeros((len(todo), width), dtype=bool)
    for g, i in enumerate(todo):
        table = users[i].table
        points[g, : len(table)] = table.positions
        real[g, : len(table)] = True
        role = plans[i][1]
        scores[g, : len(table)] = table.escapability if role is Role.ESCAPE else table.safety
    return points, scores, real
