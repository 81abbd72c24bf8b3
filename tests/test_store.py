"""The SQLite store's event log: rows wait in a deque for the writer thread, and none is
lost, doubled or reordered on the way (real SQLite in a temporary folder)."""

from __future__ import annotations

from pathlib import Path

import pytest

from server.shell.store import Store


def test_every_row_is_committed_once_and_in_order_by_flush_and_by_close(tmp_path: Path) -> None:
    store = Store(tmp_path / "fairwalk.db", commit_interval=0.001)
    for seq in range(1, 2001):
        store.append_events([("rm_a", seq, float(seq), "pose", "pl", {"seq": seq})])
        if seq % 500 == 0:
            store.flush()  # everything appended so far is committed when it returns
            assert [e["seq"] for e in store.events("rm_a")] == list(range(1, seq + 1))
    store.append_events([("rm_a", 2001, 2001.0, "pose", "pl", {"seq": 2001})])
    store.close()  # commits what was queued before it
    rows = list(Store(tmp_path / "fairwalk.db").events("rm_a"))
    assert [e["seq"] for e in rows] == list(range(1, 2002))
    assert rows[-1]["data"] == {"seq": 2001}


def test_a_call_with_a_row_that_will_not_encode_leaves_none_of_its_rows(tmp_path: Path) -> None:
    store = Store(tmp_path / "fairwalk.db")
    with pytest.raises(TypeError):
        store.append_events(
            [
                ("rm_a", 1, 1.0, "event", "pl", {"ok": 1}),
                ("rm_a", 2, 2.0, "event", "pl", {"bad": object()}),
            ]
        )
    store.append_events([("rm_a", 3, 3.0, "event", "pl", {"ok": 3})])
    store.flush()
    assert [e["seq"] for e in store.events("rm_a")] == [3]
    store.close()


def test_retention_deletes_the_rooms_that_ended_before_the_cutoff_with_their_logs(
    tmp_path: Path,
) -> None:
    store = Store(tmp_path / "fairwalk.db")
    for room, state, ended in [
        ("rm_live", "live", None),
        ("rm_old", "closed", 100.0),
        ("rm_cut", "interrupted", 150.0),
        ("rm_new", "closed", 900.0),
    ]:
        store.put_room(room, {}, state, 50.0)
        store.set_room_state(room, state, ended)
        store.append_events([(room, 1, 60.0, "join", "pl", {})])
    assert sorted(store.delete_ended_before(500.0).result(timeout=30)) == ["rm_cut", "rm_old"]
    assert store.room_ids() == ["rm_live", "rm_new"]
    assert [len(list(store.events(r))) for r in ("rm_live", "rm_old", "rm_new")] == [1, 0, 1]
    store.close()
