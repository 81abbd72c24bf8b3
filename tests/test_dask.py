"""Sweeps on a real Dask cluster: a scheduler and workers started here on loopback."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from fairwalk.cli import main

LAYOUTS = Path(__file__).resolve().parent.parent / "experiments" / "layouts"
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-threaded worker processes."""
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    info = tmp / "scheduler.json"
    common = ["--no-dashboard"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(info), *common],
            cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert info.exists(), "the scheduler did not start"
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(info),
                 "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
                 "--local-directory", str(tmp), *common],
                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
        with Client(scheduler_file=str(info), timeout="30s") as client:  # type: ignore[no-untyped-call]
            client.wait_for_workers(2, timeout=60)
            address = str(client.scheduler.address)
        yield address
    finally:
        for p in reversed(procs):  # they keep nothing: no graceful close to wait for
            p.kill()
            p.wait(timeout=10)


def _sweep(out: Path, *extra: str) -> bytes:
    rooms = [str(LAYOUTS / "c1_1.json"), str(LAYOUTS / "d1_2.json")]
    argv = ["sim", "--spaces", *rooms, "--methods", "none", "s2c", "bottleneck", "fairwalk",
            "--trials", "3", "--distance", "25", "--out", str(out), *extra]  # fmt: skip
    assert main(argv) == 0
    return (out / "trials.csv").read_bytes()


def test_a_sweep_on_a_dask_cluster_equals_the_local_one(scheduler: str, tmp_path: Path) -> None:
    local = _sweep(tmp_path / "local", "--workers", "1")
    remote = _sweep(tmp_path / "dask", "--scheduler", scheduler)
    assert remote == local
    assert local.count(b"\n") == 1 + 4 * 3  # a header and one row per method and trial


def test_an_unreachable_scheduler_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["sim", "--spaces", str(LAYOUTS / "c1_1.json"), "--method", "none", "--trials", "1",
            "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "1",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err
