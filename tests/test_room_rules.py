"""The pure room's rules for hostile or unlucky players: reconnecting during a reset, late
decisions after the fallback, plausibility of poses, rooms that are still being seated."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rdw_core.contact import contact_distance
from rdw_core.controller import Decision, Role, UserState
from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from server.room.methods import make_room_method
from server.room.resets import safe_heading
from server.room.state import Phase, RoomConfig
from tests.spaces import star
from tests.test_room import Harness, large_table, small_table, walk_into_wall

P = ControllerParams()


def test_a_player_back_during_the_reset_gets_it_again_and_must_turn() -> None:
    h = Harness()
    h.join("a", small_table())
    h.join("b", large_table())
    h.pose("b", (4.0, 4.0, 0.0), (0.0, 0.0, 0.0))
    walk_into_wall(h)
    heading_b = h.last("b", "reset")["heading"]
    h.run(h.room.disconnect("b", h.now))
    h.inbox["b"] = []
    _, effects = h.room.reconnect(h.room.players["b"].reconnect_token, h.now)
    h.run(effects)
    assert h.last("b", "reset")["heading"] == heading_b  # sent again
    h.reset_done("a", 1)
    assert "resume" not in h.types("a")  # b is back: everyone waits for b's turn
    h.reset_done("b", 1)
    assert h.last("a", "resume")["missing"] == []
    assert h.room.players["b"].phase is Phase.WALKING


def _late(heading: float) -> Decision:
    return Decision(
        user_id="a",
        role=Role.LONGEST,
        reset_heading=heading,
        curvature=0.1,
        translation_gain=1.2,
        walk_time=3.0,
        destination=None,
        bottleneck_time=3.0,
    )


def test_late_gains_count_only_for_the_heading_the_player_was_sent() -> None:
    for offset, applied in [(0.05, True), (1.0, False)]:
        h = Harness()
        h.join("a", small_table())
        h.decide = False  # the decisions do not come in time
        walk_into_wall(h)
        h.run(h.room.fall_back(1, h.now))
        sent = h.last("a", "reset")["heading"]
        h.run(h.room.apply_reset_decisions(1, [_late(sent + offset)], h.now))
        pending = h.room.players["a"].segment.pending
        assert pending is not None
        assert (pending.curvature == 0.1) is applied, offset


def test_a_decided_heading_due_where_the_player_stands_is_turned_and_neutral() -> None:
    h = Harness()
    h.join("a", small_table())
    h.decide = False  # the decision is the test's own
    walk_into_wall(h)  # due a little ahead of the player: one more step, into the band
    vx = h.room.players["a"].motion.virt[0]
    h.now += 0.2
    h.pose("a", (2.75, 1.5, 0.0), (vx, 0.0, 0.0))
    x, y, facing = h.room.players["a"].motion.phys
    into_the_wall = replace(_late(facing), curvature=0.1, translation_gain=1.2)
    h.run(h.room.apply_reset_decisions(1, [into_the_wall], h.now))
    sent = h.last("a", "reset")["heading"]
    clearance = small_table().space.clearance(P.buffer)
    assert clearance.reset_due_one(x, y, facing)  # as the decision had it
    assert not clearance.reset_due_one(x, y, sent)
    pending = h.room.players["a"].segment.pending
    assert pending is not None and (pending.curvature, pending.translation_gain) == (0.0, 1.0)


def test_the_fallback_heading_is_the_longest_straight_walk() -> None:
    params = ControllerParams()
    corridor = SkeletonTable.build(PhysicalSpace.rectangle(6, 2), params)
    ell = SkeletonTable.build(
        PhysicalSpace([(0, 0), (6, 0), (6, 2), (2, 2), (2, 6), (0, 6)]), params
    )
    fine = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    for table, (x, y) in [(corridor, (3.0, 1.55)), (corridor, (5.55, 1.0)), (ell, (1.0, 5.5))]:
        clearance = table.space.clearance(params.buffer)
        h = safe_heading(table, params.buffer, x, y)
        got = contact_distance(clearance, x, y, h, 0.0)
        best = contact_distance(clearance, x, y, fine, np.zeros_like(fine)).max()
        assert got >= 0.9 * best, (x, y, got, best)


def test_a_room_being_seated_is_not_closed_as_empty() -> None:
    h = Harness()
    h.room.state.config = RoomConfig(empty_ttl=1.0)
    h.room.begin_reservation()
    for _ in range(5):
        h.now += 1.0
        h.run(h.room.tick(h.now))
    assert not h.room.closed
    h.room.end_reservation()
    for _ in range(3):
        h.now += 1.0
        h.run(h.room.tick(h.now))
    assert h.room.closed


def _walk(h: Harness, steps: int, dt: float, step: float, x0: float = 1.0) -> list[str]:
    """``steps`` poses ``step`` m apart every ``dt`` s along y = 1.5 in the 3 m room."""
    x = x0
    for _ in range(steps):
        h.now += dt
        x += step
        h.pose("a", (x, 1.5, 0.0), (x, 0.0, 0.0))
    return [m["code"] for m in h.inbox["a"] if m["type"] == "error"]


def test_many_small_steps_cannot_outrun_the_walking_limit() -> None:
    h = Harness()
    h.join("a", large_table())
    h.pose("a", (1.0, 1.5, 0.0), (1.0, 0.0, 0.0))
    # 4.5 cm every 1/240 s: 10.8 m/s, each step under the tracking noise.
    assert "implausible_pose" in _walk(h, 120, 1 / 240, 0.045)
    assert h.room.players["a"].motion.phys[0] < 1.0 + 3.0 * 0.5 + 2 * 0.05 + 0.1


def test_a_network_stall_passes_and_a_walk_goes_on() -> None:
    h = Harness()
    h.join("a", large_table())
    assert _walk(h, 20, 1 / 90, 0.015) == []  # 1.35 m/s
    h.now += 1.5  # nothing for 1.5 s, then the walk as it went on meanwhile
    h.pose("a", (1.3 + 2.0, 1.5, 0.0), (1.3 + 2.0, 0.0, 0.0))
    assert _walk(h, 20, 1 / 90, 0.015, x0=3.3) == []


def test_a_teleport_then_a_consistent_track_is_taken_as_a_recentre_counting_nothing() -> None:
    h = Harness()
    h.join("a", large_table())
    h.pose("a", (1.0, 1.5, 0.0), (1.0, 0.0, 0.0))
    before = h.room.players["a"].virtual_distance
    errors = _walk(h, 30, 0.05, 0.05, x0=5.0)  # jumps 4 m, then walks at 1 m/s
    assert errors == ["implausible_pose"]  # told once
    p = h.room.players["a"]
    assert p.motion.phys[0] > 5.0  # re-anchored after a second of the new track
    assert p.virtual_distance - before < 0.6  # the jump counted nothing


def test_scattered_teleports_are_never_taken() -> None:
    h = Harness()
    h.join("a", large_table())
    h.pose("a", (1.0, 1.5, 0.0), (1.0, 0.0, 0.0))
    for i in range(60):  # three seconds of poses flicking between two far corners
        h.now += 0.05
        x, y = (7.0, 7.0) if i % 2 else (1.2, 7.2)
        h.pose("a", (x, y, 0.0), (x, y, 0.0))
    assert h.room.players["a"].motion.phys[:2] == (1.0, 1.5)
    assert h.types("a").count("error") == 1


def test_a_refused_pose_at_a_wall_still_starts_a_reset() -> None:
    h = Harness()
    h.join("a", small_table())
    h.pose("a", (2.0, 1.5, 0.0), (0.0, 0.0, 0.0))
    h.now += 0.02
    h.pose("a", (2.75, 1.5, 0.0), (0.0, 0.0, 0.0))  # 0.75 m in 20 ms, facing the wall
    assert h.room.reset is not None  # too fast to count, but a wall is a wall


def test_a_lunge_to_a_wall_carries_no_virtual_teleport() -> None:
    for virtual, kept in [((9000.0, 9000.0), True), ((0.9, 0.0), False)]:
        h = Harness()
        h.join("a", small_table())
        h.join("b", large_table())
        h.pose("b", (4.0, 4.0, 0.0), (0.0, 0.0, 0.0))
        h.pose("a", (2.0, 1.5, 0.0), (0.0, 0.0, 0.0))
        h.now += 0.02
        h.pose("a", (2.75, 1.5, 0.0), (*virtual, 0.0))  # the lunge, with a virtual jump
        assert h.room.reset is not None  # the wall is believed
        a = h.room.players["a"]
        # A virtual step the lunge could make is taken; a jump of any size is not.
        assert a.motion.virt[:2] == ((0.0, 0.0) if kept else virtual), virtual
        assert a.motion.reported_virt[:2] == a.motion.virt[:2]  # the next pose's reference


def test_after_a_reconnect_the_first_pose_may_be_anywhere() -> None:
    h = Harness()
    h.join("a", large_table())
    h.pose("a", (1.0, 1.5, 0.0), (0.0, 0.0, 0.0))
    h.run(h.room.disconnect("a", h.now))
    h.now += 0.2
    _, effects = h.room.reconnect(h.room.players["a"].reconnect_token, h.now)
    h.run(effects)
    h.seq["a"] = 0  # a new connection numbers its poses afresh
    h.inbox["a"] = []
    h.pose("a", (3.0, 2.0, math.pi), (2.0, 0.5, 0.0))
    assert "error" not in h.types("a")
    assert h.room.players["a"].motion.phys == (3.0, 2.0, math.pi)


def test_a_reconnect_after_the_grace_period_says_the_token_expired() -> None:
    import pytest

    from server.errors import ProtocolError

    h = Harness()
    h.join("a", small_table())
    token = h.room.players["a"].reconnect_token
    h.run(h.room.disconnect("a", h.now))
    h.now += 31.0  # past the 30 s grace
    h.run(h.room.tick(h.now))
    with pytest.raises(ProtocolError) as refused:
        h.room.reconnect(token, h.now)
    assert refused.value.code == "token_expired"
    with pytest.raises(ProtocolError) as unknown:
        h.room.reconnect("not-a-token", h.now)
    assert unknown.value.code == "bad_token"


def test_the_none_method_never_resets_a_player_to_a_heading_due_at_once() -> None:
    # In a star's spike R2G faces across it, at the wall within the buffer: the player
    # would be due again at their first step, and every step after.
    room = star()
    table = SkeletonTable.build(room, P)
    clearance = room.clearance(P.buffer)
    method = make_room_method("none", P)
    for x, y in [(3.05, 0.086), (-0.113, 3.116), (1.38, -2.439)]:
        user = UserState(user_id="a", table=table, x=x, y=y, heading=0.0, remaining_distance=9)
        (decision,) = method.on_common_reset([user])
        assert decision.reset_heading is not None
        heading = np.array([decision.reset_heading])
        assert not clearance.reset_due(np.array([x]), np.array([y]), heading)[0], (x, y)


def test_a_socket_replaced_by_a_reconnect_is_not_announced_again() -> None:
    # One token reconnecting over and over sent the roommate a player_joined each time,
    # and no player_left: a flood of frames into their queue from one client.
    h = Harness()
    h.join("a", small_table())
    h.join("b", large_table())
    h.inbox["a"] = []
    token = h.room.players["b"].reconnect_token
    for _ in range(3):  # b is connected: each reconnect replaces its socket
        _, effects = h.room.reconnect(token, h.now)
        h.run(effects)
        assert "welcome" in h.types("b")
    assert "player_joined" not in h.types("a")
    # After a real drop the others are told b is back.
    h.run(h.room.disconnect("b", h.now))
    _, effects = h.room.reconnect(token, h.now)
    h.run(effects)
    assert h.types("a").count("player_joined") == 1
