"""What routes need: the service, who is calling (API keys and roles), allowed origins,
and JSON without infinities.

Keys work as game backends use them (Photon's custom authentication, Colyseus' onAuth):
the game's own backend holds a ``server`` key (create and delete rooms and spaces, reserve
seats, read events); dashboards and spectators a ``read`` key. Headsets hold neither:
they present the seat token their backend obtained for them. With no key configured the
service is open (every caller counts as ``server``), which only ``--insecure`` allows
beyond loopback.
"""

from __future__ import annotations

import enum
import hashlib
import math
from dataclasses import dataclass
from typing import Annotated, Any
from urllib.parse import urlsplit

from fastapi import Depends, HTTPException
from starlette.requests import HTTPConnection

from server.shell.service import Service


class Role(enum.StrEnum):
    SERVER = "server"
    READ = "read"


@dataclass(frozen=True)
class Caller:
    key: str | None  # the key's id; None: the service is open
    role: Role


class KeyConfigError(ValueError):
    """An ``api_keys`` entry that is not ``role:key``."""


def parse_keys(entries: tuple[str, ...]) -> dict[str, tuple[str, Role]]:
    """Keys by the hex SHA-256 of the key: ``{digest: (key id, role)}``; the key id (the
    digest's first 12 characters) is what quotas and logs name, never the key."""
    keys: dict[str, tuple[str, Role]] = {}
    for entry in entries:
        role, sep, key = entry.partition(":")
        if not sep or role not in Role.__members__.values() or len(key) < 16:
            raise KeyConfigError(
                f"api key entries are 'server:<key>' or 'read:<key>' with keys of 16 "
                f"characters or more; got {entry[:12]!r}..."
            )
        digest = hashlib.sha256(key.encode()).hexdigest()
        keys[digest] = (digest[:12], Role(role))
    return keys


def service(conn: HTTPConnection) -> Service:
    found: Service = conn.app.state.service
    return found


def identify(conn: HTTPConnection) -> Caller:
    """The caller's key and role: ``Authorization: Bearer``, ``X-API-Key``, or (for
    browser WebSockets, which cannot set headers) a ``key`` query parameter."""
    keys: dict[str, tuple[str, Role]] = conn.app.state.api_keys
    if not keys:
        return Caller(None, Role.SERVER)
    auth = conn.headers.get("authorization", "")
    presented = (
        auth.removeprefix("Bearer ").strip()
        if auth.startswith("Bearer ")
        else conn.headers.get("x-api-key")
    )
    if not presented and conn.scope["type"] == "websocket":
        # Only where no header can be set: in a URL a key ends up in logs and Referers.
        presented = conn.query_params.get("key")
    if not presented:
        raise HTTPException(401, "this needs an API key (Authorization: Bearer <key>)")
    # Keys are looked up by their digest: the comparison time says nothing about a key.
    found = keys.get(hashlib.sha256(presented.encode()).hexdigest())
    if found is None:
        raise HTTPException(401, "unknown API key")
    return Caller(found[0], found[1])


def reader(caller: Annotated[Caller, Depends(identify)]) -> Caller:
    return caller  # any valid key reads


def writer(caller: Annotated[Caller, Depends(identify)]) -> Caller:
    if caller.role is not Role.SERVER:
        raise HTTPException(403, "this needs a server key (the read key only reads)")
    return caller


def origin_allowed(conn: HTTPConnection) -> bool:
    """A browser may open a WebSocket from the service's own pages or an allowed origin;
    clients that send no Origin (headsets, bots, backends) are not browsers."""
    origin = conn.headers.get("origin")
    if origin is None:
        return True
    allowed: tuple[str, ...] = conn.app.state.service.settings.cors_origins
    if origin in allowed or "*" in allowed:
        return True
    try:
        netloc = urlsplit(origin).netloc
    except ValueError:  # "http://[" and the like: no origin anyone could allow
        return False
    return netloc == conn.headers.get("host")


def finite(value: Any) -> Any:
    """JSON has no infinity: report unbounded numbers as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite(v) for v in value]
    return value


ServiceDep = Annotated[Service, Depends(service)]
ReaderDep = Annotated[Caller, Depends(reader)]
WriterDep = Annotated[Caller, Depends(writer)]
