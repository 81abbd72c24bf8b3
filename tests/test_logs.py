"""The service's text log keeps one event to a line, whatever the players are called."""

from __future__ import annotations

import logging

import pytest

from server.shell import logs


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.mark.parametrize(
    ("name", "shown"),
    [
        ("eve", "name=eve"),
        ("Zoë", "name=Zoë"),
        ("eve kind=leave", 'name="eve kind=leave"'),
        ('say "hi"', 'name="say \\"hi\\""'),
        ("eve\n2026-01-01 ERROR forged", 'name="eve\\n2026-01-01 ERROR forged"'),
        ("a\u2028b\rc\x1b[31m", 'name="a\\u2028b\\rc\\x1b[31m"'),
    ],
)
def test_a_name_stays_on_its_line(name: str, shown: str) -> None:
    seen = _Records()
    level = logs.EVENTS.level
    logs.EVENTS.addHandler(seen)  # on the logger itself: configure() stops propagation
    logs.EVENTS.setLevel(logging.INFO)
    try:
        logs.event("rm_1", "join", "pl_1", {"name": name, "missing": ["pl_2"]})
    finally:
        logs.EVENTS.removeHandler(seen)
        logs.EVENTS.setLevel(level)
    (record,) = seen.records
    line = record.getMessage()
    assert "\n" not in line and "\r" not in line and "\u2028" not in line
    assert line.startswith("room=rm_1 kind=join player=pl_1 ")
    assert shown in line
    assert record.fields["name"] == name  # type: ignore[attr-defined]  # JSON lines: as is
