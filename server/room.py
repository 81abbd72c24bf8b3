"""A room as a pure state machine: ``(message, now)`` in, effects out.

No sockets, no clock, no threads: the shell passes ``now`` (server time in seconds) and
carries out the returned :mod:`server.effects`. Controller runs come back through
:meth:`Room.apply_reset_decisions` and :meth:`Room.apply_segment_decision`, so the shell can
run them off the event loop.

The locomotion fairness constraint: from the moment any player is due a reset until every
player has reported ``reset_done`` (or the reset times out), no player's virtual position
advances: the room freezes each recorded virtual position and ignores virtual motion.
"""

from __future__ import annotations

import enum
import math
import secrets
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from rdw_core.controller import Decision, MultiUserController, UserState
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from server.decisions import METHODS
from server.effects import Close, DecideReset, DecideSegment, Effect, Log, Send
from server.protocol import (
    PROTOCOL_VERSION,
    Bye,
    ClientMessage,
    CloseCode,
    ErrorCode,
    Ping,
    Pose,
    ProtocolError,
    ResetDone,
    Target,
    error,
)


class RoomError(Exception):
    """A request about a room that cannot be served (full, closed, unknown seat)."""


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


class Phase(enum.StrEnum):
    RESERVED = "reserved"  # seat handed out, nobody connected yet
    IDLE = "idle"  # turning, or waiting for a target
    WALKING = "walking"  # inside a walk segment with constant gains
    RESETTING = "resetting"  # inside a common reset


@dataclass
class Player:
    player_id: str
    name: str
    space_id: str
    table: SkeletonTable
    speed: float
    reconnect_token: str
    reserved_until: float
    phase: Phase = Phase.RESERVED
    connected: bool = False
    ever_connected: bool = False
    dropped_at: float | None = None
    last_seq: int = -1
    has_pose: bool = False
    phys: tuple[float, float, float] = (0.0, 0.0, 0.0)
    virt: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phys_velocity: tuple[float, float] = (0.0, 0.0)
    virt_speed: float = 0.0
    last_pose_time: float = 0.0
    pose_interval: float = 1 / 90
    rtt: float = 0.1
    last_pose_log: float = -math.inf
    target: tuple[float, float] | None = None
    segment: int = 0
    curvature: float = 0.0
    translation: float = 1.0
    segment_started: float = 0.0
    segment_distance: float = 0.0
    pending_gains: Decision | None = None
    virtual_distance: float = 0.0
    resets_triggered: int = 0
    reset_done: bool = False
    missed_reset: int | None = None
    used_nonces: set[str] = field(default_factory=set)
    destination: tuple[float, float] | None = None


@dataclass
class OpenReset:
    reset_id: int
    cause: str
    started: float
    decided: bool = False
    messages: dict[str, dict[str, Any]] = field(default_factory=dict)


