"""Process pools for the work that must not run on the event loop's process.

Two pools of their own, so neither starves the other: decisions (short, per room, under a
deadline) and table builds (long, bounded, refused when the queue is full). Both are
pebble pools: a task past its timeout, or one still running at shutdown, is stopped by
ending its worker (a thread cannot be stopped), and a worker that dies is replaced.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import pebble

from server.shell import workers

# forkserver: workers are forked from a clean process that has imported the controller and
# compiled its kernel once (worker_preload.py), never from the service's own (which holds
# threads and sockets).
log = logging.getLogger("fairwalk")
_CONTEXT = multiprocessing.get_context("forkserver")
_CONTEXT.set_forkserver_preload(["server.shell.worker_preload"])


class PoolFullError(Exception):
    """More tasks are waiting than the pool accepts."""


class PoolClosedError(Exception):
    """The pool was stopped (the service is shutting down) before the task finished."""


class WorkerPool:
    def __init__(
        self, name: str, size: int, db_path: str, *, timeout: float, max_waiting: int = 1024
    ) -> None:
        self.name = name
        self.size = size
        self.timeout = timeout
        self.max_waiting = max_waiting
        self.waiting = 0
        self.closed = False
        self._inflight: set[asyncio.Future[Any]] = set()
        self._db_path = db_path
        self._pool = self._new_pool()

    def _new_pool(self) -> pebble.ProcessPool:
        return pebble.ProcessPool(
            max_workers=self.size,
            initializer=workers.init_worker,
            initargs=(self._db_path,),
            context=_CONTEXT,
        )

    def _submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            return self._pool.submit(fn, self.timeout, *args)
        except (RuntimeError, BrokenProcessPool):
            # pebble gives a pool up for good when a worker dies in some states (an idle
            # one killed, say): start a new pool rather than refuse every task from now on.
            log.warning("the %s pool broke; starting a new one", self.name)
            self._pool.stop()  # type: ignore[no-untyped-call]
            self._pool = self._new_pool()
            return self._pool.submit(fn, self.timeout, *args)

    def warm(self) -> None:
        """Start every worker now rather than at the first decision."""
        for _ in range(self.size):
            self._pool.submit(workers.worker_pid, None)

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` in a worker; cancelling the caller stops the worker's task."""
        if self.closed:
            raise PoolClosedError(f"the {self.name} pool is stopped")
        if self.waiting >= self.max_waiting:
            raise PoolFullError(f"{self.waiting} {self.name} tasks are already waiting")
        task = asyncio.wrap_future(self._submit(fn, *args))
        self.waiting += 1
        self._inflight.add(task)
        try:
            return await task
        except (asyncio.CancelledError, BrokenProcessPool):
            if self.closed:  # stopped under it, not cancelled by its caller
                raise PoolClosedError(f"the {self.name} pool was stopped") from None
            raise
        finally:
            self.waiting -= 1
            self._inflight.discard(task)

    def close(self) -> None:
        """Stop every worker, running or not, without waiting (called at shutdown)."""
        if not self.closed:
            self.closed = True
            for task in self._inflight:
                task.cancel()  # a running pebble task is cancelled by ending its worker
            self._pool.stop()  # type: ignore[no-untyped-call]

    async def join(self) -> None:
        """Wait (off the event loop) until the stopped workers are gone."""
        self.close()
        await asyncio.to_thread(self._pool.join, 5)
