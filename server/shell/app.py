"""The FastAPI application: middleware, the service's life cycle, and the routers."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from server.shell import routes_pages, routes_rooms, routes_spaces
from server.shell.service import Service
from server.shell.settings import Settings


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
    app.include_router(routes_pages.router)
    app.include_router(routes_spaces.router)
    app.include_router(routes_rooms.router)
    routes_pages.mount_static(app)
    return app
