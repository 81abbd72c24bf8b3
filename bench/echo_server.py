"""A bare uvicorn WebSocket echo server: the baseline for bench_server.py. With ``--sink``
it parses each frame's JSON and answers nothing: the baseline for bench_transport.py (a
headset's poses get no answer from FairWalk either)."""

from __future__ import annotations

import sys
from typing import Any

import orjson
import uvicorn

SINK = "--sink" in sys.argv


async def app(scope: dict[str, Any], receive: Any, send: Any) -> None:
    if scope["type"] == "lifespan":
        while True:
            message = await receive()
            if message["type"] == "lifespan.startup":
                await send({"type": "lifespan.startup.complete"})
            elif message["type"] == "lifespan.shutdown":
                await send({"type": "lifespan.shutdown.complete"})
                return
    if scope["type"] != "websocket":
        return
    await receive()  # websocket.connect
    await send({"type": "websocket.accept"})
    while True:
        message = await receive()
        if message["type"] == "websocket.disconnect":
            return
        if SINK:
            orjson.loads(message.get("text") or "null")
        else:
            await send({"type": "websocket.send", "text": message.get("text")})


if __name__ == "__main__":
    uvicorn.run(
        app,
        host="127.0.0.1",
        port=int(sys.argv[1]),
        ws="websockets-sansio",
        ws_per_message_deflate=False,
        log_level="warning",
    )
