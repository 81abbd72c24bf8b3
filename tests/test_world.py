"""The shared world over real sockets: others' virtual poses (never physical), game
events to exactly their addressees, compare-and-set room properties, and limits."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import Any

from tests.live_server import LiveServer, live_server
from tests.wsclient import Player, ahttp, new_room, new_space, run, seat

HEAD = {"position": [0.1, 1.7, -0.2], "orientation": [0.0, 0.38268343, 0.0, 0.92387953]}
HANDS = [{"side": "left", "position": [-0.2, 1.2, -0.3], "orientation": [0.0, 0.0, 0.0, 1.0]}]


async def three(server: LiveServer, **room: Any) -> tuple[str, str, list[Player]]:
    base = server.http
    space = await new_space(base, 5, 5)
    rid = await new_room(base, max_players=3, **room)
    players = []
    for i in range(3):
        s = await seat(base, rid, space, f"p{i}")
        players.append(await Player.join(s["ws_url"], seat_token=s["seat_token"]))
    return rid, space, players


async def world_with(p: Player, player_id: str, seq: int, timeout: float = 2.0) -> Any:
    """Wait until ``p``'s latest world shows ``player_id`` at ``seq`` or later."""
    async with asyncio.timeout(timeout):
        while True:
            for other in (p.world or {}).get("players", []):
                if other["player_id"] == player_id and other["seq"] >= seq:
                    return other
            await asyncio.sleep(0.002)


def test_players_see_each_others_virtual_pose_within_a_tick_and_never_the_physical(
    tmp_path: Path,
) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            _, _, (a, b, c) = await three(server)
            aid = a.welcome["player_id"]
            await b.pose(2.0, 2.0, 0.0, 10.0, 10.0)
            await c.pose(3.0, 3.0, 0.0, -4.0, 2.0)
            t0 = time.monotonic()
            await a.pose(1.5, 2.5, 0.7, 42.0, -7.0, head=HEAD, hands=HANDS)
            seen = await asyncio.gather(world_with(b, aid, 1), world_with(c, aid, 1))
            assert time.monotonic() - t0 < 1 / 30 + 0.4  # one tick, plus a loaded machine
            for entry in seen:
                assert entry["virtual"] == {"x": 42.0, "y": -7.0, "heading": 0.7}
                assert entry["head"] == HEAD and entry["hands"] == HANDS
                assert entry["name"] == "p0" and entry["phase"] == "idle"
            # a's own frames show the other two (once they reach a: its reader may lag b's
            # and c's on a loaded machine), never a itself.
            others = (b.welcome["player_id"], c.welcome["player_id"])
            await asyncio.gather(*(world_with(a, o, 1) for o in others))
            assert a.world is not None
            shown = {o["player_id"] for o in a.world["players"]}
            assert shown == set(others)
            # Nothing physical, ever: no physical pose and no room in any world frame.
            frames = [m for p in (a, b, c) for m in p.received if m["type"] == "world"]
            assert frames
            text = json.dumps(frames)
            assert "physical" not in text and "boundary" not in text

        run(scenario, 20)


