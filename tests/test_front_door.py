"""`fairwalk serve` (what `make run` starts) comes up on the embedded store and stops cleanly."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_starts_answers_and_shuts_down(tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "FAIRWALK_DATA_DIR": str(tmp_path / "data")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "fairwalk", "serve", "--port", str(port)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 60  # a busy machine, a cold cache: only a failure waits
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                    assert json.loads(r.read())["status"] == "ok"
                    break
            except OSError:
                assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
                assert time.monotonic() < deadline, "the service did not come up"
                time.sleep(0.1)
        assert (tmp_path / "data" / "fairwalk.sqlite3").exists()
        assert (tmp_path / "data" / "secret.key").stat().st_mode & 0o077 == 0
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            # uvicorn shuts down gracefully, then re-raises the signal it caught.
            assert proc.wait(timeout=15) in (0, -signal.SIGINT)
        finally:
            if proc.poll() is None:
                proc.kill()
            if proc.stdout:
                proc.stdout.close()


def test_serve_logs_one_json_line_per_room_event(tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "FAIRWALK_DATA_DIR": str(tmp_path / "data")}
    cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port), "--log-format", "json"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60  # a busy machine, a cold cache: only a failure waits
        while True:
            try:
                req = urllib.request.Request(
                    f"http://127.0.0.1:{port}/v1/rooms", data=b"{}", method="POST",
                    headers={"Content-Type": "application/json"},
                )  # fmt: skip
                with urllib.request.urlopen(req, timeout=1) as r:
                    room = json.loads(r.read())["id"]
                    break
            except OSError:
                assert proc.poll() is None
                assert time.monotonic() < deadline, "the service did not come up"
                time.sleep(0.1)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        err = proc.stderr.read().decode() if proc.stderr else ""
        if proc.stderr:
            proc.stderr.close()
    lines = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    created = [x for x in lines if x.get("kind") == "room_created"]
    assert created and created[0]["room"] == room and created[0]["level"] == "info"


def test_the_readme_lists_every_setting_as_the_code_defines_it() -> None:
    from server.shell.settings import settings_table

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    start, end = "<!-- settings:start -->\n", "\n<!-- settings:end -->"
    shown = readme[readme.index(start) + len(start) : readme.index(end)]
    assert shown == settings_table(), "run `fairwalk settings` and paste it into the README"


def test_a_bad_setting_stops_serve_with_one_line_naming_it() -> None:
    env = {**os.environ, "FAIRWALK_PORT": "eighty"}
    done = subprocess.run(
        [sys.executable, "-m", "fairwalk", "serve"], env=env, capture_output=True, text=True
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "fairwalk serve: FAIRWALK_PORT: Input should be a valid integer, unable to parse "
        "string as an integer"
    ]


def test_empty_variables_count_as_unset() -> None:
    from server.shell.settings import Settings

    s = Settings.from_env({"FAIRWALK_INSECURE": "", "FAIRWALK_DATA_DIR": "", "FAIRWALK_PORT": ""})
    assert s.insecure is False and s.data_dir == Path("data") and s.port == 8000
    assert Settings.from_env({"FAIRWALK_INSECURE": "false"}).insecure is False
