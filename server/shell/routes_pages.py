"""Health, metrics and the pages (plain ES modules, no build step)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, HTTPException
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from prometheus_client import CONTENT_TYPE_LATEST
from pydantic import BaseModel, Field

import clients
from server.room.schema import client_schema, server_schema
from server.shell.deps import ReaderDep, service
from server.shell.service import Service

STATIC = Path(__file__).parent.parent / "static"
CLIENT_LIBRARY = Path(clients.__file__).parent / "web"
router = APIRouter()
CLIENT_FILES = {"fairwalk.js": "text/javascript", "fairwalk.d.ts": "application/typescript"}
ServiceDep = Annotated[Service, Depends(service)]


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    rooms: int = Field(description="live rooms")
    interrupted_at_start: int = Field(description="rooms a previous run left unfinished")


@router.get("/healthz")
async def healthz(svc: ServiceDep) -> Health:
    return Health(rooms=len(svc.rooms), interrupted_at_start=svc.interrupted_at_start)


@router.head("/healthz", include_in_schema=False)
async def healthz_head() -> Response:
    """The same check for HEAD, which many load balancers send: alive, no body."""
    return Response(status_code=200)


@router.get("/metrics")
async def metrics(svc: ServiceDep, _: ReaderDep) -> Response:
    """Prometheus text exposition (rooms, players, messages, resets and their duration,
    fallbacks, decision latency, event-loop lag, table builds)."""
    return Response(svc.metrics.render(), media_type=CONTENT_TYPE_LATEST)


@router.get("/v1/protocol/{side}.schema.json")
async def protocol_schema(side: Literal["client", "server"]) -> dict[str, Any]:
    """The JSON Schema of every WebSocket frame a client sends, or the server sends."""
    return client_schema() if side == "client" else server_schema()


# Swagger UI and ReDoc ship inside the package (server/static/vendor, with their
# licences): the API docs need no CDN, so they work on a machine with no internet.
SWAGGER = "/static/vendor/swagger-ui-5.36.0"
REDOC = "/static/vendor/redoc-2.5.4"


@router.get("/docs", include_in_schema=False)
async def swagger_ui() -> HTMLResponse:
    return get_swagger_ui_html(
        openapi_url="/openapi.json",
        title="FairWalk API",
        swagger_js_url=f"{SWAGGER}/swagger-ui-bundle.js",
        swagger_css_url=f"{SWAGGER}/swagger-ui.css",
        swagger_favicon_url="data:,",
    )


@router.get("/redoc", include_in_schema=False)
async def redoc() -> HTMLResponse:
    return get_redoc_html(
        openapi_url="/openapi.json",
        title="FairWalk API",
        redoc_js_url=f"{REDOC}/redoc.standalone.js",
        redoc_favicon_url="data:,",
        with_google_fonts=False,
    )


@router.get("/", include_in_schema=False)
async def dashboard() -> FileResponse:
    return FileResponse(STATIC / "dashboard.html")


@router.get("/spaces/new", include_in_schema=False)
async def editor() -> FileResponse:
    return FileResponse(STATIC / "editor.html")


@router.get("/play", include_in_schema=False)
async def play() -> FileResponse:
    return FileResponse(STATIC / "play.html")


@router.get("/client/{name}", include_in_schema=False)
async def client_library(name: str) -> FileResponse:
    """The browser client library, which lives with the clients: its two files alone (an
    editable checkout's folder also holds node_modules and the tests)."""
    kind = CLIENT_FILES.get(name)
    if kind is None:
        raise HTTPException(404, f"no /client/{name}: the client library is fairwalk.js")
    return FileResponse(CLIENT_LIBRARY / name, media_type=kind)


def mount_static(app: FastAPI) -> None:
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
