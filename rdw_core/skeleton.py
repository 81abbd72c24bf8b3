"""Sec. 3.3: skeleton poses of a space and their escapability and safety, precomputed.

Skeleton positions are the centres of a ``delta`` grid that lie inside the walkable region
with at least ``buffer`` clearance (a user standing there is not due a reset). Times are
stored for a virtual speed of 1 m/s, so they read as virtual metres: divide by a user's
speed to get seconds. Arg-max choices do not depend on the speed.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rdw_core.errors import TableMismatchError
from rdw_core.params import ControllerParams, FloatArray
from rdw_core.space import PhysicalSpace
from rdw_core.timespan import candidate_lengths

_MAGIC = b"FWSK"
_VERSION = 2  # 2: the unused best_candidate array left out
_HEADER = struct.Struct("<4sHII32s")


def table_key(space: PhysicalSpace, params: ControllerParams) -> str:
    """Cache key of a table: the space's geometry and every parameter the table uses."""
    h = hashlib.sha256(space.content_key.encode())
    h.update(
        struct.pack(
            "<IdIddd",
            params.k,
            params.delta,
            params.orientations,
            params.min_radius,
            params.gain_t_max,
            params.buffer,
        )
    )
    return h.hexdigest()[:32]


@dataclass(frozen=True, eq=False)
class SkeletonTable:
    """``T_max`` for every skeleton pose, and per position ``L``, ``H`` and best heading.

    - ``positions`` ``(P, 2)`` cell centres;
    - ``headings`` ``(lambda,)`` skeleton orientations;
    - ``t_max`` ``(P, lambda)`` longest walk time at 1 m/s;
    - ``escapability`` ``(P,)`` ``L = max_theta T_max``; ``safety`` ``(P,)`` ``H``, the
      harmonic mean over orientations; ``best_heading`` ``(P,)`` the orientation giving ``L``.
    """

    space: PhysicalSpace
    params: ControllerParams
    positions: FloatArray
    t_max: FloatArray
    key: str

    @classmethod
    def build(cls, space: PhysicalSpace, params: ControllerParams) -> SkeletonTable:
        positions = skeleton_positions(space, params)
        headings = params.headings
        n, m = len(positions), len(headings)
        poses = np.empty((n * m, 3))
        poses[:, 0] = np.repeat(positions[:, 0], m)
        poses[:, 1] = np.repeat(positions[:, 1], m)
        poses[:, 2] = np.tile(headings, n)
        lengths = candidate_lengths(space, poses, params)
        t_max = lengths.max(axis=1) * params.gain_t_max
        return cls(space, params, positions, t_max.reshape(n, m), table_key(space, params))

    @property
    def headings(self) -> FloatArray:
        return self.params.headings

    # Each computed once per table (a frozen dataclass still lets cached_property write its
    # instance dict): the controller reads them at every common reset.
    @cached_property
    def escapability(self) -> FloatArray:
        return np.asarray(self.t_max.max(axis=1)) if len(self.t_max) else np.empty(0)

    @cached_property
    def safety(self) -> FloatArray:
        if not len(self.t_max):
            return np.empty(0)
        with np.errstate(divide="ignore"):
            inv = 1.0 / self.t_max
        return np.asarray(self.t_max.shape[1] / inv.sum(axis=1))

    @cached_property
    def best_heading(self) -> FloatArray:
        if not len(self.t_max):
            return np.empty(0)
        return np.asarray(self.headings[np.argmax(self.t_max, axis=1)])

    def __len__(self) -> int:
        return len(self.positions)

    # -- bytes for caching ---------------------------------------------------------------

    def to_bytes(self) -> bytes:
        n, m = self.t_max.shape
        header = _HEADER.pack(_MAGIC, _VERSION, n, m, self.key.encode())
        return b"".join(
            [
                header,
                np.ascontiguousarray(self.positions, dtype="<f8").tobytes(),
                np.ascontiguousarray(self.t_max, dtype="<f8").tobytes(),
            ]
        )

    @classmethod
    def from_bytes(
        cls, data: bytes, space: PhysicalSpace, params: ControllerParams
    ) -> SkeletonTable:
        """Load a table written by :meth:`to_bytes`; the key must match space and params."""
        if len(data) < _HEADER.size:
            raise TableMismatchError("skeleton table bytes are truncated")
        magic, version, n, m, raw_key = _HEADER.unpack_from(data)
        if magic != _MAGIC or version != _VERSION:
            raise TableMismatchError("not a skeleton table of this version")
        key = raw_key.decode()
        if key != table_key(space, params):
            raise TableMismatchError("skeleton table was built for another space or parameters")
        expected = _HEADER.size + n * 16 + n * m * 8
        if len(data) != expected:
            raise TableMismatchError("skeleton table bytes have the wrong length")
        off = _HEADER.size
        positions = np.frombuffer(data, "<f8", n * 2, off).reshape(n, 2).astype(np.float64)
        off += n * 16
        t_max = np.frombuffer(data, "<f8", n * m, off).reshape(n, m).astype(np.float64)
        return cls(space, params, positions, t_max, key)


# A candidate curve costs about as much as nine edge tests before any edge is tested.
CANDIDATE_OWN_WORK = 9


def build_cost(space: PhysicalSpace, params: ControllerParams) -> float:
    """An estimate of :meth:`SkeletonTable.build`'s work, known before doing it.

    Cells (the floor at least ``buffer`` from every wall, over ``delta^2``) x headings x
    candidate curves x (edges and corners each candidate is tested against, plus the
    candidate's own work, about nine tests' worth): the build's inner loop, so a service
    can refuse a layout whose table would take hours. A unit took 0.8e-8 to 1.1e-8 s of
    one core here, from an empty 10 m room to 400 pillars (bench/bench_build_cost.py);
    counting the whole floor as cells, and edge tests alone, it took 0.26e-8 to 2.9e-8 s.
    """
    clearance = space.clearance(params.buffer)
    tests = len(clearance.edge_a) + len(clearance.reflex) + CANDIDATE_OWN_WORK
    return float(
        estimated_cells(space, params) * params.orientations * len(params.curvatures) * tests
    )


def estimated_cells(space: PhysicalSpace, params: ControllerParams) -> float:
    """About how many cells a table has: the floor a buffer from every wall over
    ``delta^2`` (at least one)."""
    return max(1.0, float(space.clearance(params.buffer).core().area) / params.delta**2)


def estimated_bytes(space: PhysicalSpace, params: ControllerParams) -> float:
    """About how much memory a table takes: a time per cell and heading, a position per
    cell (float64)."""
    return estimated_cells(space, params) * 8.0 * (params.orientations + 2)


def skeleton_positions(space: PhysicalSpace, params: ControllerParams) -> FloatArray:
    """Cell centres ``(P, 2)`` of the ``delta`` grid with ``buffer`` clearance."""
    clearance = space.clearance(params.buffer)
    minx, miny, maxx, maxy = space.walkable.bounds
    d = params.delta
    xs = minx + d / 2 + d * np.arange(max(1, int(np.ceil((maxx - minx) / d))))
    ys = miny + d / 2 + d * np.arange(max(1, int(np.ceil((maxy - miny) / d))))
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    gx, gy = gx.ravel(), gy.ravel()
    keep = clearance.inside(gx, gy)
    gx, gy = gx[keep], gy[keep]
    keep = clearance.wall_distance(gx, gy) >= params.buffer
    return np.stack([gx[keep], gy[keep]], axis=1)
