"""The published WebSocket contract: JSON Schemas generated from the server's own models,
committed under docs/schema, served by the service, and obeyed by what it sends."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from server.room.schema import client_schema, server_schema
from tests.live_server import live_server
from tests.wsclient import http

DOCS = Path(__file__).resolve().parent.parent / "docs" / "schema"


@pytest.mark.parametrize("side", ["client", "server"])
def test_the_committed_schema_is_the_generated_one(side: str) -> None:
    generated = client_schema() if side == "client" else server_schema()
    committed = json.loads((DOCS / f"{side}.schema.json").read_text())
    assert committed == generated, "run `fairwalk schema` and commit docs/schema"
    jsonschema.Draft202012Validator.check_schema(generated)


def test_the_service_serves_the_schemas(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        for side in ("client", "server"):
            status, body = http("GET", f"{server.http}/v1/protocol/{side}.schema.json")
            assert status == 200 and body["title"].endswith(f"{side} frames")


def test_client_frames_are_checked_by_the_schema() -> None:
    check = jsonschema.Draft202012Validator(client_schema())
    pose = {
        "type": "pose",
        "seq": 1,
        "t": 0.0,
        "physical": {"x": 1.0, "y": 2.0, "heading": 0.5},
        "virtual": {"x": 3.0, "y": 4.0, "heading": 0.5},
        "head": {"position": [0, 1.7, 0], "orientation": [0, 0, 0, 1]},
    }
    assert check.is_valid(pose)
    assert check.is_valid({"type": "set_props", "props": {"door": "open"}, "expect": 3})
    assert not check.is_valid({**pose, "seq": -1})
    assert not check.is_valid({"type": "teleport"})
    assert not check.is_valid({"type": "event", "name": ""})


def validate_server_frames(frames: list[str]) -> set[str]:
    """Check every frame against the server schema; returns the types seen."""
    check = jsonschema.Draft202012Validator(server_schema())
    seen = set()
    for raw in frames:
        frame = json.loads(raw)
        errors = sorted(check.iter_errors(frame), key=str)
        assert not errors, (frame["type"], errors[0].message)
        seen.add(frame["type"])
    return seen


def test_openapi_names_the_response_types(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        api = http("GET", f"{server.http}/openapi.json")[1]

    def response(path: str, method: str, status: str) -> str:
        content = api["paths"][path][method]["responses"][status]["content"]
        return json.dumps(content["application/json"]["schema"])

    assert "RoomSummary" in response("/v1/rooms", "get", "200")
    assert "SeatOut" in response("/v1/rooms/{room_id}/seats", "post", "201")
    assert "Health" in response("/healthz", "get", "200")
    assert "SpaceOut" in response("/v1/spaces", "post", "201")
    assert "SpaceDetail" in response("/v1/spaces/{space_id}", "get", "200")
    assert "Validation" in response("/v1/spaces/validate", "post", "200")
    assert "RoomView" in response("/v1/rooms/{room_id}", "get", "200")
    assert "RoomView" in response("/v1/rooms", "post", "201")
    seat = api["components"]["schemas"]["SeatOut"]["properties"]
    assert seat["ws_url"]["examples"] and seat["expires_in"]["description"]
