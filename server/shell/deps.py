"""What every route needs: the service, the admin check, and JSON without infinities."""

from __future__ import annotations

import math
import secrets
from typing import Annotated, Any

from fastapi import Header, HTTPException, Request

from server.shell.service import Service


def service(request: Request) -> Service:
    found: Service = request.app.state.service
    return found


def admin(request: Request, authorization: Annotated[str | None, Header()] = None) -> None:
    token = service(request).settings.admin_token
    if token is None:
        return
    if authorization is None or not secrets.compare_digest(
        authorization.encode(), f"Bearer {token}".encode()
    ):
        raise HTTPException(401, "this needs the admin token (Authorization: Bearer ...)")


def finite(value: Any) -> Any:
    """JSON has no infinity: report unbounded numbers as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite(v) for v in value]
    return value