class Room:
    """One game session: seats, players, segments and synchronised resets."""

    def __init__(
        self,
        room_id: str,
        *,
        method: str = "bottleneck",
        max_players: int = 4,
        target_mode: str = "client",
        params: ControllerParams | None = None,
        config: RoomConfig | None = None,
        seed: int = 0,
        now: float = 0.0,
    ) -> None:
        if method not in METHODS:
            raise RoomError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        if target_mode not in ("client", "random"):
            raise RoomError("target_mode must be 'client' or 'random'")
        if not 1 <= max_players <= 64:
            raise RoomError("max_players must be between 1 and 64")
        self.room_id = room_id
        self.method = method
        self.max_players = max_players
        self.target_mode = target_mode
        self.params = params or ControllerParams()
        self.config = config or RoomConfig()
        self.controller = MultiUserController(self.params)
        self.created = now
        self.closed = False
        self.players: dict[str, Player] = {}
        self.reset: OpenReset | None = None
        self.common_resets = 0
        # The latest common resets, for spectators: id, cause, start, end, who was missing.
        self.timeline: list[dict[str, Any]] = []
        self._next_reset = 1
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))

    # -- seats ---------------------------------------------------------------------------

    def reserve_seat(
        self,
        player_id: str,
        name: str,
        space_id: str,
        table: SkeletonTable,
        now: float,
        speed: float | None = None,
    ) -> list[Effect]:
        if self.closed:
            raise RoomError("the room is closed")
        if len(self.players) >= self.max_players:
            raise RoomError(f"the room is full ({self.max_players} players)")
        self.players[player_id] = Player(
            player_id=player_id,
            name=name,
            space_id=space_id,
            table=table,
            speed=speed or self.config.default_speed,
            reconnect_token=secrets.token_urlsafe(24),
            reserved_until=now + self.config.seat_ttl,
        )
        # Start in the middle of the room until the first pose arrives.
        cx, cy = table.space.walkable.representative_point().coords[0]
        self.players[player_id].phys = (cx, cy, 0.0)
        return [Log("seat", player_id, {"name": name, "space_id": space_id})]

    def connect(self, player_id: str, nonce: str, now: float) -> list[Effect]:
        """Redeem a seat (the shell has checked the token's signature and expiry)."""
        player = self.players.get(player_id)
        if player is None:
            raise ProtocolError(ErrorCode.BAD_TOKEN, "the seat no longer exists")
        if nonce in player.used_nonces or player.ever_connected:
            raise ProtocolError(ErrorCode.TOKEN_REUSED, "the seat token was already used")
        player.used_nonces.add(nonce)
        return self._attach(player, now, rejoin=False)

    def reconnect(self, token: str, now: float) -> tuple[str, list[Effect]]:
        for player in self.players.values():
            if player.ever_connected and secrets.compare_digest(player.reconnect_token, token):
                effects: list[Effect] = []
                if player.connected:
                    effects.append(Close(player.player_id, CloseCode.REPLACED, "replaced"))
                return player.player_id, effects + self._attach(player, now, rejoin=True)
        raise ProtocolError(ErrorCode.BAD_TOKEN, "unknown or expired reconnect token")

    def _attach(self, player: Player, now: float, *, rejoin: bool) -> list[Effect]:
        player.connected = True
        player.ever_connected = True
        player.dropped_at = None
        if player.phase is Phase.RESERVED:
            player.phase = Phase.RESETTING if self.reset else Phase.IDLE
            if self.reset and player.player_id not in self.reset.messages:
                player.reset_done = True  # seated after the reset began: nothing to turn for
        effects: list[Effect] = [
            Send((player.player_id,), self._welcome(player, now)),
            Send(self._others(player.player_id), self._player_msg("player_joined", player)),
            Log("rejoin" if rejoin else "join", player.player_id, {"name": player.name}),
        ]
        if self.reset and not player.reset_done and player.player_id in self.reset.messages:
            effects.append(Send((player.player_id,), self.reset.messages[player.player_id]))
        if player.missed_reset is not None:
            effects.append(
                Send(
                    (player.player_id,),
                    {
                        "type": "resume",
                        "reset_id": player.missed_reset,
                        "server_time": now,
                        "missing": [player.player_id],
                        "missed": True,
                    },
                )
            )
            player.missed_reset = None
        if self.target_mode == "random" and player.target is not None:
            effects.append(Send((player.player_id,), self._target_msg(player)))
        if player.phase is Phase.WALKING:
            effects.append(Send((player.player_id,), self._gains_msg(player)))
        return effects

    def disconnect(self, player_id: str, now: float) -> list[Effect]:
        player = self.players.get(player_id)
        if player is None or not player.connected:
            return []
        player.connected = False
        player.dropped_at = now
        return [Log("drop", player_id, {})]

    def leave(self, player_id: str, reason: str, now: float) -> list[Effect]:
        player = self.players.pop(player_id, None)
        if player is None:
            return []
        effects: list[Effect] = [
            Send(
                self._others(player_id),
                {"type": "player_left", "player_id": player_id, "reason": reason},
            ),
            Log("leave", player_id, {"reason": reason}),
        ]
        if player.connected:
            effects.append(Close(player_id, CloseCode.NORMAL, reason))
        return effects + self._maybe_resume(now)

    # -- messages ------------------------------------------------------------------------

    def handle(self, player_id: str, message: ClientMessage, now: float) -> list[Effect]:
        """Apply one message from a connected player."""
        player = self.players.get(player_id)
        if player is None or not player.connected:
            return []
        try:
            match message:
                case Pose():
                    return self._on_pose(player, message, now)
                case Ping(t=t, rtt=rtt):
                    if rtt is not None:
                        player.rtt = 0.8 * player.rtt + 0.2 * rtt
                    return [Send((player_id,), {"type": "pong", "t": t, "server_time": now})]
                case ResetDone(reset_id=rid):
                    return self._on_reset_done(player, rid, now)
                case Target(x=x, y=y):
                    return self._on_target(player, (x, y), now)
                case Bye():
                    return self.leave(player_id, "bye", now)
                case _:
                    return [
                        self._error(
                            player_id, ErrorCode.INVALID_MESSAGE, "hello was already accepted"
                        )
                    ]
        except ProtocolError as exc:
            return [self._error(player_id, exc.code, exc.message)]

    def _on_pose(self, player: Player, pose: Pose, now: float) -> list[Effect]:
        if pose.seq <= player.last_seq:
            raise ProtocolError(
                ErrorCode.SEQ_BACKWARDS,
                f"pose seq {pose.seq} is not after the last one ({player.last_seq})",
            )
        px, py, ph = pose.physical.x, pose.physical.y, pose.physical.heading
        clearance = player.table.space.clearance(self.params.buffer)
        if not clearance.inside(px, py):
            gap = shapely.distance(player.table.space.walkable, shapely.Point(px, py))
            if gap > self.config.pose_tolerance:
                raise ProtocolError(
                    ErrorCode.POSE_OUTSIDE_SPACE,
                    f"physical position ({px:.2f}, {py:.2f}) is {gap:.2f} m outside the space",
                )
        player.last_seq = pose.seq
        dt = now - player.last_pose_time if player.has_pose else 0.0
        vx, vy, vh = pose.virtual.x, pose.virtual.y, pose.virtual.heading
        if player.has_pose and dt > 1e-3:
            player.pose_interval = 0.9 * player.pose_interval + 0.1 * min(dt, 0.5)
            a = min(1.0, dt / 0.1)  # smooth over about 0.1 s whatever the pose rate
            ox, oy, _ = player.phys
            pvx = (px - ox) / dt
            pvy = (py - oy) / dt
            player.phys_velocity = (
                (1 - a) * player.phys_velocity[0] + a * pvx,
                (1 - a) * player.phys_velocity[1] + a * pvy,
            )
        player.phys = (px, py, ph)
        effects: list[Effect] = []
        if player.phase is Phase.RESETTING:
            pass  # virtual position stays frozen: the fairness constraint
        else:
            step = math.hypot(vx - player.virt[0], vy - player.virt[1]) if player.has_pose else 0.0
            if dt > 1e-3:
                a = min(1.0, dt / 0.1)
                player.virt_speed = (1 - a) * player.virt_speed + a * step / dt
            player.virt = (vx, vy, vh)
            player.virtual_distance += step
            if player.phase is Phase.WALKING:
                player.segment_distance += step
        player.has_pose = True
        player.last_pose_time = now
        if now - player.last_pose_log >= 1.0 / self.config.pose_log_hz:
            player.last_pose_log = now
            effects.append(
                Log(
                    "pose",
                    player.player_id,
                    {"seq": pose.seq, "physical": [px, py, ph], "virtual": list(player.virt)},
                )
            )
        if player.phase is Phase.RESETTING:
            return effects
        effects += self._check_target(player, now)
        if self.reset is None and self._due(player):
            effects += self._start_reset(player, now)
        elif player.phase is Phase.IDLE and self._starts_segment(player):
            effects += self._start_segment(player, now)
        return effects

    def _due(self, player: Player) -> bool:
        """Due now, or within the time a reset message needs to reach the player."""
        clearance = player.table.space.clearance(self.params.buffer)
        x, y, h = player.phys
        # Half the round trip for the reset to arrive, plus one pose interval of lateness.
        lead = min(0.5, player.rtt / 2 + player.pose_interval)
        ahead_x = x + player.phys_velocity[0] * lead
        ahead_y = y + player.phys_velocity[1] * lead
        return clearance.reset_due_one(x, y, h) or clearance.reset_due_one(ahead_x, ahead_y, h)

    def _starts_segment(self, player: Player) -> bool:
        if player.target is None or player.virt_speed < self.config.walking_speed:
            return False
        vx, vy, vh = player.virt
        bearing = math.atan2(player.target[1] - vy, player.target[0] - vx)
        off = abs(math.remainder(bearing - vh, 2 * math.pi))
        return off <= self.config.facing_tolerance

    def _start_segment(self, player: Player, now: float) -> list[Effect]:
        player.phase = Phase.WALKING
        player.segment += 1
        player.segment_started = now
        player.segment_distance = 0.0
        return [DecideSegment(player.player_id, player.segment, self._user_state(player))]

    def _check_target(self, player: Player, now: float) -> list[Effect]:
        if player.target is None:
            return []
        vx, vy, _ = player.virt
        if math.hypot(player.target[0] - vx, player.target[1] - vy) > self.config.target_reached:
            return []
        effects: list[Effect] = [
            Log("target_reached", player.player_id, {"target": list(player.target)})
        ]
        self._end_segment(player, now)
        player.target = None
        if self.target_mode == "random":
            player.target = self._random_target(player)
            effects.append(Send((player.player_id,), self._target_msg(player)))
            effects.append(Log("target", player.player_id, {"target": list(player.target)}))
        return effects

    def _end_segment(self, player: Player, now: float) -> None:
        """Close the current walk segment; its mean speed becomes the speed estimate."""
        if player.phase is Phase.WALKING:
            elapsed = now - player.segment_started
            if elapsed > 1.0 and player.segment_distance > 1.0:
                lo, hi = self.config.speed_limits
                player.speed = min(hi, max(lo, player.segment_distance / elapsed))
            player.phase = Phase.IDLE

    def _random_target(self, player: Player) -> tuple[float, float]:
        # OpenRDW's RandomTurn path model: 2..8 m away, -180..180 degrees off the heading.
        vx, vy, vh = player.virt
        dist = float(self._rng.uniform(2.0, 8.0))
        turn = float(self._rng.uniform(-math.pi, math.pi))
        return (vx + dist * math.cos(vh + turn), vy + dist * math.sin(vh + turn))

    def _on_target(self, player: Player, target: tuple[float, float], now: float) -> list[Effect]:
        if self.target_mode != "client":
            raise ProtocolError(ErrorCode.TARGET_NOT_ALLOWED, "this room sets targets itself")
        player.target = target
        if player.phase is Phase.WALKING:
            self._end_segment(player, now)
        return [Log("target", player.player_id, {"target": list(target)})]

    # -- common resets -------------------------------------------------------------------

    def _start_reset(self, cause: Player, now: float) -> list[Effect]:
        rid = self._next_reset
        self._next_reset += 1
        self.reset = OpenReset(rid, cause.player_id, now)
        self.timeline.append(
            {
                "reset_id": rid,
                "cause": cause.player_id,
                "reason": "boundary",
                "started": now,
                "resumed": None,
                "missing": [],
            }
        )
        del self.timeline[:-50]
        cause.resets_triggered += 1
        for p in self.players.values():
            if p.phase is not Phase.RESERVED:
                self._end_segment(p, now)
                p.phase = Phase.RESETTING
            p.reset_done = False
        users = tuple(self._user_state(p) for p in self.players.values())
        return [
            Log(
                "reset_triggered", cause.player_id, {"reset_id": rid, "physical": list(cause.phys)}
            ),
            DecideReset(rid, users),
        ]

    def apply_reset_decisions(
        self, reset_id: int, decisions: Sequence[Decision], now: float
    ) -> list[Effect]:
        if self.reset is None or self.reset.reset_id != reset_id or self.reset.decided:
            return []
        self.reset.decided = True
        effects: list[Effect] = []
        cause = {"player_id": self.reset.cause, "reason": "boundary"}
        for d in decisions:
            player = self.players.get(d.user_id)
            if player is None:
                continue
            player.pending_gains = d
            player.destination = d.destination
            heading = d.reset_heading if d.reset_heading is not None else player.phys[2]
            msg = {
                "type": "reset",
                "reset_id": reset_id,
                "heading": heading,
                "position": {"x": player.phys[0], "y": player.phys[1]},
                "cause": cause,
                "server_time": now,
            }
            self.reset.messages[d.user_id] = msg
            effects.append(Log("decision", d.user_id, _decision_data(reset_id, d)))
        # One fan-out after every decision is ready, so all players hear it together.
        effects += [Send((pid,), m) for pid, m in self.reset.messages.items()]
        effects.append(Log("reset", self.reset.cause, {"reset_id": reset_id}))
        return effects

    def _on_reset_done(self, player: Player, reset_id: int, now: float) -> list[Effect]:
        if self.reset is None or self.reset.reset_id != reset_id:
            raise ProtocolError(ErrorCode.UNKNOWN_RESET, f"reset {reset_id} is not open")
        player.reset_done = True
        done = Log("reset_done", player.player_id, {"reset_id": reset_id})
        return [done, *self._maybe_resume(now)]

    def _maybe_resume(self, now: float, *, timed_out: bool = False) -> list[Effect]:
        if self.reset is None or not self.reset.decided:
            return []
        waiting = [
            p for p in self.players.values() if p.phase is Phase.RESETTING and not p.reset_done
        ]
        if waiting and not timed_out:
            return []
        reset = self.reset
        self.reset = None
        self.common_resets += 1
        missing = [p.player_id for p in waiting]
        for entry in self.timeline:
            if entry["reset_id"] == reset.reset_id:
                entry["resumed"] = now
                entry["missing"] = missing
        effects: list[Effect] = [
            Send(
                tuple(self.players),
                {
                    "type": "resume",
                    "reset_id": reset.reset_id,
                    "server_time": now,
                    "missing": missing,
                },
            ),
            Log("resume", None, {"reset_id": reset.reset_id, "missing": missing}),
        ]
        for p in self.players.values():
            if p.phase is not Phase.RESETTING:
                continue
            if not p.reset_done:
                p.missed_reset = reset.reset_id if not p.connected else None
            d = p.pending_gains
            p.pending_gains = None
            p.phase = Phase.WALKING
            p.segment += 1
            p.segment_started = now
            p.segment_distance = 0.0
            p.curvature = d.curvature if d else 0.0
            p.translation = d.translation_gain if d else 1.0
            effects.append(Send((p.player_id,), self._gains_msg(p)))
            effects.append(Log("gains", p.player_id, self._gains_msg(p)))
        return effects

    def apply_segment_decision(
        self, player_id: str, segment: int, decision: Decision, now: float
    ) -> list[Effect]:
        player = self.players.get(player_id)
        if player is None or player.segment != segment or player.phase is not Phase.WALKING:
            return []  # superseded by a reset or a new target while it was computed
        player.curvature = decision.curvature
        player.translation = decision.translation_gain
        player.destination = decision.destination
        msg = self._gains_msg(player)
        return [Send((player_id,), msg), Log("gains", player_id, msg)]

    # -- time ----------------------------------------------------------------------------

    def tick(self, now: float) -> list[Effect]:
        """Expire seats and dropped players, and time out a reset that cannot finish."""
        effects: list[Effect] = []
        for p in list(self.players.values()):
            if p.phase is Phase.RESERVED and not p.ever_connected and now > p.reserved_until:
                effects += self.leave(p.player_id, "seat_expired", now)
            elif (
                not p.connected
                and p.dropped_at is not None
                and now - p.dropped_at > self.config.reconnect_grace
            ):
                effects += self.leave(p.player_id, "timeout", now)
        if self.reset and now - self.reset.started > self.config.reset_timeout:
            effects += self._maybe_resume(now, timed_out=True)
        return effects

    def close(self, now: float, reason: str = "room_closed") -> list[Effect]:
        self.closed = True
        effects: list[Effect] = [Log("room_closed", None, {"reason": reason})]
        for pid, p in self.players.items():
            if p.connected:
                effects.append(Send((pid,), error(ErrorCode.ROOM_CLOSED, "the room was closed")))
                effects.append(Close(pid, CloseCode.ROOM_CLOSED, reason))
        return effects

    # -- views ---------------------------------------------------------------------------

    def _user_state(self, p: Player) -> UserState:
        remaining = math.inf
        if p.target is not None:
            remaining = math.hypot(p.target[0] - p.virt[0], p.target[1] - p.virt[1])
        x, y, h = p.phys
        return UserState(
            user_id=p.player_id,
            table=p.table,
            x=x,
            y=y,
            heading=h,
            speed=p.speed,
            remaining_distance=remaining,
        )

    def _others(self, player_id: str) -> tuple[str, ...]:
        return tuple(pid for pid in self.players if pid != player_id)

    def _error(self, player_id: str, code: ErrorCode, message: str) -> Effect:
        return Send((player_id,), error(code, message))

    def _gains_msg(self, p: Player) -> dict[str, Any]:
        return {
            "type": "gains",
            "segment": p.segment,
            "curvature": p.curvature,
            "translation": p.translation,
            "rotation": 1.0,
        }

    def _target_msg(self, p: Player) -> dict[str, Any]:
        assert p.target is not None
        return {"type": "target", "x": p.target[0], "y": p.target[1]}

    def _player_msg(self, kind: str, p: Player) -> dict[str, Any]:
        return {"type": kind, "player_id": p.player_id, "name": p.name}

    def _welcome(self, p: Player, now: float) -> dict[str, Any]:
        space = p.table.space
        return {
            "type": "welcome",
            "protocol": PROTOCOL_VERSION,
            "room_id": self.room_id,
            "player_id": p.player_id,
            "reconnect_token": p.reconnect_token,
            "space": {"id": p.space_id, **space.to_dict()},
            "params": params_dict(self.params),
            "method": self.method,
            "target_mode": self.target_mode,
            "server_time": now,
            "players": [
                {"player_id": o.player_id, "name": o.name, "connected": o.connected}
                for o in self.players.values()
            ],
            "reset_open": self.reset.reset_id if self.reset else None,
            "segment": p.segment,
        }

    def snapshot(self) -> dict[str, Any]:
        return {
            "id": self.room_id,
            "method": self.method,
            "max_players": self.max_players,
            "target_mode": self.target_mode,
            "params": params_dict(self.params),
            "state": "closed" if self.closed else "live",
            "common_resets": self.common_resets,
            "reset_open": self.reset.reset_id if self.reset else None,
            "timeline": [dict(e) for e in self.timeline],
            "players": [
                {
                    "player_id": p.player_id,
                    "name": p.name,
                    "space_id": p.space_id,
                    "phase": p.phase.value,
                    "connected": p.connected,
                    "speed": p.speed,
                    "physical": list(p.phys),
                    "virtual": list(p.virt),
                    "target": list(p.target) if p.target else None,
                    "gains": {"curvature": p.curvature, "translation": p.translation},
                    "destination": list(p.destination) if p.destination else None,
                    "virtual_distance": p.virtual_distance,
                    "resets_triggered": p.resets_triggered,
                    "mean_distance_between_resets": (
                        p.virtual_distance / self.common_resets if self.common_resets else None
                    ),
                }
                for p in self.players.values()
            ],
        }


def params_dict(p: ControllerParams) -> dict[str, Any]:
    return {
        "k": p.k,
        "delta": p.delta,
        "orientations": p.orientations,
        "min_radius": p.min_radius,
        "gain_t_min": p.gain_t_min,
        "gain_t_max": p.gain_t_max,
        "buffer": p.buffer,
        "reach_solver": p.reach_solver,
        "segment_policy": p.segment_policy,
    }


def _decision_data(reset_id: int, d: Decision) -> dict[str, Any]:
    def finite(v: float) -> float | None:
        return v if math.isfinite(v) else None

    return {
        "reset_id": reset_id,
        "role": d.role.value,
        "heading": d.reset_heading,
        "curvature": d.curvature,
        "translation": d.translation_gain,
        "walk_time": finite(d.walk_time),
        "destination": list(d.destination) if d.destination else None,
        "bottleneck_time": finite(d.bottleneck_time),
    }
