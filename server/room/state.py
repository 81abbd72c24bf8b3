"""The data of a room: its players and its open reset. The jobs live in sibling modules:
:mod:`~server.room.membership` (seats and connections), :mod:`~server.room.motion`
(poses, targets, segments) and :mod:`~server.room.resets` (common resets)."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rdw_core.controller import Decision, UserState
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from server.room.messages import Reset
from server.room.methods import RoomMethod
from server.room.protocol import Hand, Head


@dataclass(frozen=True, kw_only=True)
class RoomConfig:
    """Timings and thresholds of a room (seconds, metres, radians)."""

    seat_ttl: float = 15.0
    reconnect_grace: float = 30.0
    reset_timeout: float = 20.0
    pose_log_hz: float = 5.0
    target_reached: float = 0.3
    facing_tolerance: float = math.radians(10.0)
    walking_speed: float = 0.2
    pose_tolerance: float = 0.5
    default_speed: float = 1.0
    speed_limits: tuple[float, float] = (0.3, 2.0)
    max_walk_speed: float = 3.0
    max_turn_rate: float = 4 * math.pi
    reset_heading_tolerance: float = math.radians(20.0)
    empty_ttl: float = 60.0
    sync_hz: float = 30.0  # world snapshots a second
    event_rate: float = 20.0  # game events a second per player, with twice that as burst


class Lifecycle(enum.StrEnum):
    """Where a player is in the room's life: one value, one meaning."""

    RESERVED = "reserved"  # seat handed out, nobody connected yet
    CONNECTED = "connected"
    DROPPED = "dropped"  # the connection went away; the seat waits out the grace


class Phase(enum.StrEnum):
    """What a seated player is doing."""

    IDLE = "idle"  # turning, or waiting for a target
    WALKING = "walking"  # inside a walk segment with constant gains
    RESETTING = "resetting"  # inside a common reset


@dataclass
class Motion:
    """The latest poses of a player and what the room estimates from them."""

    seq: int = -1
    has_pose: bool = False
    phys: tuple[float, float, float] = (0.0, 0.0, 0.0)
    virt: tuple[float, float, float] = (0.0, 0.0, 0.0)  # frozen during a reset
    reported_virt: tuple[float, float, float] = (0.0, 0.0, 0.0)  # as the client last said
    phys_velocity: tuple[float, float] = (0.0, 0.0)
    virt_speed: float = 0.0
    last_time: float = 0.0
    interval: float = 1 / 90
    last_log: float = -math.inf
    speed: float = 1.0  # virtual walking speed, from the last segment
    # Plausibility (server.room.plausibility): what a pose may still move and turn, and
    # the run of refused poses, if one is going on.
    walk_allowance: float = 0.0
    turn_allowance: float = 0.0
    refilled: float = 0.0
    refused_since: float | None = None
    refused_last: tuple[tuple[float, float, float], float] | None = None


@dataclass
class Segment:
    """The walk segment a player is in, and the gains it holds."""

    number: int = 0
    curvature: float = 0.0
    translation: float = 1.0
    rotation: float = 1.0  # for the turn toward the next target (method fairwalk)
    started: float = 0.0
    distance: float = 0.0
    pending: Decision | None = None  # gains decided at a reset, applied at resume
    destination: tuple[float, float] | None = None


@dataclass
class Player:
    player_id: str
    name: str
    space_id: str
    table: SkeletonTable
    reconnect_token: str
    reserved_until: float
    lifecycle: Lifecycle = Lifecycle.RESERVED
    phase: Phase = Phase.IDLE
    dropped_at: float | None = None
    rtt: float = 0.1
    target: tuple[float, float] | None = None
    turn: int = 0  # how many targets this player has been given
    turn_asked: int = 0  # the latest of them whose turn gain was asked for
    motion: Motion = field(default_factory=Motion)
    segment: Segment = field(default_factory=Segment)
    virtual_distance: float = 0.0
    resets_triggered: int = 0
    reset_done: bool = False
    excused: bool = False  # counted done because they were away when the reset needed them
    missed_reset: int | None = None
    used_nonces: set[str] = field(default_factory=set)
    head: Head | None = None  # the virtual head and hands, relayed to the others
    hands: list[Hand] | None = None
    event_tokens: float = 0.0
    event_refilled: float = -math.inf

    @property
    def connected(self) -> bool:
        return self.lifecycle is Lifecycle.CONNECTED

    @property
    def seated(self) -> bool:
        """Connected at least once (a reserved seat only holds a place)."""
        return self.lifecycle is not Lifecycle.RESERVED

    def user_state(self) -> UserState:
        """What the controller is told about this player."""
        remaining = math.inf
        m = self.motion
        if self.target is not None:
            remaining = math.hypot(self.target[0] - m.virt[0], self.target[1] - m.virt[1])
        x, y, h = m.phys
        return UserState(
            user_id=self.player_id,
            table=self.table,
            x=x,
            y=y,
            heading=h,
            speed=m.speed,
            remaining_distance=remaining,
        )


@dataclass
class OpenReset:
    reset_id: int
    cause: str
    started: float
    decided: bool = False
    fell_back: bool = False  # the deadline passed and safe headings went out
    messages: dict[str, Reset] = field(default_factory=dict)


@dataclass
class RoomState:
    """Everything a room knows; the job modules read and change it."""

    room_id: str
    method: RoomMethod
    max_players: int
    target_mode: str
    params: ControllerParams
    config: RoomConfig
    rng: np.random.Generator
    tokens: Callable[[], str]
    closed: bool = False
    players: dict[str, Player] = field(default_factory=dict)
    reset: OpenReset | None = None
    common_resets: int = 0
    next_reset: int = 1
    empty_since: float | None = None
    reserving: int = 0  # seats being prepared by the shell right now
    expired_tokens: list[str] = field(default_factory=list)  # of seats given up, newest last
    # The shared world: properties with a version (compare-and-set), and when the next
    # world snapshot is due and what the last one showed (only changes are sent).
    props: dict[str, Any] = field(default_factory=dict)
    props_version: int = 0
    next_sync: float = -math.inf
    last_synced: tuple[tuple[str, int, bool, Phase], ...] = ()
    # The latest common resets, for spectators: id, cause, start, end, who was missing.
    timeline: list[dict[str, Any]] = field(default_factory=list)

    def others(self, player_id: str) -> tuple[str, ...]:
        return tuple(pid for pid in self.players if pid != player_id)
