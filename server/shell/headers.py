"""Security headers on every answer, and a content security policy on the pages.

The pages load only their own modules (no inline script) and talk to the service's own
HTTP API and to WebSockets (a cluster may seat a player on another process, hence any
``ws:``/``wss:``). Inline ``style`` attributes stay allowed. No page may be framed by
another site (clickjacking of Save or Join), and no answer is sniffed as another type.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

PAGES = frozenset({"/", "/play", "/spaces/new"})
PAGE_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; connect-src 'self' ws: wss:; frame-ancestors 'none'; "
    "base-uri 'none'; form-action 'self'; object-src 'none'"
)
EVERYWHERE = [
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
]


class SecurityHeaders:
    """Pure ASGI (no BaseHTTPMiddleware): it adds headers and never touches a body."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = EVERYWHERE
        if scope["path"] in PAGES:
            extra = [*EVERYWHERE, (b"content-security-policy", PAGE_POLICY.encode())]

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *extra]
            await send(message)

        await self.app(scope, receive, with_headers)
