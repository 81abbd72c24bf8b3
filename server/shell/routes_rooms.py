"""``/v1/rooms``: create, list, read, seat, delete, export events; the two WebSockets."""

from __future__ import annotations

import asyncio
import csv
import io
import secrets
import unicodedata
from collections.abc import AsyncIterator, Callable
from typing import Annotated, Any, Literal

import orjson
from fastapi import APIRouter, HTTPException, Query, Request, Response, WebSocket
from fastapi.responses import RedirectResponse, StreamingResponse
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from server.errors import CloseCode, RoomError
from server.room.methods import METHODS
from server.room.views import params_dict
from server.shell.deps import (
    ReaderDep,
    ServiceDep,
    WriterDep,
    finite,
    identify,
    origin_allowed,
)
from server.shell.problems import ApiError
from server.shell.routes_cluster import elsewhere, others_rooms
from server.shell.routes_spaces import refused
from server.shell.service import BuildRefusedError, ClusterUnavailableError, Service
from server.shell.session import player_session, spectate

router = APIRouter(prefix="/v1/rooms")
_DEFAULT = ControllerParams()


class ParamsIn(BaseModel):
    """Controller parameters a room may set, each bounded: out of range is a 422 that
    names the field, before any work (the table's cost grows with k and orientations)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    k: Annotated[int, Field(ge=1, le=32)] = _DEFAULT.k
    delta: Annotated[float, Field(ge=0.1, le=2.0)] = _DEFAULT.delta
    orientations: Annotated[int, Field(ge=4, le=120)] = _DEFAULT.orientations
    min_radius: Annotated[float, Field(ge=1.0, le=100.0)] = _DEFAULT.min_radius
    gain_t_min: Annotated[float, Field(ge=0.5, le=1.0)] = _DEFAULT.gain_t_min
    gain_t_max: Annotated[float, Field(ge=1.0, le=2.0)] = _DEFAULT.gain_t_max
    buffer: Annotated[float, Field(gt=0.0, le=2.0)] = _DEFAULT.buffer
    reach_solver: Literal["exact", "discrete"] = _DEFAULT.reach_solver
    segment_policy: Literal["longest", "skeleton"] = _DEFAULT.segment_policy


class RoomIn(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    method: Literal[METHODS] = "bottleneck"  # type: ignore[valid-type]
    max_players: Annotated[int, Field(ge=1, le=16)] = 4
    target_mode: Literal["client", "random"] = "client"
    sync_hz: Annotated[float, Field(ge=1.0, le=60.0)] = 30.0  # world snapshots a second
    params: ParamsIn = Field(default_factory=ParamsIn)


def _printable(name: str) -> str:
    # Names go to the other players and into the service's log, where a line break would
    # start a forged line. (Format characters stay: an emoji's zero-width joiner is one.)
    if any(unicodedata.category(c) in ("Cc", "Zl", "Zp") for c in name):
        raise ValueError("a name may not contain control characters or line breaks")
    return name


class SeatIn(BaseModel):
    model_config = ConfigDict(allow_inf_nan=False)
    name: Annotated[str, Field(min_length=1, max_length=64), AfterValidator(_printable)]
    space_id: Annotated[str, Field(min_length=1, max_length=64)]
    speed: Annotated[float, Field(ge=0.2, le=3.0)] | None = None


class RoomSummary(BaseModel):
    """A room in the list: live rooms with their counts, ended ones as stored."""

    id: str = Field(examples=["rm_3f2a9c1d0b7e"])
    method: str = Field(examples=["bottleneck"])
    state: Literal["live", "closed", "interrupted"]
    player_count: int = Field(examples=[3])
    common_resets: int | None = Field(examples=[12], description="null for ended rooms")
    created: float = Field(examples=[1797206849.3], description="server time, seconds")
    node_id: str | None = Field(None, description="the process holding it, in a cluster")


class PlayerView(BaseModel):
    """A player as the API shows them (to its key holders: physical poses included)."""

    player_id: str
    name: str
    space_id: str
    phase: Literal["reserved", "idle", "walking", "resetting"]
    connected: bool
    speed: float = Field(description="virtual walking speed, m/s, from the last segment")
    physical: tuple[float, float, float]
    virtual: tuple[float, float, float]
    target: tuple[float, float] | None
    gains: dict[str, float]
    destination: tuple[float, float] | None
    virtual_distance: float
    resets_triggered: int
    mean_distance_between_resets: float | None


class RoomView(BaseModel):
    """A room: live ones with their players and resets, ended ones as stored."""

    id: str = Field(examples=["rm_3f2a9c1d0b7e"])
    method: str = Field(examples=["bottleneck"])
    state: Literal["live", "closed", "interrupted"]
    max_players: int
    target_mode: Literal["client", "random"]
    params: dict[str, float | int | str]
    sync_hz: float | None = None
    common_resets: int | None = None
    reset_open: int | None = None
    timeline: list[dict[str, Any]] | None = None
    props: dict[str, Any] | None = None
    players: list[PlayerView] | None = None
    created: float | None = None
    ended: float | None = None


class SeatOut(BaseModel):
    """A reserved seat: what the game's backend hands the headset."""

    player_id: str = Field(examples=["pl_8c1e0a5b2d94"])
    seat_token: str = Field(description="signed, single use, for this room and player")
    ws_url: str = Field(examples=["ws://127.0.0.1:8000/v1/rooms/rm_3f2a9c1d0b7e/ws"])
    expires_in: float = Field(examples=[15.0], description="seconds the token stays valid")


