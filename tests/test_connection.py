"""A reader that stops reading is dropped instead of stalling the room."""

from __future__ import annotations

import asyncio
from typing import Any

from server.shell.connection import Connection


class StuckSocket:
    """A WebSocket whose peer never reads: every send blocks forever."""

    def __init__(self) -> None:
        self.sent: list[str] = []
        self.closed_with: int | None = None

    async def send_text(self, text: str) -> None:
        self.sent.append(text)
        await asyncio.Event().wait()

    async def close(self, code: int = 1000) -> None:
        self.closed_with = code


def test_full_queue_reports_the_slow_reader_and_close_does_not_hang() -> None:
    async def scenario() -> None:
        sock = StuckSocket()
        conn = Connection(sock, "p", maxsize=4)  # type: ignore[arg-type]
        assert conn.push("first")
        await asyncio.sleep(0.01)  # the sender takes it and blocks in send
        assert [conn.push(f"m{i}") for i in range(5)] == [True] * 4 + [False]
        conn.close(1008)
        await asyncio.wait_for(conn.wait_closed(), 3)
        await asyncio.sleep(0.01)
        assert sock.closed_with == 1008

    asyncio.run(asyncio.wait_for(scenario(), 5))


def test_healthy_reader_gets_everything_in_order() -> None:
    async def scenario() -> list[Any]:
        class Sink(StuckSocket):
            async def send_text(self, text: str) -> None:
                self.sent.append(text)

        sock = Sink()
        conn = Connection(sock, "p", maxsize=4)  # type: ignore[arg-type]
        for i in range(20):
            assert conn.push(str(i))
            await asyncio.sleep(0)
        conn.close(1000)
        await conn.wait_closed()
        return sock.sent

    assert asyncio.run(scenario()) == [str(i) for i in range(20)]
