"""The Docker image's file set is enough to serve: a wheel built from exactly the files
docker/Dockerfile copies, imported from nowhere else, answers /healthz and its pages."""

from __future__ import annotations

import fnmatch
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
import zipfile
from pathlib import Path, PurePosixPath

ROOT = Path(__file__).resolve().parent.parent


def ignored_patterns() -> list[str]:
    """.dockerignore's patterns, as the engine reads them (comments and blanks aside)."""
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    return [line.strip() for line in lines if line.strip() and not line.startswith("#")]


def is_ignored(rel: str, patterns: list[str]) -> bool:
    """Whether the engine leaves ``rel`` out of the build context: a pattern matches the
    path or a folder above it, and ``**/`` matches any depth."""
    parts = PurePosixPath(rel).parts
    prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
    for pattern in patterns:
        bare = pattern.removeprefix("**/")
        for prefix in prefixes:
            if fnmatch.fnmatchcase(prefix, pattern) or (
                bare != pattern and fnmatch.fnmatchcase(PurePosixPath(prefix).name, bare)
            ):
                return True
    return False


def copy_context(dest: Path) -> None:
    """The files the Dockerfile's COPY lines take from the build context."""
    patterns = ignored_patterns()
    for rel in copied_paths():
        src = ROOT / rel
        files = [src] if src.is_file() else sorted(p for p in src.rglob("*") if p.is_file())
        for path in files:
            inner = path.relative_to(ROOT).as_posix()
            if not is_ignored(inner, patterns):
                (dest / inner).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(path, dest / inner)


def test_the_context_leaves_out_what_the_image_does_not_need() -> None:
    patterns = ignored_patterns()
    # IWER and the other npm packages are for the browser tests, not the service.
    assert is_ignored("clients/web/node_modules/iwer/package.json", patterns)
    assert is_ignored("server/__pycache__/app.cpython-311.pyc", patterns)
    assert not is_ignored("clients/web/package.json", patterns)
    assert not is_ignored("server/static/play.js", patterns)


def copied_paths() -> list[str]:
    paths = []
    for line in (ROOT / "docker" / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            paths += line.split()[1:-1]
    return paths


def test_the_image_file_set_builds_and_serves(tmp_path: Path) -> None:
    context = tmp_path / "context"
    copy_context(context)
    assert (context / "experiments").is_dir()  # `fairwalk` imports it
    wheels = tmp_path / "wheels"
    # The build the image's `pip install` runs: the pyproject's backend, called as pip calls
    # it (PEP 517's build_wheel), in the context alone.
    build = "import setuptools.build_meta as b, sys; b.build_wheel(sys.argv[1])"
    subprocess.run(
        [sys.executable, "-c", build, str(wheels)], cwd=context, check=True, timeout=120,
        capture_output=True,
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
        # The wheel's copies of the kernels have no numba cache: the workers' forkserver
        # compiles them before the service answers, a minute or more while the rest of
        # the suite shares the machine (under 15 s alone).
        deadline = time.monotonic() + 180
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
        proc.wait(timeout=60)
