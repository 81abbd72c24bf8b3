"""``/v1/cluster``: the processes of a cluster and where its rooms live (with ``--redis``);
and where a room that lives on another process is to be found."""

from __future__ import annotations

import asyncio
import logging
import urllib.parse
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import RedirectResponse
from pydantic import BaseModel, Field

from clients.errors import ClientError
from clients.http import request as http_request
from server.shell.cluster import Node
from server.shell.deps import ReaderDep, ServiceDep
from server.shell.problems import ApiError
from server.shell.service import Service

log = logging.getLogger("fairwalk.cluster")

router = APIRouter(prefix="/v1/cluster")


class NodeOut(BaseModel):
    node_id: str = Field(examples=["node-1a2b3c4d"])
    http_url: str = Field(examples=["http://10.0.0.5:8000"])
    ws_url: str = Field(examples=["ws://10.0.0.5:8000"])
    rooms: int
    players: int


class PlacedRoom(BaseModel):
    room_id: str
    node_id: str
    state: str = Field(description="`live`, or `interrupted` when its process is gone")


class ClusterView(BaseModel):
    node_id: str = Field(description="the process that answered")
    nodes: list[NodeOut] = Field(description="the live processes")
    rooms: list[PlacedRoom]


@router.get("")
async def cluster_view(svc: ServiceDep, _: ReaderDep) -> ClusterView:
    if svc.cluster is None:
        raise ApiError(404, "this service runs alone (no --redis)", "not_clustered")
    try:
        nodes = await svc.cluster.nodes()
        rooms = await svc.cluster.rooms()
    except Exception as exc:
        raise ApiError(503, f"Redis did not answer: {exc}", "cluster_unavailable") from None
    return ClusterView(
        node_id=svc.cluster.node_id,
        nodes=[NodeOut(**vars(n)) for n in nodes],
        rooms=[PlacedRoom(**r) for r in rooms],
    )


async def elsewhere(
    svc: Service, room_id: str, path: str, *, of_log: bool = False
) -> RedirectResponse | None:
    """A 307 to the process that holds ``room_id`` (with ``of_log``, that keeps its log and
    its record, closed or not), or None if no other process has it; a room whose process
    is gone is a 503 ``room_interrupted`` naming that process (``log_unavailable`` for a
    log or a record)."""
    if svc.cluster is None:
        return None
    try:
        node_id, node = await svc.cluster.owner(room_id, of_log=of_log)
    except Exception as exc:  # not here, and where else is unknown: not "no such room"
        log.warning("cluster: where room %s lives is unknown: %s", room_id, exc)
        raise ApiError(
            503,
            f"room {room_id} is not on this process and Redis did not answer",
            "cluster_unavailable",
        ) from None
    if node_id is None or node_id == svc.cluster.node_id:
        return None
    if node is None and of_log:
        raise ApiError(
            503,
            f"the log of room {room_id} is kept by process {node_id}, which is down",
            "log_unavailable",
        )
    if node is None:
        raise ApiError(
            503, f"room {room_id} was on process {node_id}, which is gone", "room_interrupted"
        )
    return RedirectResponse(f"{node.http_url}{path}", status_code=307)


async def others_rooms(
    svc: Service, request: Request, query: dict[str, Any]
) -> list[list[dict[str, Any]]]:
    """The room lists of the other live processes, asked with the caller's own key; a
    process that does not answer in time is left out (and logged)."""
    assert svc.cluster is not None
    try:
        nodes = [n for n in await svc.cluster.nodes() if n.node_id != svc.cluster.node_id]
    except Exception as exc:
        raise ApiError(503, f"Redis did not answer: {exc}", "cluster_unavailable") from None
    keys = ("authorization", "x-api-key")
    headers = {k: v for k, v in request.headers.items() if k.lower() in keys}
    params = urllib.parse.urlencode({k: v for k, v in query.items() if v is not None})

    async def one(node: Node) -> list[dict[str, Any]]:
        url = f"{node.http_url}/v1/rooms?{params}"
        try:
            status, got = await asyncio.to_thread(
                http_request, "GET", url, headers=headers, timeout=2.0
            )
        except ClientError as exc:
            got, status = str(exc), 0
        if status != 200 or not isinstance(got, list):
            log.warning("cluster: no room list from %s: %s %s", node.node_id, status, got)
            return []
        return got

    return list(await asyncio.gather(*(one(n) for n in nodes)))
