"""Draw the C and D room layouts (experiments/layouts/*.json) to docs/layouts.png.

Run: .venv/bin/python -m experiments.draw_layouts
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from experiments.configs import LAYOUTS, load_space

COMBOS = ["c1", "c2", "c3", "d1", "d2"]


def main(out: Path = Path("docs/layouts.png")) -> None:
    fig, axes = plt.subplots(len(COMBOS), 3, figsize=(9, 3 * len(COMBOS)))
    for row, combo in enumerate(COMBOS):
        for col in range(3):
            space = load_space(LAYOUTS / f"{combo}_{col + 1}.json")
            ax = axes[row, col]
            bx, by = zip(*[*space.boundary.tolist(), space.boundary[0].tolist()], strict=True)
            ax.fill(bx, by, color="#e8eef7", edgecolor="#274b7a", linewidth=1.5)
            for obstacle in space.obstacles:
                ox, oy = zip(*[*obstacle.tolist(), obstacle[0].tolist()], strict=True)
                ax.fill(ox, oy, color="#9aa5b1", edgecolor="#3d4852")
            inner = space.walkable.buffer(-0.4)
            for geom in getattr(inner, "geoms", [inner]):
                for ring in (geom.exterior, *geom.interiors):
                    ix, iy = ring.xy
                    ax.plot(ix, iy, color="#d08a2b", linewidth=0.8, linestyle="--")
            ax.set_title(f"{combo.upper()}-{col + 1}: {space.name}", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-0.5, 8.5)
            ax.set_ylim(-0.5, 6.5)
            ax.tick_params(labelsize=7)
    fig.suptitle(
        "Layouts of experiments C and D (metres; dashed: the 0.4 m reset buffer)."
        " C x2 doubles every side.",
        fontsize=10,
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main()
