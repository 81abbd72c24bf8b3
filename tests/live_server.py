"""A real uvicorn on an ephemeral loopback port, in a thread, for the service tests."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rdw_core import libm
from server.shell.runner import make_server
from server.shell.settings import Settings


class LiveServer:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.server = make_server(settings)
        self.app = self.server.app
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def service(self) -> Any:
        return self.app.state.service

    def _run(self) -> None:
        # The event loop `fairwalk serve` runs on (uvloop where installed), not asyncio's.
        with asyncio.Runner(loop_factory=self.server.config.get_loop_factory()) as runner:
            runner.run(self.server.serve(sockets=[self.sock]))

    def start(self) -> None:
        # `fairwalk serve` never compiles on its event loop (runner.serve: Python's math
        # there); here the loop shares the test's process, so the geometry it runs (the
        # reset fallback) is compiled first, off the loop. Else the first reset of a test
        # that no earlier test warmed waited a second for numba, and the walk went on
        # through the wall.
        libm.compile_all()
        self.thread.start()
        deadline = time.monotonic() + 60  # a slow or busy machine: only a failure waits it out
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.01)

    def stop(self) -> None:
        if not self.thread.is_alive():
            return
        self.server.should_exit = True
        self.thread.join(timeout=15)
        self.sock.close()


@contextmanager
def live_server(data_dir: Path, **overrides: Any) -> Iterator[LiveServer]:
    settings = Settings.from_env({}, data_dir=data_dir, **overrides)
    server = LiveServer(settings)
    server.start()
    try:
        yield server
    finally:
        server.stop()
