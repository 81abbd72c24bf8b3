"""The redirection methods a room runs, behind one interface.

``bottleneck`` is the paper's controller. ``fairwalk`` is FairWalk's own method, beyond the
paper: the same controller plus a rotation gain for each player's turn toward a new target
(:mod:`rdw_sim.methods.fairwalk`). ``none`` applies no gains and turns each player to the
gradient at a reset (R2G, the simulator's ``none`` too), a baseline for studies.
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
from rdw_sim.methods.fairwalk import turn_rotation_gain
from rdw_sim.methods.forces import r2g_headings, rooms_of, thomas_force
from server.errors import RoomError


class RoomMethod(Protocol):
    name: str
    plans_turns: bool  # whether on_turn_start can give anything but 1

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]: ...

    def on_segment_start(self, user: UserState) -> Decision: ...

    def on_turn_start(self, user: UserState, virtual_turn: float) -> float: ...


class Bottleneck:
    """The paper's multi-user controller."""

    name = "bottleneck"
    plans_turns = False

    def __init__(self, params: ControllerParams) -> None:
        self.params = params
        self.controller = MultiUserController(params)

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]:
        return self.controller.on_common_reset(users)

    def on_segment_start(self, user: UserState) -> Decision:
        return self.controller.on_segment_start(user)

    def on_turn_start(self, user: UserState, virtual_turn: float) -> float:
        """The rotation gain for a turn of ``virtual_turn`` radians: the paper uses none."""
        return 1.0


class FairWalk(Bottleneck):
    """The paper's controller, and a planned rotation gain for each turn to a new target."""

    name = "fairwalk"
    plans_turns = True

    def on_turn_start(self, user: UserState, virtual_turn: float) -> float:
        clearance = user.space.clearance(self.params.buffer)
        gain, _ = turn_rotation_gain(
            clearance, user.x, user.y, user.heading, virtual_turn, self.params
        )
        return gain


class NoRedirection:
    """Gains of 1; at a reset, face the gradient of the walls' potential (R2G)."""

    name = "none"
    plans_turns = False

    def __init__(self, params: ControllerParams) -> None:
        self.params = params

    def on_common_reset(self, users: Sequence[UserState]) -> list[Decision]:
        return [self._plain(u, self._gradient(u)) for u in users]

    def on_segment_start(self, user: UserState) -> Decision:
        return self._plain(user, None)

    def on_turn_start(self, user: UserState, virtual_turn: float) -> float:
        return 1.0

    def _gradient(self, user: UserState) -> float:
        rooms = rooms_of(_geometry(user.space, self.params.buffer))
        x, y, h = np.array([[user.x]]), np.array([[user.y]]), np.array([[user.heading]])
        fx, fy = thomas_force(rooms, x, y)
        # R2G checks the wall normal for whoever is within the buffer (R2G_Resetter.cs:46-48).
        due = np.zeros((1, 1), dtype=bool)
        heading = float(r2g_headings(rooms, fx, fy, x, y, h, due, self.params.buffer)[0, 0])
        # As in the simulator: a heading due where the player stands would start the next
        # reset at their first step (R2G's in the spikes of a star-shaped room).
        clearance = user.space.clearance(self.params.buffer)
        return clearance.heading_not_due(user.x, user.y, heading)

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
    "fairwalk": FairWalk,
    "none": NoRedirection,
}
METHODS = tuple(_METHODS)


def make_room_method(name: str, params: ControllerParams) -> RoomMethod:
    if name not in _METHODS:
        raise RoomError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}")
    return _METHODS[name](params)
