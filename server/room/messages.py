"""What the server sends, as typed models: one class per message ``type``.

The room builds these; the shell serialises them with :func:`encode`. The published
schema is generated from the same models, so code and schema cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from server.errors import ErrorCode


class _Out(BaseModel):
    # Fields with defaults are always sent: the published schema says they are required.
    model_config = ConfigDict(frozen=True, json_schema_serialization_defaults_required=True)


class XY(_Out):
    x: float
    y: float


class PlayerInfo(_Out):
    player_id: str
    name: str
    connected: bool


class Avatar(_Out):
    """A head or hand in the game's 3D frame, as the player sent it."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


class HandPose(Avatar):
    side: Literal["left", "right"]


class Pose2D(_Out):
    x: float
    y: float
    heading: float


class WorldPlayer(_Out):
    """Another player as the shared world shows them: virtual state only (a player's
    physical pose and room describe someone's home and are never relayed)."""

    player_id: str
    name: str
    connected: bool
    phase: Literal["idle", "walking", "resetting"]
    seq: int
    virtual: Pose2D
    head: Avatar | None = None
    hands: list[HandPose] | None = None


class PropsState(_Out):
    version: int
    values: dict[str, Any]


class Welcome(_Out):
    type: Literal["welcome"] = "welcome"
    protocol: int
    room_id: str
    player_id: str
    reconnect_token: str
    space: dict[str, Any]  # {"id", "name", "boundary", "obstacles"}
    params: dict[str, Any]
    method: str
    target_mode: str
    server_time: float
    players: list[PlayerInfo]
    reset_open: int | None
    segment: int
    world: list[WorldPlayer]
    props: PropsState


class PlayerJoined(_Out):
    type: Literal["player_joined"] = "player_joined"
    player_id: str
    name: str


class PlayerLeft(_Out):
    type: Literal["player_left"] = "player_left"
    player_id: str
    reason: str


class Gains(_Out):
    type: Literal["gains"] = "gains"
    segment: int
    curvature: float
    translation: float
    rotation: float = 1.0


class Target(_Out):
    type: Literal["target"] = "target"
    x: float
    y: float


class ResetCause(_Out):
    player_id: str
    reason: Literal["boundary"] = "boundary"


class Reset(_Out):
    type: Literal["reset"] = "reset"
    reset_id: int
    heading: float
    # The virtual heading to walk off with: toward the player's target, so a turn that
    # was under way is folded into the reset (the authors' SeparateSpace_Resetter).
    virtual_heading: float
    position: XY
    cause: ResetCause
    server_time: float


class Resume(_Out):
    type: Literal["resume"] = "resume"
    reset_id: int
    server_time: float
    missing: list[str]
    missed: bool = False
    # With ``missed``: the virtual heading the player left the reset with (they may never
    # have seen the reset's ``virtual_heading``).
    virtual_heading: float | None = None


class Pong(_Out):
    type: Literal["pong"] = "pong"
    t: float
    server_time: float


class World(_Out):
    """The other players, ``sync_hz`` times a second while anything changes."""

    type: Literal["world"] = "world"
    server_time: float
    players: list[WorldPlayer]


class GameEvent(_Out):
    type: Literal["event"] = "event"
    name: str
    data: Any
    sender: str
    server_time: float


class Props(_Out):
    """The shared room properties after a change (or, to a refused writer, as they are)."""

    type: Literal["props"] = "props"
    version: int
    values: dict[str, Any]
    changed: dict[str, Any]
    by: str | None


class Error(_Out):
    type: Literal["error"] = "error"
    code: ErrorCode
    message: str


@dataclass(frozen=True)
class Encoded:
    """A message a fast path has encoded already (the world relay: sync_hz frames a second
    per player). ``model`` is the class whose schema the text follows; a test checks the
    fast path against encoding that model."""

    model: type[_Out]
    text: str


# Every message model the server sends (the published schema is made from this union).
ModelMessage = (
    Welcome
    | PlayerJoined
    | PlayerLeft
    | Gains
    | Target
    | Reset
    | Resume
    | Pong
    | World
    | GameEvent
    | Props
    | Error
)
ServerMessage = ModelMessage | Encoded


def encode(message: ServerMessage) -> str:
    """The text of a WebSocket frame for ``message``."""
    if isinstance(message, Encoded):
        return message.text
    return message.model_dump_json()
