"""The one JSON-over-HTTP helper the bots, the benchmarks and the tests share (urllib:
blocking, so async code runs it in a thread)."""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from typing import Any

from clients.errors import HttpError, UnreachableError

MAX_REDIRECTS = 3


def _safe(url: str, location: str) -> bool:
    """Follow to http(s) only, and never from https down to http (keys travel along)."""
    to = urllib.parse.urlparse(location).scheme
    return to in ("http", "https") and not (
        urllib.parse.urlparse(url).scheme == "https" and to == "http"
    )


def request(
    method: str,
    url: str,
    body: Any = None,
    *,
    headers: dict[str, str] | None = None,
    timeout: float = 10.0,
    raw: bytes | None = None,
    hops: int = 0,
) -> tuple[int, Any]:
    """``(status, body)``; the body is parsed JSON, or text where it is not JSON. ``raw``
    sends bytes exactly as given instead of ``body`` encoded as JSON."""
    data = raw if raw is not None else None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        url,
        data=data,
        method=method,
        headers={"Content-Type": "application/json", **(headers or {})},
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            raw, status = r.read(), r.status
    except urllib.error.HTTPError as exc:
        location = exc.headers.get("Location")
        if location:
            location = urllib.parse.urljoin(url, location)
        if exc.code in (307, 308) and location and hops < MAX_REDIRECTS and _safe(url, location):
            # A room on another process of a cluster: the same request, there (urllib
            # follows a 307 only for GET).
            return request(
                method, location, body, headers=headers, timeout=timeout, raw=raw, hops=hops + 1
            )
        raw, status = exc.read(), exc.code
    except (urllib.error.URLError, OSError) as exc:  # refused, unresolvable, timed out
        raise UnreachableError(url, getattr(exc, "reason", exc)) from None
    text = raw.decode()
    try:
        return status, json.loads(text) if text else None
    except json.JSONDecodeError:
        return status, text


def call(method: str, url: str, body: Any = None, *, timeout: float = 10.0) -> Any:
    """The parsed body of a successful call; :class:`HttpError` for any other status."""
    status, parsed = request(method, url, body, timeout=timeout)
    if not 200 <= status < 300:
        raise HttpError(method, url, status, parsed)
    return parsed
