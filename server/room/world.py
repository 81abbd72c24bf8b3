"""The shared world, as a room server relays it (Photon, Colyseus): the other players'
virtual poses and avatars, game events, and shared room properties.

Only virtual state leaves a player: the physical pose and the room layout describe
someone's home and stay on the server.
"""

from __future__ import annotations

from typing import Any

import orjson

from server.errors import ErrorCode, ProtocolError
from server.room.effects import Effect, Log, Send
from server.room.messages import (
    Avatar,
    Encoded,
    Error,
    GameEvent,
    HandPose,
    Pose2D,
    Props,
    PropsState,
    World,
    WorldPlayer,
)
from server.room.protocol import MAX_PROPS, Event, SetProps
from server.room.state import Player, RoomState


def entry(p: Player) -> WorldPlayer:
    """What the others see of ``p`` (the model; :func:`_entry_json` is its fast twin)."""
    x, y, h = p.motion.virt
    return WorldPlayer(
        player_id=p.player_id,
        name=p.name,
        connected=p.connected,
        phase=p.phase.value,
        seq=p.motion.seq,
        virtual=Pose2D(x=x, y=y, heading=h),
        head=None
        if p.head is None
        else Avatar(position=p.head.position, orientation=p.head.orientation),
        hands=None
        if not p.hands
        else [
            HandPose(side=h.side, position=h.position, orientation=h.orientation) for h in p.hands
        ],
    )


def _entry_json(p: Player) -> bytes:
    """:func:`entry` encoded straight from the room's checked state with orjson: the relay
    runs sync_hz times a second for every player (tests hold it equal to the model)."""
    x, y, h = p.motion.virt
    head = p.head
    return orjson.dumps(
        {
            "player_id": p.player_id,
            "name": p.name,
            "connected": p.connected,
            "phase": p.phase.value,
            "seq": p.motion.seq,
            "virtual": {"x": x, "y": y, "heading": h},
            "head": None
            if head is None
            else {"position": head.position, "orientation": head.orientation},
            "hands": None
            if not p.hands
            else [
                {"position": h.position, "orientation": h.orientation, "side": h.side}
                for h in p.hands
            ],
        }
    )


def others(room: RoomState, player_id: str) -> list[WorldPlayer]:
    """The world as ``player_id`` sees it: every other seated player with a pose."""
    return [
        entry(p)
        for p in room.players.values()
        if p.player_id != player_id and p.seated and p.motion.has_pose
    ]


def props_state(room: RoomState) -> PropsState:
    return PropsState(version=room.props_version, values=dict(room.props))


def sync(room: RoomState, now: float) -> list[Effect]:
    """A ``world`` snapshot to each connected player, at most ``sync_hz`` a second and only
    when something changed since the last one."""
    if now < room.next_sync:
        return []
    room.next_sync = max(room.next_sync + 1.0 / room.config.sync_hz, now)
    visible = [p for p in room.players.values() if p.seated and p.motion.has_pose]
    shown = tuple((p.player_id, p.motion.seq, p.connected, p.phase) for p in visible)
    if shown == room.last_synced:
        return []
    room.last_synced = shown
    entries = [(p.player_id, _entry_json(p)) for p in visible]
    head = b'{"type":"world","server_time":' + orjson.dumps(now) + b',"players":['
    effects: list[Effect] = []
    for pid, p in room.players.items():
        if p.connected:
            seen = b",".join(e for other, e in entries if other != pid)
            text = (head + seen + b"]}").decode()
            effects.append(Send((pid,), Encoded(World, text)))
    return effects


def _spend_relay_token(room: RoomState, player: Player, now: float, what: str) -> None:
    """Events and property changes share one budget (a token bucket, bursts of twice the
    rate): each is relayed to every other player, so a cheap message must not become a
    flood for them (a 40-byte change re-sends all 16 KiB of the properties)."""
    cfg = room.config
    burst = 2 * cfg.event_rate
    player.event_tokens = min(
        burst, player.event_tokens + (now - player.event_refilled) * cfg.event_rate
    )
    player.event_refilled = now
    if player.event_tokens < 1:
        raise ProtocolError(
            ErrorCode.EVENT_RATE_LIMITED,
            f"over {cfg.event_rate:g} events and property changes a second; {what} was not sent",
        )
    player.event_tokens -= 1


def on_event(room: RoomState, player: Player, event: Event, now: float) -> list[Effect]:
    _spend_relay_token(room, player, now, f"event {event.name!r}")
    if event.to is not None:
        addressee = room.players.get(event.to)
        if event.to == player.player_id or addressee is None or not addressee.connected:
            raise ProtocolError(
                ErrorCode.UNKNOWN_PLAYER, f"no other connected player {event.to!r} here"
            )
        to: tuple[str, ...] = (event.to,)
    else:
        to = room.others(player.player_id)
    relayed = GameEvent(name=event.name, data=event.data, sender=player.player_id, server_time=now)
    logged = {"name": event.name, "data": event.data, "to": event.to}
    return [Send(to, relayed), Log("event", player.player_id, logged)]


def on_set_props(room: RoomState, player: Player, change: SetProps, now: float) -> list[Effect]:
    """Compare-and-set: refused (with the current properties) when ``expect`` is stale. A
    change that changes nothing is answered to its sender alone, at the same version."""
    pid = player.player_id
    if change.expect is not None and change.expect != room.props_version:
        return [Send((pid,), _conflict(room, change.expect)), Send((pid,), _current(room))]
    _spend_relay_token(room, player, now, "the property change")
    values = {**room.props, **change.props}
    values = {k: v for k, v in values.items() if v is not None}
    encoded = orjson.dumps(values, option=orjson.OPT_SORT_KEYS)
    # Compared as JSON, not as Python values, where true == 1 == 1.0.
    if encoded == orjson.dumps(room.props, option=orjson.OPT_SORT_KEYS):
        return [Send((pid,), _current(room))]
    size = len(encoded)
    if size > MAX_PROPS:
        raise ProtocolError(
            ErrorCode.PROPS_TOO_LARGE,
            f"the properties would be {size} bytes of JSON; at most {MAX_PROPS}",
        )
    # What changed: a key set to what it was, or removed that was never there, is not.
    changed = {k: v for k, v in change.props.items() if _differs(room.props, k, v)}
    room.props = values
    room.props_version += 1
    message = Props(version=room.props_version, values=values, changed=changed, by=pid)
    logged: dict[str, Any] = {"version": room.props_version, "changed": changed}
    return [Send(tuple(room.players), message), Log("props", pid, logged)]


def _differs(props: dict[str, Any], key: str, value: Any) -> bool:
    """Whether setting ``key`` to ``value`` (None: removing it) changes ``props``, compared
    as JSON as the whole is."""
    if value is None:
        return key in props
    if key not in props:
        return True
    sort = orjson.OPT_SORT_KEYS
    return orjson.dumps(props[key], option=sort) != orjson.dumps(value, option=sort)


def _current(room: RoomState) -> Props:
    """The properties as they stand, for the writer alone (``by`` null)."""
    return Props(version=room.props_version, values=dict(room.props), changed={}, by=None)


def _conflict(room: RoomState, expected: int) -> Error:
    return Error(
        code=ErrorCode.PROPS_CONFLICT,
        message=f"the properties are at version {room.props_version}, not {expected}: "
        "read the props that follow and try again",
    )
