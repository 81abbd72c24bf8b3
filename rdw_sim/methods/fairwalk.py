"""FairWalk's own method, beyond the paper: the bottleneck controller plus rotation gains.

The paper's controller steers only while users walk. But every user also turns on the spot
toward each new waypoint, and a rotation gain ``g_r`` (virtual / physical) within OpenRDW2's
limits [0.8, 1.49] makes that turn end anywhere in a range of physical headings: a virtual
turn ``theta`` becomes a physical one of ``theta / g_r``. FairWalk picks, among evenly spread
gains in that range, the one whose physical heading leaves the longest walk before a reset
is due (the best of the controller's candidate curvatures from there), whatever role the
user was given at the last common reset; the segment that follows gets the paper's gains.
"""

from __future__ import annotations

import math

import numpy as np

from rdw_core.boundary import Clearance
from rdw_core.contact import contact_distance
from rdw_core.params import ControllerParams
from rdw_sim.batch import Batch
from rdw_sim.methods.bottleneck import Bottleneck

# Gains tried per turn, evenly spread in physical turn angle over [theta/1.49, theta/0.8].
CANDIDATES = 9
# Below this virtual turn the range of physical headings is too narrow to matter.
MIN_TURN = math.radians(5.0)


def turn_rotation_gain(
    clearance: Clearance,
    x: float,
    y: float,
    heading: float,
    virtual_turn: float,
    params: ControllerParams,
) -> tuple[float, float]:
    """The rotation gain for an own turn of ``virtual_turn`` radians from the physical pose
    ``(x, y, heading)``, and the longest walk (m) it leaves. Gain 1 wins ties."""
    if abs(virtual_turn) < MIN_TURN:
        return 1.0, math.nan
    lo, hi = virtual_turn / params.gain_r_max, virtual_turn / params.gain_r_min
    physical = np.concatenate([[virtual_turn], np.linspace(lo, hi, CANDIDATES)])
    lengths = contact_distance(
        clearance, x, y, heading + physical[:, None], params.curvatures[None, :]
    ).max(axis=1)
    best = int(np.argmax(lengths))
    return float(virtual_turn / physical[best]), float(lengths[best])


class FairWalk(Bottleneck):
    """The paper's controller at resets and segment starts, and a planned rotation gain
    for every own turn toward a new waypoint."""

    name = "fairwalk"

    def turn_start(self, batch: Batch, t: int, j: int) -> float:
        bearing = math.atan2(batch.ty[t, j] - batch.vy[t, j], batch.tx[t, j] - batch.vx[t, j])
        turn = math.remainder(bearing - float(batch.vh[t, j]), 2 * math.pi)
        gain, _ = turn_rotation_gain(
            batch.geo.clearances[j],
            float(batch.px[t, j]),
            float(batch.py[t, j]),
            float(batch.ph[t, j]),
            turn,
            batch.params,
        )
        return gain
