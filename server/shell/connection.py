"""One player's socket: a bounded outgoing queue drained by its own sender task.

A room never awaits a socket: it pushes into each queue and moves on. A reader that stops
reading fills its queue and is disconnected, instead of stalling everyone else.
"""

from __future__ import annotations

import asyncio
import contextlib

from starlette.websockets import WebSocket, WebSocketDisconnect


class Connection:
    def __init__(self, websocket: WebSocket, player_id: str, maxsize: int) -> None:
        self.websocket = websocket
        self.player_id = player_id
        self.queue: asyncio.Queue[str | None] = asyncio.Queue(maxsize=maxsize)
        self.closed = False
        self.close_code: int | None = None
        self._closer: asyncio.Future[None] | None = None
        self._sender = asyncio.create_task(self._send_loop(), name=f"send-{player_id}")

    def push(self, text: str) -> bool:
        """Queue a frame; False if the queue is full (the caller drops the connection)."""
        if self.closed:
            return True
        try:
            self.queue.put_nowait(text)
        except asyncio.QueueFull:
            return False
        return True

    async def _send_loop(self) -> None:
        try:
            while True:
                text = await self.queue.get()
                if text is None:
                    break
                await self.websocket.send_text(text)
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass  # the socket went away; the receive side notices and cleans up
        finally:
            if self.close_code is not None:
                with contextlib.suppress(Exception):
                    await self.websocket.close(self.close_code)

    def close(self, code: int) -> None:
        """Send what is queued, then close with ``code`` (a full queue closes at once)."""
        if self.closed:
            return
        self.closed = True
        self.close_code = code
        try:
            self.queue.put_nowait(None)
        except asyncio.QueueFull:
            self._sender.cancel()
            self._closer = asyncio.ensure_future(self._close_now(code))

    async def _close_now(self, code: int) -> None:
        with contextlib.suppress(Exception):
            await self.websocket.close(code)

    async def wait_closed(self, timeout: float = 2.0) -> None:
        with contextlib.suppress(TimeoutError, asyncio.CancelledError):
            await asyncio.wait_for(asyncio.shield(self._sender), timeout)
