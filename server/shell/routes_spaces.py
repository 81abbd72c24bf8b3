"""``/v1/spaces``: upload, preview, list, read and delete room layouts.

An upload is checked cheapest first: the body size (middleware), then the shape and
counts (pydantic, before any geometry), then the geometry (off the event loop), then the
table's estimated build cost against the budget, and only then is the table built, in the
build pool.
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
import time
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Response
from pydantic import BaseModel, ConfigDict, Field, Strict, model_validator

from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import MAX_OBSTACLES, MAX_VERTICES, PhysicalSpace
from server.errors import RoomError
from server.shell.deps import ReaderDep, ServiceDep, WriterDep, finite
from server.shell.problems import ApiError
from server.shell.service import BuildRefusedError
from server.shell.store import SpacesFullError

router = APIRouter(prefix="/v1/spaces")

# A number, not something that converts to one: "4" and true are refused, 4 is 4.0.
Coordinate = Annotated[float, Strict()]
Point = tuple[Coordinate, Coordinate]


class FloorPoint(BaseModel):
    """A WebXR ``boundsGeometry`` point: the floor's x and z."""

    model_config = ConfigDict(allow_inf_nan=False)
    x: Coordinate
    z: Coordinate


class LayoutIn(BaseModel):
    """A room layout in metres (``boundary`` and ``obstacles``, in FairWalk's floor frame),
    or a runtime's floor outline (``bounds_geometry``: points ``{x, z}`` in the ``frame``
    they come from: ``"webxr"``, right-handed with -z forward, or ``"unity"``, left-handed
    with +z forward; see docs/unity.md)."""

    model_config = ConfigDict(allow_inf_nan=False)
    name: Annotated[str, Field(max_length=200)] = ""
    boundary: Annotated[list[Point], Field(max_length=MAX_VERTICES)] | None = None
    obstacles: Annotated[
        list[Annotated[list[Point], Field(max_length=MAX_VERTICES)]],
        Field(max_length=MAX_OBSTACLES),
    ] = Field(default_factory=list)
    bounds_geometry: Annotated[list[FloorPoint], Field(max_length=MAX_VERTICES)] | None = None
    frame: Literal["webxr", "unity"] = "webxr"

    @model_validator(mode="after")
    def _one_outline(self) -> LayoutIn:
        if (self.boundary is None) == (self.bounds_geometry is None):
            raise ValueError("give either 'boundary' or 'bounds_geometry'")
        outline = self.boundary or self.bounds_geometry or []
        total = len(outline) + sum(len(o) for o in self.obstacles)
        if total > MAX_VERTICES:
            raise ValueError(f"the layout has {total} vertices; at most {MAX_VERTICES}")
        return self

    def outline(self) -> list[Point]:
        if self.bounds_geometry is None:
            return list(self.boundary or [])
        if self.frame == "unity":
            # Unity's floor (x, z), +z forward, seen from above, is our (x, y) as it is.
            return [(p.x, p.z) for p in self.bounds_geometry]
        # WebXR floor (x, z) with -z forward maps to our right-handed (x, y) = (x, -z).
        return [(p.x, -p.z) for p in self.bounds_geometry]


def build_space(layout: LayoutIn, params: ControllerParams) -> PhysicalSpace:
    return PhysicalSpace(layout.outline(), layout.obstacles, name=layout.name, buffer=params.buffer)


class TableInfo(BaseModel):
    cells: int = Field(examples=[96], description="skeleton cells (delta-grid positions)")
    orientations: int = Field(examples=[30])
    build_ms: float = Field(examples=[15.2])


class SpaceOut(BaseModel):
    """A stored space."""

    id: str = Field(examples=["sp_1c9e3b0a7d42"])
    name: str = Field(examples=["living room"])
    area: float = Field(examples=[12.0], description="walkable area, m^2")
    vertices: int
    obstacle_count: int
    table: TableInfo
    created: Annotated[
        float | None, Field(description="seconds since the epoch (null in an upload's reply)")
    ] = None


class SkeletonView(BaseModel):
    """Per skeleton cell: position and scores (seconds of walk; null where unbounded)."""

    positions: list[tuple[float, float]]
    escapability: list[float | None]
    safety: list[float | None]


class SpaceDetail(SpaceOut):
    boundary: list[tuple[float, float]]
    obstacles: list[list[tuple[float, float]]]
    skeleton: Annotated[SkeletonView | None, Field(description="absent if it cannot be built")] = (
        None
    )


class Validation(BaseModel):
    valid: bool
    error: Annotated[str | None, Field(examples=["boundary is self-intersecting"])] = None
    area: float | None = None
    build_cost: Annotated[float | None, Field(description="the table's estimated build cost")] = (
        None
    )
    boundary: list[tuple[float, float]] | None = None
    obstacles: list[list[tuple[float, float]]] | None = None
    skeleton: Annotated[SkeletonView | None, Field(description="when cheap enough to preview")] = (
        None
    )


