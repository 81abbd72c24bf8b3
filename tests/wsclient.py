"""Small test clients: HTTP through urllib, players through the websockets client."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

import websockets
from websockets.asyncio.client import ClientConnection

from clients.http import request


def http(
    method: str, url: str, body: Any = None, headers: dict[str, str] | None = None
) -> tuple[int, Any]:
    return request(method, url, body, headers=headers)


async def ahttp(
    method: str, url: str, body: Any = None, headers: dict[str, str] | None = None
) -> tuple[int, Any]:
    return await asyncio.to_thread(http, method, url, body, headers)


def raw_http(
    method: str, url: str, data: bytes, headers: dict[str, str] | None = None
) -> tuple[int, Any]:
    """A request with a body sent exactly as given (not JSON-encoded by us)."""
    return request(method, url, headers=headers, raw=data)


OPEN: list[ClientConnection] = []


async def close_all() -> None:
    """Close every client socket a test opened (even when the test failed)."""
    while OPEN:
        ws = OPEN.pop()
        await ws.close()


def run(scenario: Any, timeout: float) -> None:
    """Run an async scenario with a deadline, closing its sockets afterwards."""

    async def main() -> None:
        try:
            await asyncio.wait_for(scenario(), timeout)
        finally:
            await close_all()

    asyncio.run(main())


async def connect(url: str) -> ClientConnection:
    ws = await websockets.connect(url, open_timeout=5, close_timeout=2)
    OPEN.append(ws)
    return ws


class Player:
    """One headset: a WebSocket whose frames a background task reads as they arrive (a
    real headset never stops reading: unread frames would hold the socket back)."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.received: list[dict[str, Any]] = []  # everything, in order
        self.pending: list[dict[str, Any]] = []  # not yet taken by expect()
        self.world: dict[str, Any] | None = None  # the latest world snapshot
        self.seq = 0
        self.welcome: dict[str, Any] = {}
        self.last_pose = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._arrived = asyncio.Event()
        self._closed: websockets.ConnectionClosed | None = None
        self._reader = asyncio.create_task(self._read())

    async def _read(self) -> None:
        try:
            async for raw in self.ws:
                msg: dict[str, Any] = json.loads(raw)
                self.received.append(msg)
                if msg["type"] == "world":
                    self.world = msg
                    continue  # snapshots are kept as the latest, not queued
                self.pending.append(msg)
                self._arrived.set()
        except websockets.ConnectionClosed as exc:
            self._closed = exc
        if self._closed is None:
            self._closed = websockets.ConnectionClosedOK(None, None)
        self._arrived.set()

    @classmethod
    async def join(cls, ws_url: str, **hello: Any) -> Player:
        player = cls(await connect(ws_url))
        await player.send(type="hello", protocol=1, **hello)
        player.welcome = await player.expect("welcome")
        return player

    async def send(self, **message: Any) -> None:
        await self.ws.send(json.dumps(message))

    async def send_raw(self, raw: str | bytes) -> None:
        await self.ws.send(raw)

    async def pose(
        self, x: float, y: float, heading: float, vx: float, vy: float, **extra: Any
    ) -> None:
        self.seq += 1
        self.last_pose = (x, y, heading, vx, vy)
        await self.send(
            type="pose",
            seq=self.seq,
            t=0.0,
            physical={"x": x, "y": y, "heading": heading},
            virtual={"x": vx, "y": vy, "heading": heading},
            **extra,
        )

    async def finish_reset(self, reset: dict[str, Any], seconds: float = 0.4) -> None:
        """Turn on the spot to the reset's heading, as a person would, then say done."""
        x, y, h, vx, vy = self.last_pose
        turn = math.remainder(reset["heading"] - h, 2 * math.pi)
        steps = 8
        for i in range(1, steps + 1):
            await asyncio.sleep(seconds / steps)
            await self.pose(x, y, h + turn * i / steps, vx, vy)
        await self.send(type="reset_done", reset_id=reset["reset_id"])

    async def expect(self, kind: str, timeout: float = 5.0) -> dict[str, Any]:
        """The next message of ``kind`` not yet taken, waiting up to ``timeout``; raises
        ``ConnectionClosed`` once the socket closed without one."""
        async with asyncio.timeout(timeout):
            while True:
                for i, msg in enumerate(self.pending):
                    if msg["type"] == kind:
                        return self.pending.pop(i)
                if self._closed is not None:
                    raise self._closed
                self._arrived.clear()
                await self._arrived.wait()

    async def poll(self) -> None:
        """Let frames that have arrived be read (they land in ``pending``)."""
        await asyncio.sleep(0.001)

    async def close(self) -> None:
        await self.ws.close()


async def seat(
    base: str, room_id: str, space_id: str, name: str, headers: dict[str, str] | None = None
) -> dict[str, Any]:
    status, body = await ahttp(
        "POST", f"{base}/v1/rooms/{room_id}/seats", {"name": name, "space_id": space_id}, headers
    )
    assert status == 201, body
    return body  # type: ignore[no-any-return]


async def new_space(
    base: str, width: float, depth: float, name: str = "", headers: dict[str, str] | None = None
) -> str:
    status, body = await ahttp(
        "POST",
        f"{base}/v1/spaces",
        {
            "name": name or f"{width}x{depth}",
            "boundary": [[0, 0], [width, 0], [width, depth], [0, depth]],
        },
        headers,
    )
    assert status == 201, body
    return str(body["id"])


async def new_room(base: str, headers: dict[str, str] | None = None, **config: Any) -> str:
    status, body = await ahttp("POST", f"{base}/v1/rooms", config, headers)
    assert status == 201, body
    return str(body["id"])


async def walk_to_wall(p: Player, y: float = 1.5) -> None:
    """Walk +x from the middle of a 3 m room at 1 m/s, 20 poses a second, until reset."""
    x = 1.5
    for _ in range(60):
        x += 0.05
        await p.pose(x, y, 0.0, x, 0.0)
        await asyncio.sleep(0.05)
        await p.poll()
        if any(m["type"] == "reset" for m in p.received):
            return
