"""The FastAPI application: middleware, the service's life cycle, and the routers."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.body_limit import RequestBodyLimitMiddleware
from starlette.middleware.trustedhost import TrustedHostMiddleware

from server.shell import problems, routes_cluster, routes_pages, routes_rooms, routes_spaces
from server.shell.deps import parse_keys
from server.shell.headers import SecurityHeaders
from server.shell.service import Service
from server.shell.settings import Settings

LOOPBACK_HOSTS = ["127.0.0.1", "localhost"]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    api_keys = parse_keys(settings.api_keys)  # a bad entry stops us before any worker starts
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
        # Served from the package's own copies (routes_pages.docs), so /docs works offline.
        docs_url=None,
        redoc_url=None,
    )
    app.state.service = service
    app.state.api_keys = api_keys
    # The body limit: refused on the announced length, or as a streamed body passes it
    # (Starlette's own middleware, as FastAPI's max_body_size adds it, but where the next
    # one, outside it, can turn its plain-text 413 into a problem).
    app.add_middleware(RequestBodyLimitMiddleware, max_body_size=settings.max_body)
    app.add_middleware(problems.PlainTooLargeAsProblem, max_body=settings.max_body)
    # Outside the body limit, so that its 413 carries the CORS headers a browser needs to
    # read it, like every other answer.
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["*"],
            allow_headers=["*"],
        )
    app.add_middleware(SecurityHeaders)  # outermost: every answer, errors included
    app.add_exception_handler(RequestValidationError, problems.invalid_request)
    app.add_exception_handler(StarletteHTTPException, problems.http_error)
    if not api_keys and not settings.insecure:
        # Open, on loopback: only loopback names, so a web page that rebinds its own
        # domain to 127.0.0.1 cannot drive the service from the player's browser.
        app.add_middleware(TrustedHostMiddleware, allowed_hosts=LOOPBACK_HOSTS)
    app.include_router(routes_pages.router)
    app.include_router(routes_spaces.router)
    app.include_router(routes_rooms.router)
    app.include_router(routes_cluster.router)
    routes_pages.mount_static(app)
    return app
