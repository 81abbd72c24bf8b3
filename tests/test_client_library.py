"""The browser client library: its TypeScript declarations check the README's example
(and refuse a wrong one), and the service serves the module."""

from __future__ import annotations

import subprocess
from pathlib import Path

from tests.live_server import live_server
from tests.wsclient import http

WEB = Path(__file__).resolve().parent.parent / "clients" / "web"
TSC = WEB / "node_modules" / ".bin" / "tsc"
FLAGS = ["--noEmit", "--strict", "--target", "es2022", "--module", "es2022",
         "--moduleResolution", "bundler", "--lib", "es2022,dom"]  # fmt: skip


def tsc(*sources: Path) -> subprocess.CompletedProcess[str]:
    assert TSC.exists(), "clients/web/node_modules is missing: `make test` runs npm ci there"
    return subprocess.run(
        [str(TSC), *FLAGS, *map(str, sources)], capture_output=True, text=True, timeout=120
    )


def test_the_example_type_checks_and_a_wrong_call_does_not(tmp_path: Path) -> None:
    # One compiler run for both (its start is most of its time): every error it reports
    # must be the wrong call's, so the example itself checks clean.
    wrong = WEB / "wrong.example.ts"
    wrong.write_text(
        'import { FairWalkClient } from "./fairwalk.js";\n'
        "new FairWalkClient().pose({ x: 1, y: 2 }, { x: 0, y: 0, heading: 0 });\n"
    )
    try:
        done = tsc(WEB / "example.ts", wrong)
    finally:
        wrong.unlink()
    errors = [line for line in done.stdout.splitlines() if ": error TS" in line]
    assert done.returncode != 0 and errors, done.stdout
    assert all("wrong.example.ts(" in line for line in errors), done.stdout
    assert "heading" in done.stdout


def test_the_readme_shows_the_example_as_it_is_checked() -> None:
    readme = (WEB.parent.parent / "README.md").read_text()
    example = (WEB / "example.ts").read_text()
    assert example.strip() in readme


def test_the_service_serves_the_module(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:
        status, text = http("GET", f"{server.http}/client/fairwalk.js")
        assert status == 200 and "export class FairWalkClient" in text


def test_reconnects_replace_the_old_socket_and_a_failed_one_rejects() -> None:
    done = subprocess.run(
        ["node", "reconnect.test.mjs"], cwd=WEB, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_a_broken_server_cannot_poison_the_client() -> None:
    done = subprocess.run(
        ["node", "hostile.test.mjs"], cwd=WEB, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
