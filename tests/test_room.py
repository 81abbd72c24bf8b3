"""The room state machine on its own: no sockets, a fake clock."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from server.errors import ProtocolError, RoomError
from server.room.effects import (
    Close,
    DecideReset,
    DecideSegment,
    DecideTurn,
    Effect,
    Log,
    Send,
)
from server.room.messages import Encoded
from server.room.protocol import Ping, Pose, ResetDone, SetProps, Target, parse_client_message
from server.room.room import Room
from server.room.state import Phase, RoomConfig
from tests.spaces import rectangle_table

P = ControllerParams()


def small_table() -> SkeletonTable:
    return rectangle_table(3, 3)


def large_table() -> SkeletonTable:
    return rectangle_table(8, 8)


class Harness:
    """Drives a room like the shell would, running decisions synchronously."""

    def __init__(self, **kwargs: Any) -> None:
        self.now = 100.0
        tokens = iter(f"token-{i}" for i in range(1000))
        self.room = Room(
            "rm_test", tokens=lambda: next(tokens), config=RoomConfig(reset_timeout=5.0), **kwargs
        )
        self.inbox: dict[str, list[dict[str, Any]]] = {}
        self.logs: list[Log] = []
        self.closed: list[Close] = []
        self.seq: dict[str, int] = {}
        self.decide = True  # run the room's decisions (off: the test hands them in)
        self.turns: list[DecideTurn] = []

    def run(self, effects: list[Effect]) -> None:
        for eff in effects:
            if isinstance(eff, Send):
                m = eff.message
                data = json.loads(m.text) if isinstance(m, Encoded) else m.model_dump(mode="json")
                for pid in eff.to:
                    if self.room.players.get(pid) and self.room.players[pid].connected:
                        self.inbox.setdefault(pid, []).append(data)
            elif isinstance(eff, Log):
                self.logs.append(eff)
            elif isinstance(eff, Close):
                self.closed.append(eff)
            elif isinstance(eff, DecideReset) and self.decide:
                self.run(self.room.apply_reset_decisions(eff.reset_id, eff.run(), self.now))
            elif isinstance(eff, DecideSegment):
                d = eff.run()
                self.run(self.room.apply_segment_decision(eff.player_id, eff.segment, d, self.now))
            elif isinstance(eff, DecideTurn):
                self.turns.append(eff)
                if self.decide:
                    self.run(self.room.apply_turn_decision(eff.player_id, eff.turn, eff.run()))

    def join(self, pid: str, table: SkeletonTable) -> None:
        self.run(self.room.reserve_seat(pid, pid, "sp", table, self.now))
        self.run(self.room.connect(pid, f"nonce-{pid}", self.now))

    def pose(
        self, pid: str, phys: tuple[float, float, float], virt: tuple[float, float, float]
    ) -> None:
        self.seq[pid] = self.seq.get(pid, 0) + 1
        msg = Pose.model_validate(
            {
                "type": "pose",
                "seq": self.seq[pid],
                "t": self.now,
                "physical": dict(zip("xyh", phys, strict=True)) | {"heading": phys[2]},
                "virtual": {"x": virt[0], "y": virt[1], "heading": virt[2]},
            }
        )
        self.run(self.room.handle(pid, msg, self.now))

    def reset_done(self, pid: str, reset_id: int) -> None:
        """Turn on the spot to the reset's heading (half a second), then say done."""
        heading = self.last(pid, "reset")["heading"]
        self.now += 0.5
        m = self.room.players[pid].motion
        self.pose(pid, (m.phys[0], m.phys[1], heading), m.virt)
        self.run(self.room.handle(pid, ResetDone(type="reset_done", reset_id=reset_id), self.now))

    def types(self, pid: str) -> list[str]:
        return [m["type"] for m in self.inbox.get(pid, [])]

    def last(self, pid: str, kind: str) -> dict[str, Any]:
        found: dict[str, Any] = next(m for m in reversed(self.inbox[pid]) if m["type"] == kind)
        return found


