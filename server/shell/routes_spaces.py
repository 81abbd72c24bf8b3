"""``/v1/spaces``: upload, preview, list, read and delete room layouts."""

from __future__ import annotations

import asyncio
import secrets
import time
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, HTTPException, Response

from rdw_core.errors import InvalidSpaceError, RdwError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from server.shell.deps import admin, finite, service
from server.shell.service import Service

router = APIRouter(prefix="/v1/spaces")
ServiceDep = Annotated[Service, Depends(service)]
Layout = Annotated[dict[str, Any], Body()]


def build_space(body: dict[str, Any], params: ControllerParams) -> PhysicalSpace:
    """A space from the upload body: metres, or a WebXR ``bounds_geometry`` list."""
    if body.get("bounds_geometry") is None:
        return PhysicalSpace.from_dict(body, buffer=params.buffer)
    pts = body["bounds_geometry"]
    if not isinstance(pts, list) or not all(isinstance(p, dict) for p in pts):
        raise InvalidSpaceError("bounds_geometry must be a list of {x, z} points")
    try:
        # WebXR floor (x, z) with -z forward maps to our right-handed (x, y) = (x, -z).
        boundary = [(float(p["x"]), -float(p["z"])) for p in pts]
    except (KeyError, TypeError, ValueError):
        raise InvalidSpaceError("every bounds_geometry point needs numeric x and z") from None
    name = body.get("name") or ""
    if not isinstance(name, str):
        raise InvalidSpaceError("'name' must be a string")
    return PhysicalSpace(boundary, body.get("obstacles") or (), name=name, buffer=params.buffer)


def skeleton_view(table: SkeletonTable) -> dict[str, Any]:
    return {
        "positions": table.positions.tolist(),
        "escapability": finite(table.escapability.tolist()),
        "safety": finite(table.safety.tolist()),
    }


@router.post("", status_code=201)
async def create_space(body: Layout, svc: ServiceDep) -> dict[str, Any]:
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
    svc.tables[table.key] = table
    stored = svc.store.put_space(
        space_id, space.name, space.to_dict(), table.to_bytes(), table.key, info, time.time()
    )
    await asyncio.wrap_future(stored)
    return {"id": space_id, "name": space.name, **info}


@router.post("/validate")
async def validate_space(body: Layout) -> dict[str, Any]:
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
        "skeleton": skeleton_view(table),
    }


@router.get("")
async def list_spaces(svc: ServiceDep) -> list[dict[str, Any]]:
    return await asyncio.to_thread(svc.store.spaces)


@router.get("/{space_id}")
async def get_space(space_id: str, svc: ServiceDep) -> dict[str, Any]:
    row = await asyncio.to_thread(svc.store.space, space_id)
    if row is None:
        raise HTTPException(404, f"no space {space_id}")
    out = {"id": row["id"], "name": row["name"], **row["layout"], **row["info"]}
    table = svc.tables.get(row["table_key"])
    if table is not None:
        out["skeleton"] = skeleton_view(table)
    return out


@router.delete("/{space_id}", status_code=204, dependencies=[Depends(admin)])
async def delete_space(space_id: str, svc: ServiceDep) -> Response:
    if await asyncio.to_thread(svc.store.space, space_id) is None:
        raise HTTPException(404, f"no space {space_id}")
    if svc.space_in_use(space_id):
        raise HTTPException(409, f"space {space_id} is used by a live room")
    await asyncio.wrap_future(svc.store.delete_space(space_id))
    return Response(status_code=204)
