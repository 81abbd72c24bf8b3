"""The Docker image's file set is enough to serve: a wheel built from exactly the files
docker/Dockerfile copies, imported from nowhere else, answers /healthz and its pages."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def copied_paths() -> list[str]:
    paths = []
    for line in (ROOT / "docker" / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            paths += line.split()[1:-1]
    return paths


def test_the_image_file_set_builds_and_serves(tmp_path: Path) -> None:
    context = tmp_path / "context"
    for rel in copied_paths():
        src = ROOT / rel
        if src.is_dir():
            shutil.copytree(src, context / rel, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            context.mkdir(exist_ok=True)
            shutil.copy(src, context / rel)
    assert (context / "experiments").is_dir()  # `fairwalk` imports it
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(wheels), str(context)],
        check=True, timeout=120,
    )  # fmt: skip
    site = tmp_path / "site"
    [wheel] = wheels.glob("*.whl")
    zipfile.ZipFile(wheel).extractall(site)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("FAIRWALK_")}
    env["PYTHONPATH"] = str(site)  # the wheel's files, ahead of the checkout's editable install
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port), "--data-dir", "d"]
    proc = subprocess.Popen(cmd, cwd=run_dir, env=env, stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                    assert r.status == 200
                break
            except OSError:
                assert proc.poll() is None, "the server exited"
                assert time.monotonic() < deadline, "the server did not answer"
                time.sleep(0.2)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/play", timeout=5) as r:
            assert b"FairWalk player" in r.read()  # the pages are in the wheel too
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/client/fairwalk.js", timeout=5) as r:
            assert b"FairWalkClient" in r.read()  # and the client library they import
        probe_code = "import server, sys; print(server.__file__)"
        where = subprocess.run(
            [sys.executable, "-c", probe_code], env=env, cwd=run_dir, capture_output=True,
            text=True, check=True,
        ).stdout  # fmt: skip
        assert where.startswith(str(site))
    finally:
        proc.terminate()
        proc.wait(timeout=20)
