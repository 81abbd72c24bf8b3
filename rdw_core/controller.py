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

from rdw_core.boundary import stack_clearances
from rdw_core.contact import contact_distance
from rdw_core.params import ControllerParams
from rdw_core.reach import reachable_many
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace

# Padding for users whose tables are shorter than the longest: never reachable.
_FAR_CELL = 1e9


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
        """``Pi(u)`` per user: the longest walk over skeleton orientations from where they are."""
        p = self.params
        stack = stack_clearances(tuple(u.space.clearance(p.buffer) for u in users))
        xs = np.array([u.x for u in users])[:, None, None]
        ys = np.array([u.y for u in users])[:, None, None]
        headings = p.headings
        lengths = contact_distance(
            stack, xs, ys, headings[None, :, None], p.curvatures[None, None, :]
        )
        flat = lengths.reshape(len(users), -1)
        best = np.argmax(flat, axis=1)
        j, c = np.divmod(best, lengths.shape[2])
        out = []
        for g, u in enumerate(users):
            time = float(flat[g, best[g]]) * p.gain_t_max / u.speed
            out.append(_Longest(time, float(headings[j[g]]), float(p.curvatures[c[g]])))
        return out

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
        p = self.params
        stack = stack_clearances(tuple(users[i].space.clearance(p.buffer) for i in todo))
        width = max(len(users[i].table) for i in todo)
        points = np.full((len(todo), width, 2), _FAR_CELL)
        scores = np.full((len(todo), width), -np.inf)
        for g, i in enumerate(todo):
            table = users[i].table
            points[g, : len(table)] = table.positions
            role = plans[i][1]
            scores[g, : len(table)] = table.escapability if role is Role.ESCAPE else table.safety
        reach = reachable_many(
            stack,
            np.array([(users[i].x, users[i].y) for i in todo]),
            np.array([plans[i][0] for i in todo]),
            np.array([users[i].speed for i in todo]),
            p,
            points,
        )
        picked = np.argmax(np.where(reach.reachable, scores, -np.inf), axis=1)
        out = {}
        for g, i in enumerate(todo):
            c = int(picked[g])
            if not reach.reachable[g, c]:
                continue
            out[i] = Decision(
                user_id=users[i].user_id,
                role=plans[i][1],
                reset_heading=float(reach.heading[g, c]),
                curvature=float(reach.curvature[g, c]),
                translation_gain=float(reach.gain[g, c]),
                walk_time=plans[i][0],
                destination=(float(points[g, c, 0]), float(points[g, c, 1])),
                bottleneck_time=math.inf,
            )
        return out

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
            phi = np.mod(np.arctan2(np.abs(kappa) * lx, 1.0 - kappa * ly), 2 * np.pi)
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
