"""The paper's multi-user redirected-walking controller, pure and vectorised.

Xu et al., "Multi-User Redirected Walking in Separate Physical Spaces for Online VR
Scenarios", IEEE TVCG 2024. Coordinates are metres on the floor plane, ``(x, y)``;
headings are radians counter-clockwise from +x; curvature is signed ``1/r`` (positive
steers left); translation gain is virtual / physical displacement.

Nothing in this package reads a clock, touches I/O or uses global random state.
"""

from rdw_core.controller import Decision, MultiUserController, Role, UserState
from rdw_core.errors import InvalidSpaceError, RdwError
from rdw_core.params import ControllerParams
from rdw_core.reach import Reach, reachable
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace
from rdw_core.timespan import candidate_walk_times, max_walk_time

__all__ = [
    "ControllerParams",
    "Decision",
    "InvalidSpaceError",
    "MultiUserController",
    "PhysicalSpace",
    "RdwError",
    "Reach",
    "Role",
    "SkeletonTable",
    "UserState",
    "candidate_walk_times",
    "max_walk_time",
    "reachable",
]
