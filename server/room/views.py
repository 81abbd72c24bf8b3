"""What a room shows: the messages that describe it, and its snapshot for the API."""

from __future__ import annotations

import math
from typing import Any

from rdw_core.controller import Decision
from rdw_core.params import ControllerParams
from server.room import world
from server.room.messages import Gains, PlayerInfo, PlayerJoined, Target, Welcome
from server.room.protocol import PROTOCOL_VERSION
from server.room.state import Player, RoomState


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


def gains(p: Player) -> Gains:
    s = p.segment
    return Gains(
        segment=s.number, curvature=s.curvature, translation=s.translation, rotation=s.rotation
    )


def target(p: Player) -> Target:
    assert p.target is not None
    return Target(x=p.target[0], y=p.target[1])


def player_joined(p: Player) -> PlayerJoined:
    return PlayerJoined(player_id=p.player_id, name=p.name)


def welcome(room: RoomState, p: Player, now: float) -> Welcome:
    return Welcome(
        protocol=PROTOCOL_VERSION,
        room_id=room.room_id,
        player_id=p.player_id,
        reconnect_token=p.reconnect_token,
        space={"id": p.space_id, **p.table.space.to_dict()},
        params=params_dict(room.params),
        method=room.method.name,
        target_mode=room.target_mode,
        server_time=now,
        players=[
            PlayerInfo(player_id=o.player_id, name=o.name, connected=o.connected)
            for o in room.players.values()
        ],
        reset_open=room.reset.reset_id if room.reset else None,
        segment=p.segment.number,
        world=world.others(room, p.player_id),
        props=world.props_state(room),
    )


def snapshot(room: RoomState) -> dict[str, Any]:
    return {
        "id": room.room_id,
        "method": room.method.name,
        "max_players": room.max_players,
        "target_mode": room.target_mode,
        "params": params_dict(room.params),
        "state": "closed" if room.closed else "live",
        "common_resets": room.common_resets,
        "reset_open": room.reset.reset_id if room.reset else None,
        "timeline": [dict(e) for e in room.timeline],
        "props": {"version": room.props_version, "values": dict(room.props)},
        "players": [_player(room, p) for p in room.players.values()],
    }


def _player(room: RoomState, p: Player) -> dict[str, Any]:
    m, s = p.motion, p.segment
    return {
        "player_id": p.player_id,
        "name": p.name,
        "space_id": p.space_id,
        "phase": p.phase.value if p.seated else "reserved",
        "connected": p.connected,
        "speed": m.speed,
        "physical": list(m.phys),
        "virtual": list(m.virt),
        "target": list(p.target) if p.target else None,
        "gains": {"curvature": s.curvature, "translation": s.translation},
        "destination": list(s.destination) if s.destination else None,
        "virtual_distance": p.virtual_distance,
        "resets_triggered": p.resets_triggered,
        "mean_distance_between_resets": (
            p.virtual_distance / room.common_resets if room.common_resets else None
        ),
    }


def decision_data(reset_id: int, d: Decision) -> dict[str, Any]:
    """A controller decision as the event log keeps it."""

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