@router.post(
    "",
    status_code=201,
    response_model=RoomView,
    responses={307: {"description": "a less loaded process of the cluster makes it"}},
)
async def create_room(
    body: RoomIn,
    svc: ServiceDep,
    caller: WriterDep,
    here: Annotated[bool, Query(include_in_schema=False)] = False,
) -> RoomView | RedirectResponse:
    if svc.cluster is not None and not here:
        # In a cluster the room goes to the least-loaded process; the one it is sent to
        # makes it (``here``), so two processes with stale loads never bounce it around.
        node = await svc.cluster.least_loaded()
        if node.node_id != svc.cluster.node_id:
            return RedirectResponse(f"{node.http_url}/v1/rooms?here=true", status_code=307)
    try:
        params = ControllerParams(**body.params.model_dump())
        svc.check_room_quota(caller.key)
    except RdwError as exc:
        raise ApiError(422, f"bad params: {exc}", "invalid_params") from None
    except RoomError as exc:
        raise ApiError(429, str(exc), "quota_exceeded") from None
    config = {
        "method": body.method,
        "max_players": body.max_players,
        "target_mode": body.target_mode,
        "sync_hz": body.sync_hz,
        "params": params_dict(params),
    }
    live = await svc.create_room(
        sync_hz=body.sync_hz,
        owner=caller.key,
        method=body.method,
        max_players=body.max_players,
        target_mode=body.target_mode,
        params=params,
        config=config,
    )
    return RoomView.model_validate(finite(live.room.snapshot()))


@router.get("")
async def list_rooms(
    request: Request,
    svc: ServiceDep,
    _: ReaderDep,
    state: Literal["live", "closed", "interrupted"] | None = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    order: Literal["oldest", "newest"] = "oldest",
    here: Annotated[bool, Query(include_in_schema=False)] = False,
) -> list[RoomSummary]:
    """Rooms oldest first (``order=newest``: newest first), ``limit`` from ``offset``,
    optionally in one ``state``; in a cluster, every live process's rooms (each process's
    first ``offset + limit``, merged)."""
    newest = order == "newest"
    if svc.cluster is None or here:
        return await _local_rooms(svc, state, limit, offset, newest)
    wanted = offset + limit
    rows = await _local_rooms(svc, state, wanted, 0, newest)
    query = {"state": state, "limit": wanted, "order": order, "here": "true"}
    for part in await others_rooms(svc, request, query):
        rows += [RoomSummary.model_validate(r) for r in part]
    rows.sort(key=lambda r: (r.created, r.id), reverse=newest)
    return rows[offset : offset + limit]


async def _local_rooms(
    svc: Service, state: str | None, limit: int, offset: int, newest: bool
) -> list[RoomSummary]:
    stored = await asyncio.to_thread(
        lambda: svc.store.rooms(state, limit, offset, newest_first=newest)
    )
    node = svc.cluster.node_id if svc.cluster is not None else None
    out = []
    for row in stored:
        live = svc.rooms.get(row["id"])
        out.append(
            RoomSummary(
                id=row["id"],
                method=row["method"],
                state="live" if live is not None else row["state"],
                player_count=len(live.room.players) if live is not None else 0,
                common_resets=live.room.common_resets if live is not None else None,
                created=row["created"],
                node_id=node,
            )
        )
    return out


@router.get(
    "/{room_id}",
    response_model=RoomView,
    responses={307: {"description": "the room is, or was, on another process"}},
)
async def get_room(room_id: str, svc: ServiceDep, _: ReaderDep) -> RoomView | RedirectResponse:
    live = svc.rooms.get(room_id)
    if live is not None:
        return RoomView.model_validate(finite(live.room.snapshot()))
    moved = await elsewhere(svc, room_id, f"/v1/rooms/{room_id}")
    if moved is not None:
        return moved
    row = await asyncio.to_thread(svc.store.room, room_id)
    if row is None:
        # Closed on another process: its record is kept there, with its log.
        moved = await elsewhere(svc, room_id, f"/v1/rooms/{room_id}", of_log=True)
        if moved is not None:
            return moved
        raise HTTPException(404, f"no room {room_id}")
    return RoomView.model_validate(row)


