"""The wire protocol's JSON Schemas, generated from the models the server itself uses
(:mod:`server.room.protocol` for what clients send, :mod:`server.room.messages` for what
the server sends), so the published contract and the code cannot disagree.

``fairwalk schema`` writes them into docs/schema; a test keeps the committed copies equal
to what the code generates, and the service serves them under ``/v1/protocol/``.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, TypeAdapter

from server.room.messages import ModelMessage
from server.room.protocol import CLIENT_MESSAGE, PROTOCOL_VERSION

ServerFrame = Annotated[ModelMessage, Field(discriminator="type")]
SERVER_FRAME: TypeAdapter[ServerFrame] = TypeAdapter(ServerFrame)
DIALECT = "https://json-schema.org/draft/2020-12/schema"


def client_schema() -> dict[str, Any]:
    """Every frame a client may send (``hello``, ``pose``, ...), one of them by ``type``."""
    return _document("client", CLIENT_MESSAGE.json_schema())


def server_schema() -> dict[str, Any]:
    """Every frame the server sends, one of them by ``type``."""
    return _document("server", SERVER_FRAME.json_schema(mode="serialization"))


def _document(side: str, schema: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": DIALECT,
        "$id": f"https://fairwalk.example/protocol/v{PROTOCOL_VERSION}/{side}.schema.json",
        "title": f"FairWalk protocol {PROTOCOL_VERSION}: {side} frames",
        **schema,
    }