def test_events_reach_exactly_their_addressees_and_are_logged(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            rid, _, (a, b, c) = await three(server)
            bid = b.welcome["player_id"]
            await a.send(type="event", name="wave", data={"hand": "left"}, to=bid)
            got = await b.expect("event")
            assert got["name"] == "wave" and got["data"] == {"hand": "left"}
            assert got["sender"] == a.welcome["player_id"]
            await a.send(type="event", name="hit", data=[1, 2, 3])
            assert (await b.expect("event"))["name"] == "hit"
            assert (await c.expect("event"))["name"] == "hit"
            await asyncio.sleep(0.2)
            assert [m["name"] for m in c.received if m["type"] == "event"] == ["hit"]
            assert not [m for m in a.received if m["type"] == "event"]
            await a.send(type="event", name="x", to="pl_nobody")
            assert (await a.expect("error"))["code"] == "unknown_player"
            _, log = await ahttp("GET", f"{server.http}/v1/rooms/{rid}/events")
            events = [json.loads(e) for e in log.splitlines() if '"kind":"event"' in e]
            assert [(e["data"]["name"], e["data"]["to"]) for e in events] == [
                ("wave", bid),
                ("hit", None),
            ]

        run(scenario, 20)


def test_a_rooms_log_keeps_players_payloads_whole_only_within_its_budget(tmp_path: Path) -> None:
    with live_server(tmp_path, max_room_log_mb=0.01) as server:  # 10,485 bytes

        async def scenario() -> None:
            rid, _, (a, b, _c) = await three(server)
            for i in range(6):  # 3 KB each: the fourth is over the budget
                await a.send(type="set_props", props={"map": f"{i}" * 3000})
                assert (await b.expect("props"))["values"]["map"] == f"{i}" * 3000
            await a.send(type="event", name="late", data={"pad": "x" * 500})
            assert (await b.expect("event"))["name"] == "late"  # the game goes on
            _, log = await ahttp("GET", f"{server.http}/v1/rooms/{rid}/events")
            rows = [json.loads(line) for line in log.splitlines()]
            kinds = [r["kind"] for r in rows if r["kind"] in ("props", "event", "log_budget_spent")]
            assert kinds == ["props"] * 3 + ["log_budget_spent"] + ["props"] * 3 + ["event"]
            props = [r["data"] for r in rows if r["kind"] == "props"]
            assert all(p["changed"]["map"] == f"{i}" * 3000 for i, p in enumerate(props[:3]))
            assert all(p["kept"] is False and p["bytes"] > 3000 for p in props[3:])

        run(scenario, 30)


def test_a_stale_compare_and_set_is_refused_and_the_winner_reaches_everyone(
    tmp_path: Path,
) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            rid, _, (a, b, c) = await three(server)
            await a.send(type="set_props", props={"door": "open", "score": 3}, expect=0)
            for p in (a, b, c):
                props = await p.expect("props")
                assert props["version"] == 1 and props["values"] == {"door": "open", "score": 3}
            await b.send(type="set_props", props={"door": "shut"}, expect=0)
            err = await b.expect("error")
            assert err["code"] == "props_conflict" and "version 1" in err["message"]
            current = await b.expect("props")
            assert current["values"]["door"] == "open" and current["version"] == 1
            # "hinge" was never set and "door" changes: only "door" and "score" changed.
            change = {"door": "shut", "score": None, "hinge": None}
            await b.send(type="set_props", props=change, expect=1)
            for p in (a, b, c):
                props = await p.expect("props")
                assert props["values"] == {"door": "shut"}
                assert props["changed"] == {"door": "shut", "score": None}
            _, log = await ahttp("GET", f"{server.http}/v1/rooms/{rid}/events")
            versions = [
                json.loads(e)["data"]["version"] for e in log.splitlines() if '"props"' in e
            ]
            assert versions == [1, 2]

        run(scenario, 20)


def test_late_joiners_and_reconnecting_players_get_the_world_and_props(tmp_path: Path) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            base = server.http
            space = await new_space(base, 5, 5)
            rid = await new_room(base, max_players=3)
            first = await seat(base, rid, space, "first")
            a = await Player.join(first["ws_url"], seat_token=first["seat_token"])
            await a.pose(2.0, 2.0, 0.0, 5.0, 6.0, head=HEAD)
            await a.send(type="set_props", props={"level": 2})
            await a.expect("props")
            late = await seat(base, rid, space, "late")
            b = await Player.join(late["ws_url"], seat_token=late["seat_token"])
            assert b.welcome["props"] == {"version": 1, "values": {"level": 2}}
            [seen] = b.welcome["world"]
            assert seen["player_id"] == a.welcome["player_id"] and seen["head"] == HEAD
            assert seen["virtual"]["x"] == 5.0
            await b.pose(3.0, 3.0, 0.0, 1.0, 1.0)
            await world_with(a, b.welcome["player_id"], 1)
            token = a.welcome["reconnect_token"]
            await a.close()
            back = await Player.join(first["ws_url"], reconnect_token=token)
            assert back.welcome["props"]["values"] == {"level": 2}
            assert [o["player_id"] for o in back.welcome["world"]] == [b.welcome["player_id"]]

        run(scenario, 20)


def test_oversized_and_too_frequent_events_get_their_codes_and_nothing_breaks(
    tmp_path: Path,
) -> None:
    with live_server(tmp_path) as server:

        async def scenario() -> None:
            _, _, (a, _b, _c) = await three(server)
            await a.send(type="event", name="big", data="x" * 2000)
            err = await a.expect("error")
            assert err["code"] == "event_too_large" and "1024" in err["message"]
            # Each change fits a frame; together they are over the 16 KiB the props hold.
            await a.send(type="set_props", props={"one": "y" * 9000})
            await a.expect("props")
            await a.send(type="set_props", props={"two": "z" * 9000})
            err = await a.expect("error")
            assert err["code"] == "props_too_large" and "16384" in err["message"]
            for i in range(60):  # 20 a second with a burst of 40
                await a.send(type="event", name="spam", data=i)
            assert (await a.expect("error"))["code"] == "event_rate_limited"
            await a.send(type="ping", t=5.0)
            while (await a.expect("pong"))["t"] != 5.0:
                pass

        run(scenario, 20)


def test_the_relays_fast_encoding_equals_the_world_model() -> None:
    """world.sync encodes with orjson straight from the room's state; the typed model (whose
    schema is published) is the slow reference it must match, frame for frame."""
    from server.room import world
    from server.room.effects import Send
    from server.room.messages import Encoded, World
    from server.room.protocol import Pose
    from tests.test_room import Harness, large_table

    h = Harness(max_players=3)
    for i, pid in enumerate(("a", "b", "c")):
        h.join(pid, large_table())
        extra = {"head": HEAD, "hands": HANDS} if pid != "c" else {}
        msg = Pose.model_validate(
            {
                "type": "pose",
                "seq": 1,
                "t": 0.0,
                "physical": {"x": 1.0 + i, "y": 2.0, "heading": 0.1 * i},
                "virtual": {"x": 10.0 * i, "y": -3.5, "heading": 1.0 - i},
                **extra,
            }
        )
        h.run(h.room.handle(pid, msg, h.now))
    sends = [e for e in h.room.sync(h.now) if isinstance(e, Send)]
    assert len(sends) == 3
    state = h.room.state
    for send in sends:
        assert isinstance(send.message, Encoded) and send.message.model is World
        (viewer,) = send.to
        reference = World(
            server_time=h.now,
            players=[world.entry(p) for pid, p in state.players.items() if pid != viewer],
        )
        assert json.loads(send.message.text) == reference.model_dump(mode="json")


def test_nesting_too_deep_is_refused_before_it_can_break_the_log() -> None:
    from server.errors import ProtocolError
    from server.room.protocol import parse_client_message

    deep: Any = 1
    for _ in range(200):
        deep = [deep]
    for frame in (
        {"type": "event", "name": "deep", "data": deep},
        {"type": "set_props", "props": {"deep": deep}},
    ):
        try:
            parse_client_message(json.dumps(frame))
        except ProtocolError as exc:
            assert "nests deeper than 32" in exc.message
        else:
            raise AssertionError("accepted")


def test_a_head_is_a_unit_quaternion_and_the_hands_two_sides() -> None:
    # Relayed to every other player as they are: a zero quaternion (or two left hands)
    # would reach their avatars.
    from server.errors import ProtocolError
    from server.room.protocol import parse_client_message

    at = {"x": 1.0, "y": 1.0, "heading": 0.0}
    pose = {"type": "pose", "seq": 1, "physical": at, "virtual": at}
    hand = {"position": [0, 1, 0], "orientation": [0, 0, 0, 1]}
    ok = {**pose, "head": {"position": [0, 1.6, 0], "orientation": [0, 0.7071068, 0, 0.7071068]}}
    parse_client_message(json.dumps(ok))
    two = {**pose, "hands": [{**hand, "side": "left"}, {**hand, "side": "right"}]}
    parse_client_message(json.dumps(two))
    for bad, words in [
        ({**pose, "head": {"position": [0, 1.6, 0], "orientation": [0, 0, 0, 0]}}, "norm is 0"),
        ({**pose, "hands": [{**hand, "side": "left"}, {**hand, "side": "left"}]}, "same side"),
    ]:
        try:
            parse_client_message(json.dumps(bad))
        except ProtocolError as exc:
            assert exc.code == "invalid_message" and words in exc.message, exc.message
        else:
            raise AssertionError(f"accepted {bad}")