def walk_into_wall(h: Harness, pid: str = "a") -> None:
    """Player ``pid`` in the 3 m room walks toward x = 3 until a reset is due."""
    x = 1.5
    while h.room.reset is None and x < 3:
        h.now += 0.05
        x += 0.05
        h.pose(pid, (x, 1.5, 0.0), (x, 0.0, 0.0))


def test_a_wall_resets_everyone_and_all_resume_together() -> None:
    h = Harness()
    h.join("a", small_table())
    h.join("b", large_table())
    h.pose("b", (4.0, 4.0, 0.0), (10.0, 10.0, 0.0))
    walk_into_wall(h)
    assert h.room.reset is not None and h.room.reset.decided
    ra, rb = h.last("a", "reset"), h.last("b", "reset")
    assert ra["reset_id"] == rb["reset_id"] == 1
    assert ra["cause"] == rb["cause"] == {"player_id": "a", "reason": "boundary"}
    assert 2.4 <= ra["position"]["x"] <= 2.6  # due at 2.6, less the look-ahead
    # While the reset is open, nobody's virtual position advances.
    frozen = h.room.players["b"].motion.virt
    h.now += 0.1
    h.pose("b", (4.1, 4.0, 0.5), (11.0, 10.0, 0.0))
    assert h.room.players["b"].motion.virt == frozen
    h.reset_done("a", 1)
    assert "resume" not in h.types("a")
    h.reset_done("b", 1)
    assert "resume" in h.types("a") and "resume" in h.types("b")
    assert h.types("a")[-1] == "gains" and h.types("b")[-1] == "gains"
    assert h.room.common_resets == 1 and h.room.players["a"].resets_triggered == 1
    kinds = [e.kind for e in h.logs]
    order = [
        kinds.index(k) for k in ("reset_triggered", "decision", "reset", "reset_done", "resume")
    ]
    assert order == sorted(order)


def test_a_turn_under_way_is_folded_into_the_reset() -> None:
    h = Harness()
    h.join("a", small_table())
    h.run(h.room.handle("a", Target(type="target", x=5.0, y=3.0), h.now))
    walk_into_wall(h)  # virtually along +x: the target is 30 degrees or more off
    reset = h.last("a", "reset")
    vx, vy, _ = h.room.players["a"].motion.virt
    assert reset["virtual_heading"] == pytest.approx(math.atan2(3.0 - vy, 5.0 - vx))
    assert abs(reset["virtual_heading"]) > math.radians(20)
    h.reset_done("a", reset["reset_id"])
    assert "resume" in h.types("a")
    # The server's own virtual pose walks off facing the target, as the player was told.
    assert h.room.players["a"].motion.virt[2] == pytest.approx(reset["virtual_heading"])


def test_a_player_who_drops_mid_reset_holds_nobody_and_is_told_on_return() -> None:
    h = Harness()
    h.join("a", small_table())
    h.join("b", large_table())
    walk_into_wall(h)
    h.run(h.room.disconnect("b", h.now))
    h.reset_done("a", 1)
    resume = h.last("a", "resume")  # at once: nobody waits for the 5 s time-out
    assert resume["missing"] == ["b"]
    token = h.room.players["b"].reconnect_token
    h.inbox["b"] = []
    pid, effects = h.room.reconnect(token, h.now)
    h.run(effects)
    assert pid == "b"
    assert h.types("b")[0] == "welcome"
    missed = h.last("b", "resume")
    assert missed["missed"] is True and missed["reset_id"] == 1


def test_a_reset_that_cannot_finish_times_out() -> None:
    h = Harness()
    h.join("a", small_table())
    h.join("b", large_table())
    walk_into_wall(h)
    h.reset_done("a", 1)  # b stays connected but never turns
    assert "resume" not in h.types("a")
    h.now += 6.0
    h.run(h.room.tick(h.now))
    assert h.last("a", "resume")["missing"] == ["b"]
    assert h.room.reset is None and h.room.common_resets == 1


