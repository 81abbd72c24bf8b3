"""Outputs of a sweep: per-trial CSV, summary.json, a Markdown report and box plots."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.configs import Configuration
from experiments.sweep import JobResult


def statistics(groups: dict[str, list[int]], reference: str = "bottleneck") -> dict[str, Any]:
    """Kruskal-Wallis H over methods, then Mann-Whitney U of each against ``reference``,
    Bonferroni-adjusted for the number of comparisons."""
    from scipy import stats

    out: dict[str, Any] = {"kruskal_p": None, "mannwhitney_p": {}}
    samples = [np.asarray(v) for v in groups.values()]
    if len(samples) >= 2 and len({float(x) for s in samples for x in s}) > 1:
        out["kruskal_p"] = float(stats.kruskal(*samples).pvalue)
    if reference in groups:
        others = [m for m in groups if m != reference]
        for m in others:
            if len(set(groups[m]) | set(groups[reference])) <= 1:
                p = 1.0
            else:
                p = float(
                    stats.mannwhitneyu(groups[m], groups[reference], alternative="two-sided").pvalue
                )
            out["mannwhitney_p"][m] = min(1.0, p * len(others))
    return out


def summarise(
    configs: Sequence[Configuration], methods: Sequence[str], results: Sequence[JobResult]
) -> dict[str, Any]:
    by_key = {(r.configuration, r.method): r for r in results}
    out = []
    for c in configs:
        groups = {m: [t.common_resets for t in by_key[(c.name, m)].trials] for m in methods}
        entry: dict[str, Any] = {
            "name": c.name,
            "experiment": c.experiment,
            "users": c.users,
            "spaces": [s.name for s in c.spaces],
            "methods": {},
        }
        for m, v in groups.items():
            arr = np.asarray(v, dtype=float)
            trials = by_key[(c.name, m)].trials
            entry["methods"][m] = {
                "trials": len(v),
                "median": float(np.median(arr)),
                "q1": float(np.percentile(arr, 25)),
                "q3": float(np.percentile(arr, 75)),
                "mean": float(arr.mean()),
                "distance_between_resets": float(
                    np.mean([t.distance_between_resets for t in trials])
                ),
                "completed": int(sum(t.completed for t in trials)),
                "wall_time": by_key[(c.name, m)].wall_time,
            }
        entry.update(statistics(groups))
        out.append(entry)
    return {"configurations": out}


CSV_HEADER = (
    "configuration",
    "experiment",
    "method",
    "trial",
    "common_resets",
    "resets_triggered",
    "virtual_distance_mean",
    "physical_distance_mean",
    "distance_between_resets",
    "mean_translation_gain",
    "injected_rotation_mean",
    "sim_time",
    "completed",
)


def trial_rows(results: Sequence[JobResult], configs: Sequence[Configuration]) -> list[list[str]]:
    """One row of text per trial, as ``trials.csv`` holds it (what reproduction compares)."""
    experiment = {c.name: c.experiment for c in configs}
    return [
        [
            r.configuration,
            experiment[r.configuration],
            r.method,
            str(i),
            str(t.common_resets),
            " ".join(map(str, t.resets_triggered)),
            f"{np.mean(t.virtual_distance):.3f}",
            f"{np.mean(t.physical_distance):.3f}",
            f"{t.distance_between_resets:.3f}",
            f"{np.mean(t.mean_translation_gain):.4f}",
            f"{np.mean(t.injected_rotation):.3f}",
            f"{t.sim_time:.2f}",
            str(int(t.completed)),
        ]
        for r in results
        for i, t in enumerate(r.trials)
    ]


def write_csv(path: Path, results: Sequence[JobResult], configs: Sequence[Configuration]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_HEADER)
        w.writerows(trial_rows(results, configs))


# Whose each method is: the paper's own comparison (its baselines and its method), or
# added by this project (the APFs, and the no-redirection reference).
ORIGIN = {
    "bottleneck": "the paper's method",
    "s2c": "paper baseline",
    "s2o": "paper baseline",
    "zigzag": "paper baseline",
    "dapf": "paper baseline",
    "srl": "paper baseline",
    "thomas-apf": "added (APF)",
    "messinger-apf": "added (APF)",
    "none": "reference (R2G)",
}


def write_markdown(
    path: Path,
    summary: dict[str, Any],
    methods: Sequence[str],
    command: str,
    wall_time: float,
    sanity: dict[str, Any] | None,
) -> None:
    lines = [
        "# Common resets per trial",
        "",
        f"Command: `{command}`",
        "",
        f"Wall time of the sweep: {wall_time:.0f} s.",
        "",
    ]
    settings = summary.get("settings")
    if settings:
        p = settings["params"]
        speeds = settings["speeds"] or "1 m/s for every user"
        lines += [
            f"Step dt = {settings['dt']:g} s; reset buffer {p['buffer']:g} m; virtual distance "
            f"{settings['distance']:g} m per user; speeds {speeds}; controller parameters "
            + ", ".join(f"{k} = {v}" for k, v in p.items() if k != "buffer")
            + ".",
            "",
        ]
    for c in summary["configurations"]:
        lines += [
            f"## {c['name']} ({c['users']} users: {', '.join(c['spaces'])})",
            "",
            "| method | median | IQR | mean | virtual m between resets"
            " | p vs bottleneck (Bonferroni) | whose |",
            "|---|---|---|---|---|---|---|",
        ]
        for m in methods:
            s = c["methods"][m]
            p = c["mannwhitney_p"].get(m)
            ptxt = "-" if p is None else f"{p:.2g}"
            lines.append(
                f"| {m} | {s['median']:.1f} | {s['q1']:.1f}-{s['q3']:.1f} | {s['mean']:.2f} | "
                f"{s['distance_between_resets']:.1f} | {ptxt} | {ORIGIN.get(m, '-')} |"
            )
        kp = c["kruskal_p"]
        lines += [
            "",
            f"Kruskal-Wallis p = {kp:.2g}" if kp is not None else "Kruskal-Wallis: no variation",
            "",
        ]
    if sanity:
        lines += [
            "## Single-user sanity check: resets per 400 m",
            "",
            "One user alone; a method that redirects correctly should not do worse than `none`.",
            "",
            "| method | " + " | ".join(c["name"] for c in sanity["configurations"]) + " |",
            "|---|" + "---|" * len(sanity["configurations"]),
        ]
        for m in methods:
            cells = [f"{c['methods'][m]['mean']:.2f}" for c in sanity["configurations"]]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    path.write_text("\n".join(lines))


def write_plots(
    out: Path, summary: dict[str, Any], results: Sequence[JobResult], methods: Sequence[str]
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_key = {(r.configuration, r.method): r for r in results}
    paths = []
    experiments = sorted({c["experiment"] for c in summary["configurations"]})
    for exp in experiments:
        configs = [c for c in summary["configurations"] if c["experiment"] == exp]
        fig, axes = plt.subplots(1, len(configs), figsize=(3.2 * len(configs), 3.6), squeeze=False)
        for ax, c in zip(axes[0], configs, strict=True):
            data = [[t.common_resets for t in by_key[(c["name"], m)].trials] for m in methods]
            ax.boxplot(data, tick_labels=list(methods), showfliers=True)
            ax.set_title(c["name"], fontsize=9)
            ax.tick_params(axis="x", labelrotation=70, labelsize=7)
            ax.set_ylabel("common resets")
        fig.suptitle(f"Experiment {exp}")
        fig.tight_layout()
        path = out / f"boxplot_{exp}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2))
