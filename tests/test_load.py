"""``fairwalk bots``: the plan's bounds and the summary of a run."""

from __future__ import annotations

import pytest

from clients.errors import LoadPlanError
from clients.sim_client.bot import Bot
from clients.sim_client.load import (
    LoadPlan,
    _merge,
    check_loopback,
    format_summary,
    run_load,
    summarise,
)


def test_only_loopback_servers_and_bounded_plans() -> None:
    check_loopback("http://127.0.0.1:8000")
    check_loopback("http://localhost:1")
    check_loopback("http://[::1]:8000")
    for far in ("http://10.0.0.1:8000", "http://example.org", "http://:80"):
        with pytest.raises(LoadPlanError, match="on this machine"):
            check_loopback(far)
    with pytest.raises(LoadPlanError, match="at most 2000 bots"):
        run_load(LoadPlan(server="http://127.0.0.1:1", rooms=100, players=21))
    with pytest.raises(LoadPlanError, match="duration"):
        run_load(LoadPlan(server="http://127.0.0.1:1", rooms=1, players=1, duration=0))


def _bot(room: str, resets: dict[int, float], rtts: list[float]) -> tuple[str, Bot]:
    bot = Bot("http://127.0.0.1:1", room, "sp")
    bot.stats.reset_received = dict(resets)
    bot.stats.resets = len(resets)
    bot.stats.rtts = rtts
    bot.stats.poses_sent = 900
    bot.stats.errors["rate_limited"] = 1
    return room, bot


def test_the_summary_measures_skew_per_room_and_merges_across_processes() -> None:
    one = [
        _bot("r1", {1: 10.000, 2: 20.000}, [0.001, 0.002]),
        _bot("r1", {1: 10.004, 2: 20.001}, [0.003]),
        _bot("r2", {1: 50.0}, [0.004]),  # alone in its room: no skew
    ]
    s = summarise(one, elapsed=10.0, raw=True)
    assert s["bots"] == 3 and s["poses_per_s"] == pytest.approx(270.0)
    assert s["reset_skew_ms"]["max"] == pytest.approx(4.0)
    assert s["errors"] == {"rate_limited": 3}
    assert s["ping_ms"]["max"] == pytest.approx(4.0)
    merged = _merge([s, summarise([_bot("r3", {}, [0.010])], elapsed=5.0, raw=True)])
    assert merged["bots"] == 4 and merged["elapsed"] == 10.0
    assert merged["ping_ms"]["max"] == pytest.approx(10.0)
    assert merged["errors"] == {"rate_limited": 4}
    text = format_summary(merged)
    assert "bots 4" in text and "resets 3" in text  # per room: 2 + 1 + 0, not per bot


def test_bots_against_no_server_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from fairwalk.cli import main

    assert main(["bots", "--server", "http://127.0.0.1:1", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no FairWalk service answered" in err


def test_the_bots_json_summary_has_null_where_a_number_is_missing() -> None:
    import json

    from fairwalk.cli import _json_safe

    summary = {"ping_ms": {"p50": float("nan"), "p99": float("inf")}, "poses": [1.5, float("nan")]}
    text = json.dumps(_json_safe(summary), allow_nan=False)
    assert json.loads(text) == {"ping_ms": {"p50": None, "p99": None}, "poses": [1.5, None]}
