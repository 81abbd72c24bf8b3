"""The engine's compiled step (rdw_sim.step_kernel) against its numpy reference, bit for bit:
rdw_sim.walker's array functions and rdw_core.boundary's reset rule."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from rdw_core import boundary, tolerances
from rdw_core.space import PhysicalSpace
from rdw_sim import batch as batch_module
from rdw_sim import step_kernel as k
from rdw_sim import walker
from tests.bits import same_bits
from tests.spaces import disc, holed, irregular, l_shape, square

BUFFER = 0.4


def test_the_constants_are_the_references() -> None:
    # Written again in the kernel's file, since numba's cache is keyed on that file alone.
    assert (k.TURN, k.WALK) == (walker.TURN, walker.WALK)
    assert (k.RESET_TURN, k.RESET_WAIT) == (batch_module.RESET_TURN, batch_module.RESET_WAIT)
    assert k.FACING_TOLERANCE == walker.FACING_TOLERANCE
    assert k.WAYPOINT_REACHED == walker.WAYPOINT_REACHED
    assert k.TINY_CURVATURE == tolerances.TINY_CURVATURE
    assert k.COS_VERTEX_RULE == boundary.COS_VERTEX_RULE
    assert k.ORIENTATION_ERROR == boundary.ORIENTATION_ERROR


def _state(rng: np.random.Generator, shape: tuple[int, int]) -> dict[str, np.ndarray]:
    t, n = shape
    s: dict[str, np.ndarray] = {
        name: rng.uniform(-5, 5, shape) for name in ("px", "py", "vx", "vy", "tx", "ty")
    }
    s["ph"], s["vh"] = rng.uniform(-7, 7, shape), rng.uniform(-7, 7, shape)
    # Some waypoints dead ahead (walking on), some just reached, some just behind.
    ahead = rng.random(shape) < 0.4
    dist = np.where(rng.random(shape) < 0.3, rng.uniform(0, 0.1, shape), 2.0)
    s["tx"] = np.where(ahead, s["vx"] + dist * np.cos(s["vh"]), s["tx"])
    s["ty"] = np.where(ahead, s["vy"] + dist * np.sin(s["vh"]), s["ty"])
    s["phase"] = rng.integers(0, 4, shape).astype(np.int8)
    s["live"] = rng.random(t) < 0.8
    s["speed"] = rng.uniform(0.5, 1.5, n)
    s["kappa"] = np.where(rng.random(shape) < 0.3, 0.0, rng.uniform(-0.14, 0.14, shape))
    s["gain"] = rng.uniform(0.86, 1.26, shape)
    s["rot_gain"] = rng.uniform(0.8, 1.49, shape)
    s["steer"] = rng.uniform(-0.02, 0.02, shape)
    s["steer_gain"] = rng.uniform(0.7, 1.4, shape)  # outside the limits too: clipped
    # A NaN (a diverged policy's gain, a broken pose) stays NaN, as in numpy.
    s["steer_gain"][0, 0] = s["gain"][0, 0] = np.nan
    s["vx"][1, 1] = np.nan
    return s


@pytest.mark.parametrize("steering", [False, True])
def test_a_step_is_the_array_functions_step(steering: bool) -> None:
    rng = np.random.default_rng(3)
    dt, turn_rate = 0.05, math.pi / 2
    for _ in range(20):
        s = _state(rng, (7, 3))
        # The reference, as the engine wrote it in numpy.
        phase = s["phase"].copy()
        moving = s["live"][:, None] & (phase <= walker.WALK)
        w = walker.plan_step(
            phase, s["vx"], s["vy"], s["vh"], s["tx"], s["ty"], moving, s["speed"],
            turn_rate, dt,
        )  # fmt: skip
        injected = np.zeros_like(s["px"])
        if steering:
            steer = np.where(moving, s["steer"], 0.0)
            gain = walker.clip(s["steer_gain"], 0.86, 1.26)
            dist = w.adv / gain
            px = s["px"] + dist * np.cos(s["ph"])
            py = s["py"] + dist * np.sin(s["ph"])
            ph = s["ph"] + (w.rot + steer)
            injected = injected + np.abs(steer)
        else:
            gain = s["gain"]
            dist = w.adv / gain
            px, py, h2 = walker.move_on_arc(s["px"], s["py"], s["ph"], dist, s["kappa"])
            turn = w.rot / s["rot_gain"]
            ph = h2 + turn
            injected = injected + (np.abs(s["kappa"] * dist) + np.abs(turn - w.rot))
        vx, vy, vh = walker.move_virtual(s["vx"], s["vy"], s["vh"], w)
        walker.finish_step(phase, w)

        # The kernels, in place.
        got_phase = s["phase"].copy()
        moving2, rot, adv, started, reached, events = k.plan(
            s["live"], got_phase, s["vx"], s["vy"], s["vh"], s["tx"], s["ty"], s["speed"],
            turn_rate, dt,
        )  # fmt: skip
        qx, qy, qh = s["px"].copy(), s["py"].copy(), s["ph"].copy()
        got_injected = np.zeros_like(qx)
        if steering:
            dist2, gain2 = k.move_steered(
                qx, qy, qh, s["steer"], s["steer_gain"], moving2, 0.86, 1.26, rot, adv,
                got_injected,
            )  # fmt: skip
        else:
            gain2 = s["gain"]
            dist2 = k.move_planned(
                qx, qy, qh, s["kappa"], gain2, s["rot_gain"], rot, adv, got_injected
            )
        wx, wy, wh = s["vx"].copy(), s["vy"].copy(), s["vh"].copy()
        totals = [np.zeros_like(qx) for _ in range(3)]
        k.move_virtually(wx, wy, wh, got_phase, rot, adv, dist2, gain2, started, reached, *totals)

        for a, b in [
            (moving2, moving), (rot, w.rot), (adv, w.adv), (started, w.started),
            (reached, w.reached), (qx, px), (qy, py), (qh, ph), (got_injected, injected),
            (wx, vx), (wy, vy), (wh, vh), (got_phase, phase), (dist2, dist), (gain2, gain),
            (totals[0], w.adv), (totals[1], dist), (totals[2], w.adv * gain),
        ]:  # fmt: skip
            same_bits(a, b)
        assert events == np.count_nonzero(w.started) + np.count_nonzero(w.reached)
    assert events > 0  # the cases are all there


@pytest.mark.parametrize("make", [square, disc, l_shape, holed, irregular])
def test_the_reset_rule_is_the_reference(make: Callable[[], PhysicalSpace]) -> None:
    space = make()
    cl = space.clearance(BUFFER)
    rng = np.random.default_rng(11)
    n = 4000
    # Near the edges (where the rule decides), on vertices and edges exactly, and anywhere.
    e = rng.integers(len(cl.edge_a), size=n)
    near = cl.edge_a[e] + rng.uniform(0, 1, (n, 1)) * cl.edge_d[e]
    near += rng.uniform(-0.5, 3, (n, 1)) * BUFFER * cl.edge_n[e]
    x0, y0, x1, y1 = space.walkable.bounds
    anywhere = rng.uniform((x0 - 0.5, y0 - 0.5), (x1 + 0.5, y1 + 0.5), (n, 2))
    exact = np.concatenate([cl.edge_a, cl.edge_a + 0.5 * cl.edge_d])
    xy = np.concatenate([near, anywhere, exact])
    h = rng.uniform(-4, 4, len(xy))
    x, y = xy[:, 0:1], xy[:, 1:2]
    rules = k.SlotRules.of((cl,))
    moving = np.ones(x.shape, dtype=bool)
    moving[::7] = False
    code, count = k.reset_rule(x, y, h[:, None], moving, *rules.arrays, rules.buffer)
    expected = cl.reset_due(x[:, 0], y[:, 0], h) & moving[:, 0]  # numpy and shapely
    decided = code[:, 0] != k.UNDECIDED
    np.testing.assert_array_equal(code[decided, 0] == k.DUE, expected[decided])
    assert count == np.count_nonzero(code)
    assert expected.any() and (~expected).any()
    # Undecided only where the inside test was left and the point is on an edge's line.
    for i in np.flatnonzero(~decided):
        assert moving[i, 0]
        assert not cl.reset_due_one(float(x[i, 0]), float(y[i, 0]), float(h[i]), inside=True)


def test_slots_each_use_their_own_room() -> None:
    rooms = (square().clearance(BUFFER), PhysicalSpace.rectangle(3, 3).clearance(BUFFER))
    rules = k.SlotRules.of(rooms)
    x, y, h = np.array([[4.0, 4.0]]), np.array([[2.5, 2.5]]), np.zeros((1, 2))
    code, _ = k.reset_rule(x, y, h, np.ones((1, 2), dtype=bool), *rules.arrays, rules.buffer)
    expected = [bool(r.reset_due_one(4.0, 2.5, 0.0)) for r in rooms]
    assert [bool(c == k.DUE) for c in code[0]] == expected == [False, True]


def test_resetting_users_turn_as_turn_toward_turns() -> None:
    rng = np.random.default_rng(5)
    shape = (9, 3)
    ph, goal = rng.uniform(-7, 7, shape), rng.uniform(-7, 7, shape)
    goal[0] = ph[0] + 1e-10  # already facing: waits at once
    phase = rng.choice([batch_module.RESET_TURN, batch_module.RESET_WAIT], shape).astype(np.int8)
    phase[1] = walker.WALK  # a trial not in a reset
    in_reset = np.ones(shape[0], dtype=bool)
    in_reset[1] = False
    max_turn = 0.4
    resetting = phase == batch_module.RESET_TURN
    turned, left = walker.turn_toward(ph, goal, max_turn)
    want_ph = np.where(resetting, turned, ph)
    want_phase = phase.copy()
    want_phase[resetting & (np.abs(left) <= 1e-9)] = batch_module.RESET_WAIT
    want_over = in_reset & (want_phase == batch_module.RESET_WAIT).all(axis=1)
    got_ph, got_phase = ph.copy(), phase.copy()
    over, count = k.turn_in_place(got_ph, goal, got_phase, in_reset, max_turn)
    same_bits(got_ph, want_ph)
    np.testing.assert_array_equal(got_phase, want_phase, strict=True)
    np.testing.assert_array_equal(over, want_over, strict=True)
    assert count == np.count_nonzero(want_over) >= 1


def test_trials_finish_once_out_of_a_reset_and_every_user_is_past_the_distance() -> None:
    virtual = np.array([[5.0, 5.0], [5.0, 3.0], [6.0, 7.0], [9.0, 9.0]])
    live = np.array([True, True, True, False])
    in_reset = np.array([False, False, True, False])
    done, count = k.finishing(live, in_reset, virtual, 4.0)
    assert done.tolist() == [True, False, False, False] and count == 1


def test_slots_of_rooms_with_different_edge_and_corner_counts_are_the_reference() -> None:
    # Padding: each slot reads only its own edges and rule corners.
    spaces = [square(), holed(), irregular(), l_shape(), disc(vertices=64)]
    rooms = tuple(s.clearance(BUFFER) for s in spaces)
    rules = k.SlotRules.of(rooms)
    rng = np.random.default_rng(12)
    t = 300
    x = np.stack([rng.uniform(s.walkable.bounds[0] - 0.5, s.walkable.bounds[2] + 0.5, t)
                  for s in spaces], axis=1)  # fmt: skip
    y = np.stack([rng.uniform(s.walkable.bounds[1] - 0.5, s.walkable.bounds[3] + 0.5, t)
                  for s in spaces], axis=1)  # fmt: skip
    h = rng.uniform(-4, 4, x.shape)
    code, _ = k.reset_rule(x, y, h, np.ones(x.shape, dtype=bool), *rules.arrays, rules.buffer)
    for j, room in enumerate(rooms):
        decided = code[:, j] != k.UNDECIDED
        want = room.reset_due(x[:, j], y[:, j], h[:, j])
        np.testing.assert_array_equal((code[:, j] == k.DUE)[decided], want[decided])
        assert want.any() and (~want).any()
