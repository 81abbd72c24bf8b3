"""Layouts shared by the tests."""

from __future__ import annotations

import functools

import numpy as np

from rdw_core.params import ControllerParams
from rdw_core.skeleton import SkeletonTable
from rdw_core.space import PhysicalSpace


@functools.cache
def rectangle_table(width: float, depth: float, name: str = "") -> SkeletonTable:
    """The skeleton table of a ``width`` x ``depth`` m room at the default parameters,
    built once per process on first use: a table built at import would be built by every
    pytest worker while collecting, for tests that most of them never run."""
    room = PhysicalSpace.rectangle(width, depth, name=name or f"{width} x {depth} m")
    return SkeletonTable.build(room, ControllerParams())


def square(side: float = 5.0) -> PhysicalSpace:
    return PhysicalSpace.rectangle(side, side, name=f"square-{side}")


def disc(radius: float = 3.0, vertices: int = 512) -> PhysicalSpace:
    a = np.linspace(0, 2 * np.pi, vertices, endpoint=False)
    return PhysicalSpace(np.c_[radius * np.cos(a), radius * np.sin(a)], name="disc")


def l_shape() -> PhysicalSpace:
    return PhysicalSpace([(0, 0), (6, 0), (6, 3), (3, 3), (3, 6), (0, 6)], name="L")


def holed() -> PhysicalSpace:
    return PhysicalSpace(
        [(0, 0), (10, 0), (10, 10), (0, 10)],
        [
            [(2, 2), (3, 2), (3, 3), (2, 3)],
            [(7, 2), (8, 2), (8, 3), (7, 3)],
            [(2, 7), (3, 7), (3, 8), (2, 8)],
            [(6.5, 6.5), (7.5, 6.5), (7.5, 7.5), (6.5, 7.5)],
        ],
        name="holed",
    )


def irregular() -> PhysicalSpace:
    """Non-convex with a triangular hole and an obstacle against a wall."""
    return PhysicalSpace(
        [(0, 0), (7, 0), (7, 2), (5, 4), (7, 6), (0, 6)],
        [[(1.5, 1.5), (3, 1.5), (2.2, 3)], [(0, 4.5), (1, 4.5), (1, 6), (0, 6)]],
        name="irregular",
    )


def pillars(n: int, side: float, size: float = 0.1) -> PhysicalSpace:
    """An ``n`` x ``n`` grid of square pillars ``size`` m wide in a ``side`` m room."""
    g, h = side / (n + 1), size / 2
    centres = [(i * g, j * g) for i in range(1, n + 1) for j in range(1, n + 1)]
    obstacles = [
        [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h)] for x, y in centres
    ]
    return PhysicalSpace([(0, 0), (side, 0), (side, side), (0, side)], obstacles, name="pillars")


def star(points: int = 12, outer: float = 4.0, inner: float = 2.0) -> PhysicalSpace:
    """A star-shaped room: ``points`` spikes ``outer`` m from the centre, ``inner`` between."""
    a = np.pi * np.arange(2 * points) / points
    r = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return PhysicalSpace(np.c_[r * np.cos(a), r * np.sin(a)], name="star")
