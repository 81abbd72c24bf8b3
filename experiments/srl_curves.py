"""The training curves of the committed SRL policies, as one plot (docs/srl_training.png).

Run: .venv/bin/python -m experiments.srl_curves
"""

from __future__ import annotations

import sys
from pathlib import Path

from rdw_sim.methods.srl import committed_policies

OUT = Path(__file__).resolve().parent.parent / "docs" / "srl_training.png"


def main(out: Path = OUT) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    for policy in committed_policies():
        rows = policy.training["curve"]["rows"]
        steps = [r[0] / 1e6 for r in rows]
        ax.plot(steps, [r[1] for r in rows], label=f"{policy.room} m (mean)")
        ax.plot(steps, [r[2] for r in rows], linestyle=":", color=ax.lines[-1].get_color())
    ax.set_xlabel("environment steps (millions)")
    ax.set_ylabel("reward per user and episode (m)")
    ax.set_title("SRL policies, CMA-ES: population mean (solid) and best (dotted)", fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
