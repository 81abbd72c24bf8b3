"""SRL: steering by a learned policy (Strauss et al. 2020), as OpenRDW2 runs it.

DeepLearning_Redirector.cs: every 20 frames at 50 Hz (0.4 s) outside resets the policy sees
the user's last 10 states, each ``(x, y)`` scaled from the room's bounding box onto [0, 1]
and the heading from [-180, 180] degrees onto [0, 1] (AddState), and outputs the mean
action ``(g_t, g_r, g_c)`` in [-1, 1], mapped linearly onto the translation gain range, the
rotation gain range and curvatures of +-1/R (Convert); the gains hold until the next call,
and after a reset the history restarts as ten copies of the current state. The authors
keep one net per room width (SRLNet_10 ... SRLNet_50, the nearest to the mean side of the
bounding box); FairWalk trains its own (``fairwalk train-srl``), one per room size class,
and keeps them beside this module as JSON files.

A policy here is a small multilayer perceptron with tanh units, run with numpy alone. One
difference from the C#: the 0.4 s decision clock is shared by all users of a trial
(every 8th step at dt 0.05), where each OpenRDW2 user's frame counter pauses while it
resets; the training environment (:mod:`experiments.srl.env`) keeps the same clock.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdw_core.params import ControllerParams, FloatArray
from rdw_sim.batch import Batch
from rdw_sim.errors import InvalidSetupError, SimError
from rdw_sim.methods.base import SteeringMethod
from rdw_sim.methods.forces import curvature_turn, is_moving, larger, rotation_gain_turn

HISTORY = 10  # states the policy sees
OBSERVATION_SIZE = 3 * HISTORY
ACTION_SIZE = 3  # g_t, g_r, g_c
DECISION_INTERVAL = 0.4  # s: 20 frames at OpenRDW2's 50 Hz
POLICY_FORMAT = "fairwalk-srl-policy/1"
POLICIES = Path(__file__).parent / "srl_policies"


class PolicyFileError(SimError, ValueError):
    """A policy file that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class SrlPolicy:
    """A trained policy: tanh layers ``(weight (in, out), bias (out,))`` from 30 inputs to 3
    outputs, the room it was trained for (``room`` "WxD" metres, ``width`` the mean side),
    and how it was trained (command, seed, steps, curve)."""

    room: str
    width: float
    layers: tuple[tuple[FloatArray, FloatArray], ...]
    training: dict[str, Any] = field(default_factory=dict)

    def act(self, observations: FloatArray) -> FloatArray:
        """Mean actions ``(..., 3)`` in [-1, 1] for observations ``(..., 30)``."""
        h = np.ascontiguousarray(observations, dtype=np.float64)
        lead = h.shape[:-1]
        h = h.reshape(-1, h.shape[-1])
        from rdw_sim.methods.kernels import tanh_layer  # numba: imported on first use

        for w, b in self.layers:
            h = tanh_layer(h, w, b)
        return h.reshape(*lead, h.shape[-1])

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": POLICY_FORMAT,
            "room": self.room,
            "width": self.width,
            "layers": [{"weight": w.tolist(), "bias": b.tolist()} for w, b in self.layers],
            "training": self.training,
        }

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_dict(), separators=(",", ":")) + "\n")

    @classmethod
    def load(cls, path: Path, room: str | None = None) -> SrlPolicy:
        """Read and check a policy file; ``room``, if given, is the class it must be for."""
        try:
            data = json.loads(Path(path).read_text())
        except OSError as exc:
            raise PolicyFileError(f"{path}: cannot read it ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise PolicyFileError(f"{path}: not valid JSON ({exc.msg})") from None
        try:
            policy = cls.from_dict(data)
        except PolicyFileError as exc:
            raise PolicyFileError(f"{path}: {exc}") from None
        if room is not None and policy.room != room:
            raise PolicyFileError(f"{path}: a policy for room {policy.room}, not for {room}")
        return policy

    @classmethod
    def from_dict(cls, data: Any) -> SrlPolicy:
        if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
            raise PolicyFileError(f"not a policy file (format is not {POLICY_FORMAT!r})")
        room, width = data.get("room"), data.get("width")
        if not isinstance(room, str) or room_width(room) is None:
            raise PolicyFileError(f"room {room!r} is not of the form WxD (metres)")
        if not isinstance(width, int | float) or not math.isclose(width, room_width(room) or 0):
            raise PolicyFileError(f"width {width!r} is not the mean side of room {room}")
        layers = []
        size = OBSERVATION_SIZE
        for i, layer in enumerate(data.get("layers") or []):
            try:
                w = np.asarray(layer["weight"], dtype=np.float64)
                b = np.asarray(layer["bias"], dtype=np.float64)
            except (KeyError, TypeError, ValueError):
                raise PolicyFileError(f"layer {i}: needs numeric weight and bias") from None
            if w.ndim != 2 or w.shape[0] != size or b.shape != (w.shape[1],):
                raise PolicyFileError(
                    f"layer {i}: weight {w.shape} and bias {b.shape} do not take {size} inputs"
                )
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise PolicyFileError(f"layer {i}: weights must be finite")
            layers.append((w, b))
            size = w.shape[1]
        if not layers or size != ACTION_SIZE:
            raise PolicyFileError(f"the layers give {size} outputs, not {ACTION_SIZE}")
        return cls(room, float(width), tuple(layers), dict(data.get("training") or {}))


def room_width(room: str) -> float | None:
    """The mean side of a "WxD" room class, or None if it is not one."""
    w, sep, d = room.partition("x")
    try:
        sides = float(w), float(d)
    except ValueError:
        return None
    if not sep or not all(math.isfinite(s) and s > 0 for s in sides):
        return None
    return (sides[0] + sides[1]) / 2


def committed_policies() -> list[SrlPolicy]:
    """The policies shipped beside this module, narrowest room first."""
    policies = [SrlPolicy.load(p) for p in sorted(POLICIES.glob("*.json"))]
    return sorted(policies, key=lambda p: p.width)


def nearest_policy(policies: list[SrlPolicy], width: float) -> SrlPolicy:
    """The policy whose room's mean side is nearest ``width`` (the authors' rule)."""
    if not policies:
        raise InvalidSetupError(f"no SRL policy in {POLICIES}; train one: fairwalk train-srl")
    return min(policies, key=lambda p: abs(p.width - width))


def map_actions(actions: FloatArray, params: ControllerParams) -> FloatArray:
    """Actions in [-1, 1] mapped linearly onto (g_t, g_r, curvature) as Convert does."""
    a = (np.clip(actions, -1.0, 1.0) + 1.0) / 2.0
    k = 1.0 / params.min_radius
    lo = np.array([params.gain_t_min, params.gain_r_min, -k])
    hi = np.array([params.gain_t_max, params.gain_r_max, k])
    return np.asarray(lo + a * (hi - lo))


class SRL(SteeringMethod):
    """A learned policy per user, chosen by room width; R2G at resets (with Thomas's force,
    as OpenRDW2 gives a redirector without one of its own)."""

    name = "srl"

    def __init__(self, policies: list[SrlPolicy] | None = None) -> None:
        self.policies = policies

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        policies = self.policies if self.policies is not None else committed_policies()
        geo = batch.geo
        self.slot_policy = [nearest_policy(policies, float(w)) for w in geo.size.mean(axis=1)]
        bounds = np.array([s.walkable.bounds for s in geo.spaces])  # (n, 4)
        self.low = bounds[:, :2]
        self.span = bounds[:, 2:] - bounds[:, :2]
        self.every = max(1, round(DECISION_INTERVAL / batch.config.dt))
        t, n = batch.shape
        self.history = np.zeros((t, n, HISTORY, 3))
        self.steps = 0  # the decision clock: steer calls so far
        self.gains = np.tile(map_actions(np.zeros(3), batch.params), (t, n, 1))
        self.resets_seen = np.zeros(t, dtype=np.int64)  # common resets begun, per trial
        self.restart(batch, np.ones((t, n), dtype=bool))

    def states(self, batch: Batch) -> FloatArray:
        """AddState for every user: ``(T, n, 3)`` in [0, 1]."""
        x = (batch.px - self.low[:, 0]) / self.span[:, 0]
        y = (batch.py - self.low[:, 1]) / self.span[:, 1]
        heading = np.degrees(np.remainder(batch.ph + np.pi, 2 * np.pi) - np.pi)
        return np.stack([x, y, (heading + 180.0) / 360.0], axis=-1)

    def restart(self, batch: Batch, who: np.ndarray[Any, np.dtype[np.bool_]]) -> None:
        """Ten copies of the current state, as after a reset (EndResetCountDown > 0)."""
        self.history[who] = self.states(batch)[who][:, None, :]

    def decide(self, observations: FloatArray) -> FloatArray:
        """Actions ``(T, n, 3)`` for observations ``(T, n, 30)``, each slot by its policy."""
        out = np.empty((*observations.shape[:-1], ACTION_SIZE))
        for j, policy in enumerate(self.slot_policy):
            out[:, j] = policy.act(observations[:, j])
        return out

    def restart_after_resets(self, batch: Batch) -> None:
        """Restart the history of trials whose reset has ended since the last step: one
        began (even one that began and ended within a step) and none is open now."""
        ended = (batch.common != self.resets_seen) & ~batch.in_reset
        self.resets_seen = np.where(batch.in_reset, self.resets_seen, batch.common)
        if ended.any():
            self.restart(batch, np.broadcast_to(ended[:, None], batch.shape))

    def observations(self, batch: Batch) -> FloatArray:
        """What a decision now sees, ``(T, n, 30)``: the history (restarted after a reset)
        with the current state appended."""
        self.restart_after_resets(batch)
        seen = np.concatenate([self.history[:, :, 1:], self.states(batch)[:, :, None]], axis=2)
        return seen.reshape(*batch.shape, OBSERVATION_SIZE)

    def steer(self, batch: Batch, dt: float) -> tuple[FloatArray, FloatArray]:
        # Every step notices a reset's end; only the decision steps (one in 8) build what
        # the policy sees.
        self.restart_after_resets(batch)
        due = is_moving(batch) & (self.steps % self.every == 0)
        self.steps += 1
        if due.any():
            obs = self.observations(batch)
            self.history[due] = obs[due].reshape(-1, HISTORY, 3)
            self.gains[due] = map_actions(self.decide(obs), batch.params)[due]
        if self.compiled:
            from rdw_sim.methods import kernels  # numba: imported on first use

            p = batch.params
            return kernels.gains_steer(  # type: ignore[no-any-return]
                batch.turn_step, batch.walk_advance, self.gains, p.gain_r_min, p.gain_r_max,
                p.min_radius, dt,
            )  # fmt: skip
        g_t, g_r, g_c = self.gains[..., 0], self.gains[..., 1], self.gains[..., 2]
        step = batch.walk_advance / g_t
        # SetTranslationGain, SetRotationGain, SetCurvature in that order: the larger of
        # the two rotations is applied (Redirector.cs).
        rotation = larger(rotation_gain_turn(batch, g_r, dt), curvature_turn(batch, g_c, step, dt))
        return rotation, g_t