def test_seats_expire_and_dropped_players_leave_after_the_grace() -> None:
    h = Harness()
    h.run(h.room.reserve_seat("x", "x", "sp", small_table(), h.now))
    h.join("a", small_table())
    h.now += 16
    h.run(h.room.tick(h.now))
    assert "x" not in h.room.players
    h.run(h.room.disconnect("a", h.now))
    h.now += 29
    h.run(h.room.tick(h.now))
    assert "a" in h.room.players
    h.now += 2
    h.run(h.room.tick(h.now))
    assert "a" not in h.room.players


def test_full_room_and_bad_method() -> None:
    h = Harness(max_players=1)
    h.join("a", small_table())
    with pytest.raises(RoomError, match="full"):
        h.room.reserve_seat("b", "b", "sp", small_table(), h.now)
    with pytest.raises(RoomError, match="unknown method"):
        Room("r", tokens=lambda: "t", method="s2c")


def test_bad_poses_get_errors_and_change_nothing() -> None:
    h = Harness()
    h.join("a", small_table())
    h.pose("a", (1.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    before = h.room.players["a"].motion.phys
    stale = Pose.model_validate(
        {
            "type": "pose",
            "seq": 1,
            "t": 0,
            "physical": {"x": 2, "y": 2, "heading": 0},
            "virtual": {"x": 0, "y": 0, "heading": 0},
        }
    )
    h.run(h.room.handle("a", stale, h.now))
    assert h.last("a", "error")["code"] == "seq_backwards"
    h.pose("a", (9.0, 9.0, 0.0), (0.0, 0.0, 0.0))
    assert h.last("a", "error")["code"] == "pose_outside_space"
    assert h.room.players["a"].motion.phys == before
    h.run(h.room.handle("a", ResetDone(type="reset_done", reset_id=42), h.now))
    assert h.last("a", "error")["code"] == "unknown_reset"


def test_segment_start_is_detected_and_gets_gains() -> None:
    h = Harness()
    h.join("a", large_table())
    h.run(h.room.handle("a", Target(type="target", x=5.0, y=0.0), h.now))
    for i in range(10):
        h.now += 0.05
        h.pose("a", (2.0 + 0.05 * i, 4.0, 0.0), (0.05 * i, 0.0, 0.0))
    assert h.room.players["a"].phase is Phase.WALKING
    gains = h.last("a", "gains")
    assert gains["segment"] == 1
    assert abs(gains["curvature"]) <= 1 / P.min_radius + 1e-12
    assert P.gain_t_min <= gains["translation"] <= P.gain_t_max


def test_a_fairwalk_room_plans_each_turn_toward_a_new_target_once() -> None:
    h = Harness(method="fairwalk")
    h.join("a", small_table())
    # Near the x = 3 wall facing it: a target behind is a half turn, which the rotation
    # gain stretches or shrinks to face the room's long way across.
    h.run(h.room.handle("a", Target(type="target", x=-4.0, y=0.0), h.now))
    h.pose("a", (2.4, 1.0, 0.0), (0.0, 0.0, 0.0))
    h.pose("a", (2.4, 1.0, 0.0), (0.0, 0.0, 0.0))
    assert len(h.turns) == 1  # asked once per target, not once per pose
    gains = h.last("a", "gains")
    assert P.gain_r_min <= gains["rotation"] <= P.gain_r_max and gains["rotation"] != 1.0
    assert gains["curvature"] == 0.0 and gains["translation"] == 1.0
    # A decision that arrives after the next target changed is dropped.
    h.decide = False
    h.run(h.room.handle("a", Target(type="target", x=0.0, y=4.0), h.now))
    h.pose("a", (2.4, 1.0, 0.0), (0.0, 0.0, 0.0))
    assert len(h.turns) == 2  # the new target's turn was asked for, and not yet answered
    stale = h.turns[-1]
    h.run(h.room.handle("a", Target(type="target", x=0.0, y=-4.0), h.now))
    assert h.room.apply_turn_decision("a", stale.turn, 1.3) == []
    # The paper's method asks for none.
    plain = Harness(method="bottleneck")
    plain.join("a", small_table())
    plain.run(plain.room.handle("a", Target(type="target", x=-4.0, y=0.0), plain.now))
    plain.pose("a", (2.4, 1.0, 0.0), (0.0, 0.0, 0.0))
    assert plain.turns == []


def test_random_target_mode_hands_out_targets_and_refuses_client_targets() -> None:
    h = Harness(target_mode="random", seed=3)
    h.join("a", large_table())
    first = h.last("a", "target")  # handed out on joining, so a segment can start
    assert 2.0 <= math.hypot(first["x"], first["y"]) <= 8.0
    # Walking toward it starts a segment, whose gains arrive before any reset.
    bearing = math.atan2(first["y"], first["x"])
    for i in range(1, 6):
        h.now += 0.1
        d = 0.1 * i
        h.pose("a", (4.0, 4.0, bearing), (d * math.cos(bearing), d * math.sin(bearing), bearing))
    assert "gains" in h.types("a") and h.room.reset is None
    h.run(h.room.handle("a", Target(type="target", x=1.0, y=1.0), h.now))
    assert h.last("a", "error")["code"] == "target_not_allowed"
    h.room.players["a"].target = (0.1, 0.0)
    h.pose("a", (4.0, 4.0, 0.0), (0.0, 0.0, 0.0))
    t = h.last("a", "target")
    assert 2.0 <= math.hypot(t["x"], t["y"]) <= 8.0


def test_speed_estimate_is_the_mean_of_the_last_segment() -> None:
    h = Harness()
    h.join("a", large_table())
    h.run(h.room.handle("a", Target(type="target", x=3.0, y=0.0), h.now))
    x = 0.0
    while h.room.players["a"].target is not None and x < 4:
        h.now += 0.1
        x += 0.08  # 0.8 m/s virtual
        h.pose("a", (1.0 + x, 4.0, 0.0), (x, 0.0, 0.0))
    assert h.room.players["a"].motion.speed == pytest.approx(0.8, rel=0.1)


def test_hello_after_hello_is_an_error() -> None:
    h = Harness()
    h.join("a", small_table())
    hello = parse_client_message('{"type": "hello", "protocol": 1, "seat_token": "x"}')
    h.run(h.room.handle("a", hello, h.now))
    assert h.last("a", "error")["code"] == "invalid_message"


def test_reset_triggers_earlier_for_a_player_with_a_slow_connection() -> None:
    def trigger_x(rtt: float | None) -> float:
        h = Harness()
        h.join("a", small_table())
        if rtt is not None:
            for _ in range(30):
                h.run(h.room.handle("a", Ping(type="ping", t=0.0, rtt=rtt), h.now))
        walk_into_wall(h)
        return float(h.last("a", "reset")["position"]["x"])

    fast, slow = trigger_x(0.02), trigger_x(0.6)
    assert slow < fast - 0.2  # 0.6 s round trip at 1 m/s: due about 0.3 m earlier


@pytest.mark.parametrize(
    ("frame", "code", "named"),
    [
        ('{"type": []}', "unknown_type", "[]"),
        ('{"type": {"a": 1}}', "unknown_type", "{'a': 1}"),
        ('{"type": "ping", "t": "5"}', "invalid_message", "ping.t"),
        ('{"type": "hello", "protocol": "1"}', "invalid_message", "hello.protocol"),
        ('{"type": "reset_done", "reset_id": true}', "invalid_message", "reset_done.reset_id"),
        (
            '{"type": "pose", "seq": 1, "physical": {"x": "1.5", "y": 0, "heading": 0},'
            ' "virtual": {"x": 0, "y": 0, "heading": false}}',
            "invalid_message",
            "pose.physical.x",
        ),
    ],
)
def test_frames_of_the_wrong_type_are_refused_not_converted(
    frame: str, code: str, named: str
) -> None:
    with pytest.raises(ProtocolError) as refused:
        parse_client_message(frame)
    assert refused.value.code.value == code and named in refused.value.message


@pytest.mark.parametrize(
    "frame",
    [
        '{"type": "event", "name": "x", "data": [NaN]}',
        '{"type": "set_props", "props": {"x": Infinity}}',
        '{"type": "event", "name": "x", "data": 1e400}',
        # Not JSON, even where the server would ignore the field (a pose is parsed once,
        # by pydantic, unless it spells NaN or Infinity out).
        '{"type": "ping", "t": 1.0, "extra": NaN}',
        '{"type": "ping", "t": 1.0, "extra": -Infinity}',
    ],
)
def test_nan_and_the_infinities_are_not_json_even_inside_relayed_data(frame: str) -> None:
    # Relayed, they would reach the others as null, which in props means "removed".
    with pytest.raises(ProtocolError) as refused:
        parse_client_message(frame)
    assert refused.value.code.value == "bad_json"


def test_a_protocol_number_out_of_range_is_refused_by_name() -> None:
    with pytest.raises(ProtocolError) as refused:
        parse_client_message('{"type": "hello", "protocol": ' + str(2**40) + "}")
    assert refused.value.code.value == "invalid_message"
    assert refused.value.message.startswith("hello.protocol:")
    # pydantic parses any integer: unbounded, hundreds of digits came back in the refusal.
    with pytest.raises(ProtocolError) as refused:
        parse_client_message('{"type": "hello", "protocol": ' + "9" * 400 + "}")
    assert len(refused.value.message) < 200


def test_whole_numbers_and_arrays_still_fill_numbers_and_tuples() -> None:
    pose = parse_client_message(
        '{"type": "pose", "seq": 3, "physical": {"x": 1, "y": 2, "heading": 0},'
        ' "virtual": {"x": 0, "y": 0, "heading": 0},'
        ' "head": {"position": [0, 1.7, 0], "orientation": [0, 0, 0, 1]}}'
    )
    assert isinstance(pose, Pose) and pose.physical.x == 1.0 and pose.head is not None
    assert pose.head.position == (0.0, 1.7, 0.0)
    # 3.0 is the integer 3, as JSON Schema counts it; 3.5 is not.
    counted = parse_client_message('{"type": "reset_done", "reset_id": 3.0}')
    assert isinstance(counted, ResetDone) and counted.reset_id == 3
    with pytest.raises(ProtocolError):
        parse_client_message('{"type": "reset_done", "reset_id": 3.5}')


def test_property_changes_share_the_event_budget_and_a_no_op_reaches_only_its_sender() -> None:
    h = Harness()
    h.join("a", small_table())
    h.join("b", small_table())
    h.run(h.room.handle("a", SetProps(type="set_props", props={"door": "open"}), h.now))
    seen_by_b = len([m for m in h.inbox["b"] if m["type"] == "props"])
    # The same value again changes nothing: the sender hears the version, nobody else.
    h.run(h.room.handle("a", SetProps(type="set_props", props={"door": "open"}), h.now))
    assert h.last("a", "props")["version"] == 1
    h.run(h.room.handle("a", SetProps(type="set_props", props={"gone": None}), h.now))
    assert h.last("a", "props")["version"] == 1
    assert len([m for m in h.inbox["b"] if m["type"] == "props"]) == seen_by_b
    # Compared as JSON: true is not 1, though Python says they are equal.
    h.run(h.room.handle("a", SetProps(type="set_props", props={"n": 1}), h.now))
    h.run(h.room.handle("a", SetProps(type="set_props", props={"n": True}), h.now))
    assert h.last("b", "props")["values"]["n"] is True and h.last("b", "props")["version"] == 3
    # A flood of tiny changes, each of which re-sends all the properties to everyone, runs
    # out of the budget events have (bursts of twice the rate) at the same instant.
    burst = int(2 * h.room.state.config.event_rate)
    for i in range(burst + 5):
        h.run(h.room.handle("a", SetProps(type="set_props", props={"n": i}), h.now))
    errors = [m for m in h.inbox["a"] if m["type"] == "error"]
    assert errors and all(e["code"] == "event_rate_limited" for e in errors)
    assert "property change" in errors[0]["message"]
    assert h.room.state.props_version < 1 + burst + 5
