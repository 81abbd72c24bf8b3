"""The service's log: one line per join, leave, reset, resume, error and decision
fallback (logger ``fairwalk.events``), as text or, for log shippers, as JSON lines."""

from __future__ import annotations

import logging
import sys
from typing import Any

import orjson

EVENTS = logging.getLogger("fairwalk.events")
# The room log's kinds that also make a line in the service log (poses and gains do not).
LOGGED_KINDS = frozenset(
    {
        "room_created",
        "room_closed",
        "join",
        "rejoin",
        "drop",
        "leave",
        "reset_triggered",
        "reset_fallback",
        "resume",
        "slow_consumer",
        "shutdown",
    }
)


class JsonLines(logging.Formatter):
    """One JSON object a line: time, level, logger, message, and the event's fields."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "t": round(record.created, 6),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        out.update(getattr(record, "fields", {}))
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return orjson.dumps(out, default=str).decode()


def configure(level: str = "info", fmt: str = "text") -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(
        JsonLines() if fmt == "json" else logging.Formatter("%(asctime)s %(levelname)s %(message)s")
    )
    root = logging.getLogger("fairwalk")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False


def event(room_id: str, kind: str, player_id: str | None, data: dict[str, Any]) -> None:
    """A line for one of the room log's events (see :data:`LOGGED_KINDS`)."""
    fields = {"room": room_id, "kind": kind, "player": player_id, **_brief(data)}
    text = " ".join(f"{k}={_text(v)}" for k, v in fields.items() if v is not None)
    EVENTS.info(text, extra={"fields": fields})


def _text(value: Any) -> str:
    """A field's value for the text line: players choose their names, so a string with a
    space, a quote, an equals sign or anything unprintable (a newline would start a forged
    line) is quoted, with those escaped."""
    if not isinstance(value, str):
        return _escaped(str(value))
    if value and value.isprintable() and not any(c in value for c in ' "=\\'):
        return value
    return '"' + _escaped(value.replace("\\", "\\\\").replace('"', '\\"')) + '"'


def _escaped(text: str) -> str:
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)


def _brief(data: dict[str, Any]) -> dict[str, Any]:
    keep = ("reset_id", "reason", "missing", "name", "method", "seed", "code")
    return {k: data[k] for k in keep if k in data}
