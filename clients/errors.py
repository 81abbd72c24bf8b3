"""Exceptions raised by the clients package.

Tree::

    ClientError
     +-- HttpError       the service answered an HTTP call with an error status
     +-- UnreachableError  nothing answered at the service's address
     +-- JoinRefusedError     the service refused a player's hello (the error code says why)
     +-- LoadPlanError     a load test asked for more, or elsewhere, than allowed
"""

from __future__ import annotations

from typing import Any


class ClientError(Exception):
    """Root of every error the clients raise on purpose."""


class HttpError(ClientError):
    def __init__(self, method: str, url: str, status: int, body: Any) -> None:
        detail = body.get("detail", body) if isinstance(body, dict) else body
        super().__init__(f"{method} {url} answered {status}: {detail}")
        self.status = status
        self.body = body


class UnreachableError(ClientError):
    def __init__(self, url: str, reason: object) -> None:
        super().__init__(f"no FairWalk service answered at {url}: {reason}")
        self.url = url


class JoinRefusedError(ClientError):
    """The hello was answered with ``error``; ``code`` is its code."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code


class LoadPlanError(ClientError, ValueError):
    """A load test plan out of bounds; the message names the bound."""
