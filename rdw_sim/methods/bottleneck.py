"""The paper's controller as a simulator method (Xu et al.)."""

from __future__ import annotations

import numpy as np

from rdw_core.controller import MultiUserController, UserState
from rdw_core.params import FloatArray
from rdw_core.skeleton import SkeletonTable
from rdw_sim.batch import Batch
from rdw_sim.methods.base import PlanningMethod


class Bottleneck(PlanningMethod):
    """Xu et al.: constant gains per segment from the multi-user controller."""

    name = "bottleneck"

    def setup(self, batch: Batch) -> None:
        super().setup(batch)
        self.controller = MultiUserController(batch.params)
        # One table per distinct room: a configuration of n equal rooms gives every slot
        # the same space object, and a build costs a fifth of a second or more.
        built: dict[int, SkeletonTable] = {}
        for s in batch.geo.spaces:
            if id(s) not in built:
                built[id(s)] = SkeletonTable.build(s, batch.params)
        self.tables = [built[id(s)] for s in batch.geo.spaces]

    def _user(self, batch: Batch, t: int, j: int) -> UserState:
        return UserState(
            user_id=str(j),
            table=self.tables[j],
            x=float(batch.px[t, j]),
            y=float(batch.py[t, j]),
            heading=float(batch.ph[t, j]),
            speed=float(batch.speed[j]),
            remaining_distance=float(batch.remaining(t, j)),
        )

    def segment_start(self, batch: Batch, t: int, j: int) -> tuple[float, float]:
        d = self.controller.on_segment_start(self._user(batch, t, j))
        return d.curvature, d.translation_gain

    def common_reset(self, batch: Batch, t: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        users = [self._user(batch, t, j) for j in range(batch.shape[1])]
        decisions = self.controller.on_common_reset(users)
        h = np.array(
            [
                d.reset_heading if d.reset_heading is not None else batch.ph[t, j]
                for j, d in enumerate(decisions)
            ]
        )
        return (
            h,
            np.array([d.curvature for d in decisions]),
            np.array([d.translation_gain for d in decisions]),
        )
