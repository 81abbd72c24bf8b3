"""uvicorn, configured for the service, with a shutdown that tells players first."""

from __future__ import annotations

import contextlib
import socket
from typing import Any

import uvicorn
from fastapi import FastAPI

from rdw_core import libm
from server.shell.app import create_app
from server.shell.http_protocol import GuardedHttpProtocol
from server.shell.settings import Settings
from server.shell.websocket_protocol import GuardedWebSocketProtocol


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """uvicorn settings the service needs: deflate off, heartbeats, a frame cap, a guarded
    WebSocket protocol."""
    return {
        "host": settings.host,
        "port": settings.port,
        "loop": "auto",  # uvloop where it is installed (a dependency but on Windows)
        # httptools, with a size and a time limit on a request's head.
        "http": GuardedHttpProtocol,
        # uvicorn's websockets-sansio, guarded against a peer that sends but never reads.
        "ws": GuardedWebSocketProtocol,
        "ws_per_message_deflate": False,
        # The service itself answers over-long frames with an error; this is the hard cap.
        "ws_max_size": 4 * settings.max_frame,
        "ws_ping_interval": settings.ping_interval,
        "ws_ping_timeout": settings.ping_timeout,
        "log_level": "warning",
        "timeout_graceful_shutdown": 5,
        "lifespan": "on",
    }


class FairWalkServer(uvicorn.Server):
    """On shutdown, players get an error and close code 1001 before uvicorn's own 1012."""

    def __init__(self, app: FastAPI, settings: Settings) -> None:
        super().__init__(uvicorn.Config(app, **uvicorn_options(settings)))
        self.app = app

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        await self.app.state.service.drain()
        await super().shutdown(sockets)


def make_server(settings: Settings) -> FairWalkServer:
    return FairWalkServer(create_app(settings), settings)


def serve(settings: Settings) -> None:
    """Serve until stopped, as this process's one job (``fairwalk serve``). The geometry
    its event loop runs itself (the reset fallback) uses Python's math rather than stopping
    to compile (:func:`rdw_core.libm.use_python_math`): every player's pose waits on that
    loop, and a compile holds it for a second or more."""
    libm.use_python_math()
    _raise_open_files_limit()
    make_server(settings).run()


def _raise_open_files_limit() -> None:
    """Every player holds a socket: the usual soft limit of 1,024 open files would refuse
    new players long before the machine runs out of anything. Raised to the hard limit."""
    try:
        import resource
    except ImportError:  # Windows
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    wanted = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
    if soft != resource.RLIM_INFINITY and soft < wanted:
        with contextlib.suppress(ValueError, OSError):  # some systems cap it below hard
            resource.setrlimit(resource.RLIMIT_NOFILE, (wanted, hard))
