"""The redirection methods a room runs, behind one interface.

``bottleneck`` is the paper's controller. ``none`` applies no gains and turns each player
to the gradient at a reset (R2G, the simulator's ``none`` too), a baseline for studies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Protocol

import numpy as np

from rdw_core.controller import Decision, MultiUserController, Role, UserState
from rdw_core.params import ControllerParams
from rdw_core.space import PhysicalSpace
from rdw_sim.geometry import SlotGeometry
from rdw_sim.methods.forces import gradient_heading
from server.errors import RoomError


class RoomMethod(Protocol):
    name: str

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]: ...

    def on_segment_start(self, user: UserState) -> Decision: ...


class Bottleneck:
    """The paper's multi-user controller."""

    name = "bottleneck"

    def __init__(self, params: ControllerParams) -> None:
        self.controller = MultiUserController(params)

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]:
        return self.controller.on_common_reset(users)

    def on_segment_start(self, user: UserState) -> Decision:
        return self.controller.on_segment_start(user)


class NoRedirection:
    """Gains of 1; at a reset, face the gradient of the walls' potential (R2G)."""

    name = "none"

    def __init__(self, params: ControllerParams) -> None:
        self.params = params

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]:
        return [self._plain(u, self._gradient(u)) for u in users]

    def on_segment_start(self, user: UserState) -> Decision:
        return self._plain(user, None)

    def _gradient(self, user: UserState) -> float:
        geo = _geometry(user.space, self.params.buffer)
        return float(gradient_heading(geo, np.array([[user.x]]), np.array([[user.y]]))[0, 0])

    @staticmethod
    def _plain(user: UserState, heading: float | None) -> Decision:
        return neutral_decision(user.user_id, heading)


def neutral_decision(user_id: str, heading: float | None) -> Decision:
    """Gains of 1 and, at a reset, ``heading``: no redirection (also the reset fallback)."""
    return Decision(
        user_id=user_id,
        role=Role.LONGEST,
        reset_heading=heading,
        curvature=0.0,
        translation_gain=1.0,
        walk_time=math.inf,
        destination=None,
        bottleneck_time=math.inf,
    )


@lru_cache(maxsize=256)
def _geometry(space: PhysicalSpace, buffer: float) -> SlotGeometry:
    return SlotGeometry([space], buffer)


_METHODS: dict[str, type[Bottleneck] | type[NoRedirection]] = {
    "bottleneck": Bottleneck,
    "none": NoRedirection,
}
METHODS = tuple(_METHODS)


def make_room_method(name: str, params: ControllerParams) -> RoomMethod:
    if name not in _METHODS:
        raise RoomError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}")
    return _METHODS[name](params)
