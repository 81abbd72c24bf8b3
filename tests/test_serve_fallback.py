"""``fairwalk serve`` falls back on its event loop without compiling anything: a real
server process whose every reset decision is late (a deadline of a microsecond), two bots
walking into its walls, and the process's own memory map read afterwards."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clients.http import request
from clients.sim_client.load import LoadPlan, run_load

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _metric(text: str, name: str) -> float:
    values = [float(line.split()[-1]) for line in text.splitlines() if line.startswith(name)]
    return sum(values)


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc (Linux)")
def test_the_fallback_heading_compiles_nothing_in_the_service_process(tmp_path: Path) -> None:
    port = _free_port()
    env = {
        **os.environ, "PYTHONPATH": str(ROOT), "FAIRWALK_DECISION_DEADLINE": "0.000001",
    }  # fmt: skip
    cmd = [sys.executable, "-m", "fairwalk", "serve", "--port", str(port), "--data-dir",
           str(tmp_path)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, "fairwalk serve exited"
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "fairwalk serve did not start"
                time.sleep(0.1)
        fallbacks = 0.0
        for _ in range(3):  # a 5 m room: a bot meets a wall within a few seconds
            plan = LoadPlan(server=base, rooms=1, players=2, rate=60.0, duration=4.0)
            run_load(plan, live=False)
            status, text = request("GET", f"{base}/metrics")
            assert status == 200, text
            fallbacks = _metric(text, "fairwalk_fallback_resets_total")
            if fallbacks >= 1:
                break
        assert fallbacks >= 1, "no reset fell back"
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        assert "llvmlite" not in maps and "numba" not in maps
    finally:
        proc.terminate()
        proc.wait(30)
