"""One shape for every HTTP error: RFC 9457 problem details (``application/problem+json``).

``{"type", "title", "status", "detail", "code"}``; ``code`` is stable and shares its
namespace with the WebSocket error codes, ``detail`` is one readable line (validation
errors name each field, the structured list stays under ``errors``).
"""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

from fastapi import HTTPException, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

TYPE_BASE = "https://github.com/fairwalk/fairwalk/blob/main/docs/protocol.md#"

# The code of an error raised without one, by status.
DEFAULT_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "body_too_large",
    422: "invalid_request",
    429: "quota_exceeded",
    503: "busy",
}


class ApiError(HTTPException):
    """An HTTP error with its stable ``code``."""

    def __init__(
        self, status: int, detail: str, code: str, headers: dict[str, str] | None = None
    ) -> None:
        super().__init__(status, detail, headers)
        self.code = code


def problem(status: int, detail: str, code: str | None = None, **extra: Any) -> JSONResponse:
    code = code or DEFAULT_CODES.get(status, "error")
    body = {
        "type": TYPE_BASE + code,
        "title": HTTPStatus(status).phrase,
        "status": status,
        "detail": detail,
        "code": code,
        **extra,
    }
    return JSONResponse(jsonable_encoder(body), status, media_type="application/problem+json")


async def http_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if type(exc).__module__ == "starlette.middleware.body_limit":
        raise exc  # the body limit's own signal: its middleware answers (413), not us
    code = exc.code if isinstance(exc, ApiError) else None
    detail = str(exc.detail)
    if exc.status_code == 400 and isinstance(exc.__cause__, RecursionError | ValueError):
        # FastAPI's "There was an error parsing the body" names nothing; its cause does
        # (JSON nested past what the parser recurses into, or a body that is not UTF-8).
        detail = f"the body could not be read as JSON: {exc.__cause__}"
    response = problem(exc.status_code, detail, code)
    for name, value in (exc.headers or {}).items():
        response.headers[name] = value
    return response


async def invalid_request(_: Request, exc: Exception) -> JSONResponse:
    """A 422 whose ``detail`` names each bad field (what, where, what was given)."""
    assert isinstance(exc, RequestValidationError)
    errors = exc.errors()
    parts = []
    for err in errors[:5]:
        if err["type"] == "json_invalid":  # FastAPI's loc is (body, character): say so
            reason = (err.get("ctx") or {}).get("error", "not JSON")
            parts.append(f"the body is not JSON: {reason} at character {err['loc'][-1]}")
            continue
        where = ".".join(str(p) for p in err["loc"])
        given = repr(err.get("input"))
        given = given if len(given) <= 40 else given[:37] + "..."
        parts.append(f"{where}: {err['msg']} (got {given})")
    detail = "; ".join(parts) + (f"; and {len(errors) - 5} more" if len(errors) > 5 else "")
    listed = [{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in errors]
    return problem(422, detail, "invalid_request", errors=listed)


class PlainTooLargeAsProblem:
    """Starlette's body limit middleware answers 413 itself, in plain text, outside the
    exception handlers: rewritten here (the middleware just outside it) as the same
    problem every other error is, naming the limit."""

    def __init__(self, app: ASGIApp, max_body: int) -> None:
        self.app = app
        body = problem(413, f"the request body is over {max_body} bytes", "body_too_large")
        self._body = bytes(body.body)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        replaced = False

        async def send_problem(message: Message) -> None:
            nonlocal replaced
            if message["type"] == "http.response.start" and message["status"] == 413:
                headers = dict(message.get("headers", []))
                if headers.get(b"content-type", b"").startswith(b"text/plain"):
                    replaced = True
                    await send({
                        "type": "http.response.start",
                        "status": 413,
                        "headers": [
                            (b"content-type", b"application/problem+json"),
                            (b"content-length", str(len(self._body)).encode()),
                        ],
                    })  # fmt: skip
                    await send({"type": "http.response.body", "body": self._body})
                    return
            if not replaced:  # else: the plain text's own body, already replaced
                await send(message)

        await self.app(scope, receive, send_problem)
