"""A player's physical room: a boundary polygon with obstacles, validated once."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LinearRing, MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from rdw_core.boundary import Clearance
from rdw_core.errors import InvalidSpaceError
from rdw_core.params import FloatArray

MAX_EXTENT_M = 100.0
# Rooms are described near their own origin; the protocol bounds pose coordinates the same.
MAX_COORD = 1e4
MAX_VERTICES = 10_000
MAX_OBSTACLES = 1_000
DEFAULT_BUFFER = 0.4

PointsLike = Sequence[Sequence[float]] | FloatArray


class PhysicalSpace:
    """A validated room layout in metres.

    ``boundary`` is an ``(V, 2)`` ring (either winding, closed or not); ``obstacles`` a
    sequence of such rings inside it. Overlapping obstacles are merged. Every problem raises
    :class:`InvalidSpaceError` naming it. ``buffer`` is the reset distance the space must
    leave room for (the default of :class:`~rdw_core.params.ControllerParams`).
    """

    __slots__ = (
        "_clearances",
        "_key",
        "_outlines",
        "boundary",
        "name",
        "obstacle_rings",
        "obstacles",
        "walkable",
    )

    boundary: FloatArray
    obstacles: tuple[FloatArray, ...]  # merged: one outline per solid block of furniture
    obstacle_rings: tuple[FloatArray, ...]  # as given (counter-clockwise), for to_dict
    name: str
    walkable: Polygon | MultiPolygon

    def __init__(
        self,
        boundary: PointsLike,
        obstacles: Iterable[PointsLike] = (),
        *,
        name: str = "",
        buffer: float = DEFAULT_BUFFER,
    ) -> None:
        # The cheap checks (counts) come before any geometry, so an oversized upload is
        # refused in microseconds rather than after validating every ring.
        raw_obstacles = list(obstacles)
        if len(raw_obstacles) > MAX_OBSTACLES:
            raise InvalidSpaceError(
                f"the layout has {len(raw_obstacles)} obstacles; at most {MAX_OBSTACLES}"
            )
        n_vertices = _count_points(boundary) + sum(_count_points(o) for o in raw_obstacles)
        if n_vertices > MAX_VERTICES:
            raise InvalidSpaceError(
                f"the layout has {n_vertices} vertices; at most {MAX_VERTICES} are allowed"
            )
        ring = _ring(boundary, "boundary")
        outer = orient(Polygon(ring), sign=1.0)
        obstacle_polys = []
        for i, raw in enumerate(raw_obstacles):
            poly = Polygon(_ring(raw, f"obstacle {i}"))
            if not outer.covers(poly):
                raise InvalidSpaceError(f"obstacle {i} is not inside the boundary")
            obstacle_polys.append(poly)
        minx, miny, maxx, maxy = outer.bounds
        extent = max(maxx - minx, maxy - miny)
        if extent > MAX_EXTENT_M:
            raise InvalidSpaceError(
                f"the space is {extent:.1f} m across; at most {MAX_EXTENT_M:.0f} m is allowed"
            )
        merged = shapely.unary_union(obstacle_polys) if obstacle_polys else Polygon()
        walkable = outer.difference(merged) if obstacle_polys else outer
        walkable = _oriented(walkable)
        if walkable.is_empty or walkable.area <= 1e-9:
            raise InvalidSpaceError("the obstacles cover the whole space")
        self.boundary = np.asarray(outer.exterior.coords[:-1], dtype=np.float64)
        self.obstacles = tuple(
            np.asarray(orient(p, sign=1.0).exterior.coords[:-1], dtype=np.float64)
            for p in _polygons(merged)
        )
        # The merged outlines lose a floor that obstacles enclose (four bars around a
        # courtyard merge into one block with a hole): the layout is written back as given,
        # so that reading it again gives the same walkable floor, and the same tables.
        self.obstacle_rings = tuple(
            np.asarray(orient(p, sign=1.0).exterior.coords[:-1], dtype=np.float64)
            for p in obstacle_polys
        )
        self.name = name
        self.walkable = walkable
        self._clearances: dict[float, Clearance] = {}
        self._outlines: dict[float, Clearance] = {}
        self._key = _content_key(walkable)
        self.clearance(buffer)

    # -- derived geometry -------------------------------------------------------------

    def clearance(self, buffer: float) -> Clearance:
        """The reset geometry for ``buffer`` metres, built once per buffer value."""
        found = self._clearances.get(buffer)
        if found is None:
            if not (math.isfinite(buffer) and buffer >= 0):
                raise InvalidSpaceError(f"buffer={buffer!r} must be a finite distance >= 0")
            if self.walkable.buffer(-buffer).is_empty:
                raise InvalidSpaceError(
                    f"nothing walkable is left once the {buffer} m buffer is applied"
                )
            found = Clearance(self.walkable, buffer)
            self._clearances[buffer] = found
        return found

    def outline_clearance(self, buffer: float) -> Clearance:
        """The reset geometry of the outline alone (obstacles standing free are left out).

        A path meets its outline no sooner than the whole room, so contact lengths against
        it are upper bounds: the controller uses them to skip paths that cannot win. For a
        room without free-standing obstacles this is :meth:`clearance` itself.
        """
        found = self._outlines.get(buffer)
        if found is None:
            full = self.clearance(buffer)
            parts = (
                [self.walkable] if isinstance(self.walkable, Polygon) else list(self.walkable.geoms)
            )
            if not any(p.interiors for p in parts):
                found = full
            else:
                shells = [Polygon(p.exterior) for p in parts]
                found = Clearance(shells[0] if len(shells) == 1 else MultiPolygon(shells), buffer)
            self._outlines[buffer] = found
        return found

    @property
    def area(self) -> float:
        """Walkable area in square metres (obstacles removed)."""
        return float(self.walkable.area)

    @property
    def content_key(self) -> str:
        """A hash of the geometry: equal layouts share it, whatever their name."""
        return self._key

    # -- (de)serialisation to plain data ------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "boundary": self.boundary.tolist(),
            "obstacles": [o.tolist() for o in self.obstacle_rings],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, buffer: float = DEFAULT_BUFFER) -> PhysicalSpace:
        if not isinstance(data, Mapping):
            raise InvalidSpaceError("a space must be an object with a 'boundary'")
        if "boundary" not in data:
            raise InvalidSpaceError("the space has no 'boundary'")
        obstacles = data.get("obstacles", ())
        if not isinstance(obstacles, list | tuple):
            raise InvalidSpaceError("'obstacles' must be a list of rings")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise InvalidSpaceError("'name' must be a string")
        return cls(data["boundary"], obstacles, name=name, buffer=buffer)

    @classmethod
    def rectangle(cls, width: float, depth: float, *, name: str = "") -> PhysicalSpace:
        """An empty ``width`` x ``depth`` room with its corner at the origin."""
        return cls([(0, 0), (width, 0), (width, depth), (0, depth)], name=name)

    def __repr__(self) -> str:
        return (
            f"PhysicalSpace(name={self.name!r}, vertices={len(self.boundary)}, "
            f"obstacles={len(self.obstacles)}, area={self.area:.2f})"
        )


def _count_points(raw: Any) -> int:
    """How many points a ring lists, without converting it (0 when it is not a list)."""
    return len(raw) if isinstance(raw, Sequence | np.ndarray) else 0


def _ring(raw: PointsLike, what: str) -> FloatArray:
    try:
        given = np.asarray(raw)
    except (TypeError, ValueError):
        raise InvalidSpaceError(f"{what} must be a list of [x, y] points") from None
    # "1.5" and true are not coordinates (numpy would take a true among numbers for a 1).
    if given.dtype.kind not in "iuf" or _has_bool(raw):
        raise InvalidSpaceError(f"{what} must be a list of [x, y] points given as numbers")
    pts = given.astype(np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InvalidSpaceError(f"{what} must be a list of [x, y] points")
    if not np.isfinite(pts).all():
        raise InvalidSpaceError(f"{what} has a non-finite coordinate")
    if len(pts) > MAX_VERTICES:
        raise InvalidSpaceError(f"{what} has {len(pts)} vertices; at most {MAX_VERTICES}")
    if len(pts) >= 2 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    # Repeated consecutive points are harmless typing slips, not shape errors.
    keep = np.any(pts != np.roll(pts, 1, axis=0), axis=1) if len(pts) > 1 else np.ones(1, bool)
    pts = pts[keep]
    if len(pts) < 3:
        raise InvalidSpaceError(f"{what} has {len(pts)} distinct vertices; at least 3 are needed")
    if np.abs(pts).max() > MAX_COORD:
        raise InvalidSpaceError(f"{what} has a coordinate beyond {MAX_COORD:g} m of the origin")
    if shapely.MultiPoint(pts).convex_hull.area <= 1e-9:
        raise InvalidSpaceError(f"{what} has zero area")
    if not LinearRing(pts).is_simple:
        raise InvalidSpaceError(f"{what} is self-intersecting")
    return pts


def _has_bool(raw: Any) -> bool:
    return isinstance(raw, list | tuple) and any(
        isinstance(v, bool) for p in raw if isinstance(p, list | tuple) for v in p
    )


def _polygons(geom: Any) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def _oriented(geom: Any) -> Polygon | MultiPolygon:
    parts = [orient(p, sign=1.0) for p in _polygons(geom)]
    if len(parts) == 1:
        return parts[0]
    return MultiPolygon(parts)


def _content_key(walkable: Polygon | MultiPolygon) -> str:
    # Normalised (ring starts and order fixed) and snapped to a nanometre grid, so a layout
    # keeps its key through to_dict/from_dict and whatever the winding it was given in.
    canonical = shapely.normalize(shapely.set_precision(walkable, 1e-9))
    return hashlib.sha256(b"fairwalk-space-v1" + shapely.to_wkb(canonical)).hexdigest()[:32]
