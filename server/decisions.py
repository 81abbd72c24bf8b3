"""The redirection methods a room can run, behind one call per decision kind.

``bottleneck`` is the paper's controller. ``none`` applies no gains and turns each player
around at a reset (the classic 2:1 turn), a baseline for studies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rdw_core.controller import Decision, MultiUserController, Role, UserState

METHODS = ("bottleneck", "none")


def decide_reset(
    method: str, controller: MultiUserController, users: Sequence[UserState]
) -> list[Decision]:
    if method == "bottleneck":
        return controller.on_common_reset(users)
    return [
        Decision(
            user_id=u.user_id,
            role=Role.LONGEST,
            reset_heading=math.fmod(u.heading + math.pi, 2 * math.pi),
            curvature=0.0,
            translation_gain=1.0,
            walk_time=math.inf,
            destination=None,
            bottleneck_time=math.inf,
        )
        for u in users
    ]


def decide_segment(method: str, controller: MultiUserController, user: UserState) -> Decision:
    if method == "bottleneck":
        return controller.on_segment_start(user)
    return Decision(
        user_id=user.user_id,
        role=Role.LONGEST,
        reset_heading=None,
        curvature=0.0,
        translation_gain=1.0,
        walk_time=math.inf,
        destination=None,
        bottleneck_time=math.inf,
    )
