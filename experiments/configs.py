"""The experiment configurations of Sec. 4 (A-D), the single-user sanity check, and H:
rooms held out from all tuning (none of A-D's shapes: a U, a triangle, a turned and a round
room, obstacles, mixed sizes), to see whether a method's ranking carries to rooms it has
never met. ``all`` is A-D, the paper's sweep."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from experiments.errors import ExperimentError, LayoutFileError
from rdw_core.errors import InvalidSpaceError
from rdw_core.space import PhysicalSpace

LAYOUTS = Path(__file__).parent / "layouts"


@dataclass(frozen=True)
class Configuration:
    name: str
    experiment: str
    spaces: tuple[PhysicalSpace, ...]

    @property
    def users(self) -> int:
        return len(self.spaces)


def load_space(path: Path) -> PhysicalSpace:
    """A layout file; a bad one raises :class:`LayoutFileError` naming file and problem."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise LayoutFileError(f"{path}: cannot read it ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise LayoutFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        space = PhysicalSpace.from_dict(data)
    except InvalidSpaceError as exc:
        raise LayoutFileError(f"{path}: {exc}") from None
    if not space.name:
        # From the rings as given: the merged outlines lose a floor they enclose.
        space = PhysicalSpace(space.boundary, space.obstacle_rings, name=Path(path).stem)
    return space


def _rect(w: float, d: float) -> PhysicalSpace:
    return PhysicalSpace.rectangle(w, d, name=f"{w:g} x {d:g} m")


def configurations(experiment: str) -> list[Configuration]:
    """``experiment`` is A, B, C, D, all (A-D), H (held out), or sanity."""
    out: list[Configuration] = []
    if experiment in ("A", "all"):
        out += [Configuration(f"A-{n}", "A", (_rect(5, 5),) * n) for n in (2, 3, 4, 6)]
    if experiment in ("B", "all"):
        out += [Configuration(f"B-{n}", "B", (_rect(2.5, 5),) * n) for n in (2, 3, 4, 6)]
    if experiment in ("C", "all"):
        for combo in ("c1", "c2", "c3", "c1x2", "c2x2", "c3x2"):
            spaces = tuple(load_space(LAYOUTS / f"{combo}_{i}.json") for i in (1, 2, 3))
            out.append(Configuration(combo.upper().replace("X2", " x2"), "C", spaces))
    if experiment in ("D", "all"):
        for combo in ("d1", "d2"):
            spaces = tuple(load_space(LAYOUTS / f"{combo}_{i}.json") for i in (1, 2, 3))
            out.append(Configuration(combo.upper(), "D", spaces))
    if experiment == "H":
        for combo, users in (("h1", 3), ("h2", 2), ("h3", 4), ("h4", 2)):
            spaces = tuple(load_space(LAYOUTS / f"{combo}_{i}.json") for i in range(1, users + 1))
            out.append(Configuration(combo.upper(), "H", spaces))
    if experiment == "sanity":
        out += [Configuration(f"single-{s}", "sanity", (_rect(s, s),)) for s in (5, 10)]
    if not out:
        raise ExperimentError(
            f"unknown experiment {experiment!r}; use A, B, C, D, all, H or sanity"
        )
    return out
