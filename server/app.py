"""HTTP and WebSocket routes (FastAPI). Everything stateful lives in :class:`Service`."""

from __future__ import annotations

import asyncio
import csv
import io
import math
import secrets
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

import orjson
from fastapi import Body, Depends, FastAPI, Header, HTTPException, Query, Request, WebSocket
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse, PlainTextResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from server.decisions import METHODS
from server.room import RoomError, params_dict
from server.service import Service, build_space
from server.settings import Settings

STATIC = Path(__file__).parent / "static"


class RoomIn(BaseModel):
    method: str = "bottleneck"
    max_players: Annotated[int, Field(ge=1, le=16)] = 4
    target_mode: Literal["client", "random"] = "client"
    params: dict[str, Any] = Field(default_factory=dict)


class SeatIn(BaseModel):
    name: Annotated[str, Field(min_length=1, max_length=64)]
    space_id: Annotated[str, Field(min_length=1, max_length=64)]
    speed: Annotated[float, Field(ge=0.2, le=3.0)] | None = None


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    service = Service(settings)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await service.start()
        try:
            yield
        finally:
            await service.stop()

    app = FastAPI(
        title="FairWalk",
        version="0.1.0",
        lifespan=lifespan,
        description="Multi-user redirected walking for players in separate rooms.",
    )
    app.state.service = service
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["*"],
            allow_headers=["*"],
        )

    def admin(authorization: Annotated[str | None, Header()] = None) -> None:
        if settings.admin_token is None:
            return
        if authorization is None or not secrets.compare_digest(
            authorization, f"Bearer {settings.admin_token}"
        ):
            raise HTTPException(401, "this needs the admin token (Authorization: Bearer ...)")

    # -- health and metrics --------------------------------------------------------------

    @app.get("/healthz")
    async def healthz() -> dict[str, Any]:
        return {
            "status": "ok",
            "rooms": len(service.rooms),
            "interrupted_at_start": service.interrupted_at_start,
        }

    @app.get("/metrics", response_class=PlainTextResponse)
    async def metrics() -> str:
        players = sum(len(r.room.players) for r in service.rooms.values())
        connected = sum(len(r.conns) for r in service.rooms.values())
        return service.metrics.render(len(service.rooms), players, connected)

    # -- spaces --------------------------------------------------------------------------

    @app.post("/v1/spaces", status_code=201)
    async def create_space(body: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
        params = ControllerParams()
        try:
            space = build_space(body, params)
        except RdwError as exc:
            raise HTTPException(422, str(exc)) from None
        t0 = time.perf_counter()
        table = await asyncio.to_thread(SkeletonTable.build, space, params)
        build_ms = (time.perf_counter() - t0) * 1e3
        space_id = "sp_" + secrets.token_hex(6)
        info = {
            "area": space.area,
            "vertices": len(space.boundary),
            "obstacle_count": len(space.obstacles),
            "table": {
                "cells": len(table),
                "orientations": params.orientations,
                "build_ms": round(build_ms, 2),
            },
        }
        service.tables[table.key] = table
        await asyncio.wrap_future(
            service.store.put_space(
                space_id,
                space.name,
                space.to_dict(),
                table.to_bytes(),
                table.key,
                info,
                time.time(),
            )
        )
        return {"id": space_id, "name": space.name, **info}

    @app.post("/v1/spaces/validate")
    async def validate_space(body: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
        """Check a layout and preview its skeleton scores without storing anything."""
        params = ControllerParams()
        try:
            space = build_space(body, params)
        except RdwError as exc:
            return {"valid": False, "error": str(exc)}
        table = await asyncio.to_thread(SkeletonTable.build, space, params)
        return {
            "valid": True,
            "area": space.area,
            "boundary": space.boundary.tolist(),
            "obstacles": [o.tolist() for o in space.obstacles],
            "skeleton": {
                "positions": table.positions.tolist(),
                "escapability": _finite(table.escapability.tolist()),
                "safety": _finite(table.safety.tolist()),
            },
        }

    @app.get("/v1/spaces")
    async def list_spaces() -> list[dict[str, Any]]:
        return await asyncio.to_thread(service.store.spaces)

    @app.get("/v1/spaces/{space_id}")
    async def get_space(space_id: str) -> dict[str, Any]:
        row = await asyncio.to_thread(service.store.space, space_id)
        if row is None:
            raise HTTPException(404, f"no space {space_id}")
        out = {"id": row["id"], "name": row["name"], **row["layout"], **row["info"]}
        table = service.tables.get(row["table_key"])
        if table is not None:
            out["skeleton"] = {
                "positions": table.positions.tolist(),
                "escapability": _finite(table.escapability.tolist()),
                "safety": _finite(table.safety.tolist()),
            }
        return out

    @app.delete("/v1/spaces/{space_id}", status_code=204, dependencies=[Depends(admin)])
    async def delete_space(space_id: str) -> Response:
        if await asyncio.to_thread(service.store.space, space_id) is None:
            raise HTTPException(404, f"no space {space_id}")
        if service.space_in_use(space_id):
            raise HTTPException(409, f"space {space_id} is used by a live room")
        await asyncio.wrap_future(service.store.delete_space(space_id))
        return Response(status_code=204)

    # -- rooms ---------------------------------------------------------------------------

    @app.post("/v1/rooms", status_code=201)
    async def create_room(body: RoomIn) -> dict[str, Any]:
        if body.method not in METHODS:
            raise HTTPException(
                422, f"unknown method {body.method!r}; the service runs {', '.join(METHODS)}"
            )
        try:
            params = ControllerParams(**body.params)
        except (RdwError, TypeError) as exc:
            raise HTTPException(422, f"bad params: {exc}") from None
        config = {
            "method": body.method,
            "max_players": body.max_players,
            "target_mode": body.target_mode,
            "params": params_dict(params),
        }
        live = service.create_room(
            method=body.method,
            max_players=body.max_players,
            target_mode=body.target_mode,
            params=params,
            config=config,
        )
        return live.room.snapshot()

    @app.get("/v1/rooms")
    async def list_rooms() -> list[dict[str, Any]]:
        stored = await asyncio.to_thread(service.store.rooms)
        out = []
        for row in stored:
            live = service.rooms.get(row["id"])
            if live is not None:
                snap = live.room.snapshot()
                out.append({**snap, "players": len(snap["players"])})
            else:
                out.append(
                    {
                        "id": row["id"],
                        "method": row["method"],
                        "state": row["state"],
                        "players": 0,
                        "common_resets": None,
                    }
                )
        return out

    @app.get("/v1/rooms/{room_id}")
    async def get_room(room_id: str) -> dict[str, Any]:
        live = service.rooms.get(room_id)
        if live is not None:
            snapshot: dict[str, Any] = _finite(live.room.snapshot())
            return snapshot
        row = await asyncio.to_thread(service.store.room, room_id)
        if row is None:
            raise HTTPException(404, f"no room {room_id}")
        return row

    @app.post("/v1/rooms/{room_id}/seats", status_code=201)
    async def reserve_seat(room_id: str, body: SeatIn, request: Request) -> dict[str, Any]:
        live = service.rooms.get(room_id)
        if live is None:
            raise HTTPException(404, f"no live room {room_id}")
        try:
            table = await asyncio.to_thread(service.table_for, body.space_id, live.room.params)
        except KeyError:
            raise HTTPException(404, f"no space {body.space_id}") from None
        except RdwError as exc:
            raise HTTPException(
                422, f"space {body.space_id} does not fit this room: {exc}"
            ) from None
        player_id = "pl_" + secrets.token_hex(6)
        now = service.now()
        try:
            effects = live.room.reserve_seat(
                player_id, body.name, body.space_id, table, now, body.speed
            )
        except RoomError as exc:
            raise HTTPException(409, str(exc)) from None
        service.dispatch(live, effects)
        token = service.signer.issue(room_id, player_id, now + settings.seat_ttl)
        base = settings.public_url or str(request.base_url)
        ws_base = base.replace("https://", "wss://").replace("http://", "ws://").rstrip("/")
        return {
            "player_id": player_id,
            "seat_token": token,
            "ws_url": f"{ws_base}/v1/rooms/{room_id}/ws",
            "expires_in": settings.seat_ttl,
        }

    @app.delete("/v1/rooms/{room_id}", status_code=204, dependencies=[Depends(admin)])
    async def delete_room(room_id: str) -> Response:
        if room_id not in service.rooms:
            raise HTTPException(404, f"no live room {room_id}")
        service.close_room(room_id)
        return Response(status_code=204)

    @app.get("/v1/rooms/{room_id}/events")
    async def room_events(
        room_id: str, format: Literal["jsonl", "csv"] = Query("jsonl")
    ) -> Response:
        if (
            room_id not in service.rooms
            and await asyncio.to_thread(service.store.room, room_id) is None
        ):
            raise HTTPException(404, f"no room {room_id}")
        await asyncio.to_thread(service.store.flush)
        events = await asyncio.to_thread(lambda: list(service.store.events(room_id)))
        if format == "csv":
            return StreamingResponse(_csv(events), media_type="text/csv")
        body = b"".join(orjson.dumps(e) + b"\n" for e in events)
        return Response(body, media_type="application/x-ndjson")

    @app.websocket("/v1/rooms/{room_id}/ws")
    async def player_socket(websocket: WebSocket, room_id: str) -> None:
        await service.session(websocket, room_id)

    @app.websocket("/v1/rooms/{room_id}/spectate")
    async def spectator_socket(websocket: WebSocket, room_id: str) -> None:
        await service.spectate(websocket, room_id)

    # -- pages (plain ES modules, no build step) ----------------------------------------

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        return FileResponse(STATIC / "dashboard.html")

    @app.get("/spaces/new", include_in_schema=False)
    async def editor() -> FileResponse:
        return FileResponse(STATIC / "editor.html")

    @app.get("/play", include_in_schema=False)
    async def play() -> FileResponse:
        return FileResponse(STATIC / "play.html")

    return app


def _csv(events: list[dict[str, Any]]) -> Iterator[str]:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["seq", "t", "kind", "player_id", "data"])
    for e in events:
        writer.writerow(
            [
                e["seq"],
                f"{e['t']:.6f}",
                e["kind"],
                e["player_id"] or "",
                orjson.dumps(e["data"]).decode(),
            ]
        )
    yield buf.getvalue()


def _finite(value: Any) -> Any:
    """JSON has no infinity: report unbounded numbers as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value