@router.post(
    "/{room_id}/seats",
    status_code=201,
    response_model=SeatOut,
    responses={307: {"description": "the room is on another process: ask it there"}},
)
async def reserve_seat(
    room_id: str, body: SeatIn, request: Request, svc: ServiceDep, _: WriterDep
) -> SeatOut | RedirectResponse:
    live = svc.rooms.get(room_id)
    if live is None:
        moved = await elsewhere(svc, room_id, f"/v1/rooms/{room_id}/seats")
        if moved is not None:
            return moved
        raise HTTPException(404, f"no live room {room_id}")
    live.room.begin_reservation()
    try:
        with svc.seating(body.space_id):
            table = await svc.table_for(body.space_id, live.room.params)
    except BuildRefusedError as exc:
        raise refused(exc) from None
    except ClusterUnavailableError as exc:
        raise ApiError(503, str(exc), "cluster_unavailable") from None
    except RoomError:
        raise HTTPException(404, f"no space {body.space_id}") from None
    except RdwError as exc:
        detail = f"space {body.space_id} does not fit this room: {exc}"
        raise ApiError(422, detail, "space_does_not_fit") from None
    finally:
        live.room.end_reservation()
    player_id = "pl_" + secrets.token_hex(6)
    now = svc.now()
    try:
        effects = live.room.reserve_seat(
            player_id, body.name, body.space_id, table, now, body.speed
        )
    except RoomError as exc:
        raise ApiError(
            409, str(exc), "room_full" if "full" in str(exc) else "room_closed"
        ) from None
    svc.dispatch(live, effects)
    settings = svc.settings
    token = svc.signer.issue(room_id, player_id, now + settings.seat_ttl)
    base = settings.public_url or str(request.base_url)
    ws_base = base.replace("https://", "wss://").replace("http://", "ws://").rstrip("/")
    return SeatOut(
        player_id=player_id,
        seat_token=token,
        ws_url=f"{ws_base}/v1/rooms/{room_id}/ws",
        expires_in=settings.seat_ttl,
    )


@router.delete(
    "/{room_id}",
    status_code=204,
    responses={307: {"description": "the room is on another process: delete it there"}},
)
async def delete_room(room_id: str, svc: ServiceDep, _: WriterDep) -> Response:
    if room_id not in svc.rooms:
        moved = await elsewhere(svc, room_id, f"/v1/rooms/{room_id}")
        if moved is not None:
            return moved
        raise HTTPException(404, f"no live room {room_id}")
    await svc.close_room(room_id)
    return Response(status_code=204)


@router.get(
    "/{room_id}/events",
    responses={307: {"description": "the room's log is kept by another process"}},
)
async def room_events(
    room_id: str,
    svc: ServiceDep,
    _: ReaderDep,
    format: Literal["jsonl", "csv"] = Query("jsonl"),
) -> Response:
    if room_id not in svc.rooms and await asyncio.to_thread(svc.store.room, room_id) is None:
        # Each process keeps its rooms' logs in its own SQLite: ask the one that has it.
        moved = await elsewhere(
            svc, room_id, f"/v1/rooms/{room_id}/events?format={format}", of_log=True
        )
        if moved is not None:
            return moved
        raise HTTPException(404, f"no room {room_id}")
    await asyncio.to_thread(svc.store.flush)
    # Streamed a page at a time, each read and encoded off the loop: a room's log can run
    # to millions of rows, which held in one list took the server past a gigabyte and its
    # loop for a second.
    if format == "csv":
        return StreamingResponse(_pages(svc, room_id, _csv_page, _CSV_HEAD), media_type="text/csv")
    return StreamingResponse(
        _pages(svc, room_id, _jsonl_page, b""), media_type="application/x-ndjson"
    )


@router.websocket("/{room_id}/ws")
async def player_socket(websocket: WebSocket, room_id: str) -> None:
    """Headsets: the seat token in ``hello`` is their credential."""
    if not origin_allowed(websocket):
        await websocket.close(CloseCode.POLICY)  # before accept: an HTTP 403
        return
    await player_session(websocket.app.state.service, websocket, room_id)


@router.websocket("/{room_id}/spectate")
async def spectator_socket(websocket: WebSocket, room_id: str) -> None:
    """Dashboards: a read key (header or ``?key=``) when keys are configured."""
    try:
        identify(websocket)
    except HTTPException:
        await websocket.close(CloseCode.POLICY)
        return
    if not origin_allowed(websocket):
        await websocket.close(CloseCode.POLICY)
        return
    await spectate(websocket.app.state.service, websocket, room_id)


EXPORT_PAGE = 2000  # events a page of an export: about a megabyte at most


async def _pages(
    svc: Service, room_id: str, encode: Callable[[list[dict[str, Any]]], bytes], head: bytes
) -> AsyncIterator[bytes]:
    if head:
        yield head
    after = -1
    while True:
        page = await asyncio.to_thread(_encoded_page, svc, room_id, after, encode)
        if page is None:
            return
        after, body = page
        yield body


def _encoded_page(
    svc: Service, room_id: str, after: int, encode: Callable[[list[dict[str, Any]]], bytes]
) -> tuple[int, bytes] | None:
    events = svc.store.events_after(room_id, after, EXPORT_PAGE)
    return (events[-1]["seq"], encode(events)) if events else None


def _jsonl_page(events: list[dict[str, Any]]) -> bytes:
    return b"".join(orjson.dumps(e) + b"\n" for e in events)


_CSV_HEAD = b"seq,t,kind,player_id,data\r\n"


def _csv_page(events: list[dict[str, Any]]) -> bytes:
    buf = io.StringIO()
    writer = csv.writer(buf)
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
    return buf.getvalue().encode()