def skeleton_view(table: SkeletonTable) -> SkeletonView:
    return SkeletonView(
        positions=table.positions.tolist(),
        escapability=finite(table.escapability.tolist()),
        safety=finite(table.safety.tolist()),
    )


async def _space(layout: LayoutIn, params: ControllerParams) -> PhysicalSpace:
    try:
        return await asyncio.to_thread(build_space, layout, params)
    except RdwError as exc:
        raise ApiError(422, str(exc), "invalid_space") from None


def _spaces_full(stored: int, limit: int) -> HTTPException:
    return ApiError(
        429,
        f"the service already stores {stored} spaces (max_spaces {limit}); delete some first",
        "quota_exceeded",
    )


def refused(exc: BuildRefusedError) -> HTTPException:
    if exc.busy:
        return ApiError(503, str(exc), "builder_busy", headers={"Retry-After": "30"})
    return ApiError(422, str(exc), "build_too_costly")


@router.post("", status_code=201)
async def create_space(layout: LayoutIn, svc: ServiceDep, _: WriterDep) -> SpaceOut:
    # Each upload is a row (and its table) for good: without a bound, one client could
    # fill the disk with them.
    # Counted first, to refuse before any build, and again as the row is written, where
    # uploads running at once cannot all pass.
    stored_already = await asyncio.to_thread(svc.store.space_count)
    if stored_already >= svc.settings.max_spaces:
        raise _spaces_full(stored_already, svc.settings.max_spaces)
    params = ControllerParams()
    space = await _space(layout, params)
    t0 = time.perf_counter()
    try:
        table = await svc.build_table(space, params)
    except BuildRefusedError as exc:
        raise refused(exc) from None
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
    svc.tables.put(table)
    stored = svc.store.put_space(
        space_id,
        space.name,
        space.to_dict(),
        table.to_bytes(),
        table.key,
        info,
        time.time(),
        at_most=svc.settings.max_spaces,
    )
    try:
        await asyncio.wrap_future(stored)
    except SpacesFullError as exc:
        raise _spaces_full(exc.stored, svc.settings.max_spaces) from None
    if svc.cluster is not None:
        row = await asyncio.to_thread(svc.store.space, space_id)
        if row is not None:
            await svc.cluster.share_space(row)
    return SpaceOut.model_validate({"id": space_id, "name": space.name, **info})


@router.post("/validate")
async def validate_space(layout: LayoutIn, svc: ServiceDep, _: WriterDep) -> Validation:
    """Check a layout and its build cost; preview its skeleton when that is cheap."""
    params = ControllerParams()
    try:
        space = await asyncio.to_thread(build_space, layout, params)
        # Off the loop, as the build's own check: seconds for a large outline.
        cost = await asyncio.to_thread(svc.check_cost, space, params, svc.settings.max_build_cost)
    except (RdwError, RoomError) as exc:
        return Validation(valid=False, error=str(exc))
    out = Validation(
        valid=True,
        area=space.area,
        build_cost=cost,
        boundary=space.boundary.tolist(),
        obstacles=[o.tolist() for o in space.obstacle_rings],
    )
    if cost <= svc.settings.max_preview_cost:
        try:
            table = await svc.build_table(space, params, budget=svc.settings.max_preview_cost)
        except BuildRefusedError as exc:
            raise refused(exc) from None
        out.skeleton = skeleton_view(table)
    return out


@router.get("")
async def list_spaces(svc: ServiceDep, _: ReaderDep) -> list[SpaceOut]:
    rows = await asyncio.to_thread(svc.store.spaces)
    return [SpaceOut.model_validate(row) for row in rows]


@router.get("/{space_id}")
async def get_space(space_id: str, svc: ServiceDep, _: ReaderDep) -> SpaceDetail:
    row = await asyncio.to_thread(svc.store.space, space_id)
    if row is None:
        raise HTTPException(404, f"no space {space_id}")
    out = SpaceDetail.model_validate(
        {
            "id": row["id"],
            "name": row["name"],
            **row["layout"],
            **row["info"],
            "created": row["created"],
        }
    )
    # Deleted meanwhile, or too costly to rebuild (an older format): the layout alone.
    with contextlib.suppress(RoomError, RdwError):
        table = await svc.table_for(space_id, ControllerParams())
        # Off the loop: the view of the largest layouts takes a tenth of a second or more.
        out.skeleton = await asyncio.to_thread(skeleton_view, table)
    return out


@router.delete("/{space_id}", status_code=204)
async def delete_space(space_id: str, svc: ServiceDep, _: WriterDep) -> Response:
    if await asyncio.to_thread(svc.store.space, space_id) is None:
        raise HTTPException(404, f"no space {space_id}")
    if svc.space_in_use(space_id):
        raise ApiError(409, f"space {space_id} is used by a live room", "space_in_use")
    with svc.deleting(space_id):
        await asyncio.wrap_future(svc.store.delete_space(space_id))
        if svc.cluster is not None:  # or another process would bring it back from Redis
            await svc.cluster.unshare_space(space_id)
    return Response(status_code=204)
