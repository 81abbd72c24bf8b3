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

# The methods every other is tested against, and the summary key of each test's p-values.
REFERENCES = {"bottleneck": "mannwhitney_p", "fairwalk": "mannwhitney_p_fairwalk"}
# Whose each method is: the paper's own comparison (its baselines and its method), or
# added by this project (the APFs, and the no-redirection reference).
ORIGIN = {
    "bottleneck": "the paper's method",
    "fairwalk": "FairWalk (beyond the paper)",
    "s2c": "paper baseline",
    "s2o": "paper baseline",
    "zigzag": "paper baseline",
    "dapf": "paper baseline",
    "srl": "paper baseline",
    "thomas-apf": "added (APF)",
    "messinger-apf": "added (APF)",
    "none": "reference (R2G)",
}
PAPER_BASELINES = tuple(m for m, o in ORIGIN.items() if o == "paper baseline")
ADDED_APFS = tuple(m for m, o in ORIGIN.items() if o == "added (APF)")
SIGNIFICANT = 0.01


def statistics(groups: dict[str, list[int]]) -> dict[str, Any]:
    """Kruskal-Wallis H over methods, then Mann-Whitney U (two-sided) of each method against
    each reference in :data:`REFERENCES` that ran, Bonferroni-adjusted for the number of
    comparisons against that reference."""
    from scipy import stats

    out: dict[str, Any] = {"kruskal_p": None}
    samples = [np.asarray(v) for v in groups.values()]
    if len(samples) >= 2 and len({float(x) for s in samples for x in s}) > 1:
        out["kruskal_p"] = float(stats.kruskal(*samples).pvalue)
    for reference, key in REFERENCES.items():
        out[key] = {}
        if reference not in groups:
            continue
        others = [m for m in groups if m != reference]
        for m in others:
            if len(set(groups[m]) | set(groups[reference])) <= 1:
                p = 1.0
            else:
                p = float(
                    stats.mannwhitneyu(groups[m], groups[reference], alternative="two-sided").pvalue
                )
            out[key][m] = min(1.0, p * len(others))
    return out


def ordering(entry: dict[str, Any]) -> dict[str, Any]:
    """Where one configuration's results put the paper's method and FairWalk's.

    ``paper_holds``: ``bottleneck`` has a lower median than every paper baseline that ran,
    each at p < 0.01 (Bonferroni); ``beats_apfs`` the same against the added APFs;
    ``fairwalk_lowest`` the same for ``fairwalk`` against every other method, and
    ``fairwalk_ratio`` its mean over the best other method's mean.
    """
    ms = entry["methods"]

    def beats(method: str, rivals: Sequence[str], key: str) -> bool | None:
        rivals = [r for r in rivals if r in ms and r != method]
        if method not in ms or not rivals:
            return None
        return all(
            ms[method]["median"] < ms[r]["median"] and entry[key].get(r, 1.0) < SIGNIFICANT
            for r in rivals
        )

    out: dict[str, Any] = {
        "paper_holds": beats("bottleneck", PAPER_BASELINES, "mannwhitney_p"),
        "beats_apfs": beats("bottleneck", ADDED_APFS, "mannwhitney_p"),
        "fairwalk_lowest": beats("fairwalk", list(ms), "mannwhitney_p_fairwalk"),
        "fairwalk_ratio": None,
    }
    others = [m for m in ms if m != "fairwalk"]
    if "fairwalk" in ms and others:
        best = min(ms[m]["mean"] for m in others)
        if best > 0:  # a method with no resets at all leaves nothing to compare against
            out["fairwalk_ratio"] = ms["fairwalk"]["mean"] / best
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
        entry["ordering"] = ordering(entry)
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
    lines += ordering_section(summary)
    for c in summary["configurations"]:
        lines += [
            f"## {c['name']} ({c['users']} users: {', '.join(c['spaces'])})",
            "",
            "| method | median | IQR | mean | virtual m between resets"
            " | p vs bottleneck | p vs fairwalk | whose |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m in grouped(methods):
            s = c["methods"][m]
            p = [c.get(key, {}).get(m) for key in REFERENCES.values()]
            ptxt = ["-" if v is None else f"{v:.2g}" for v in p]
            lines.append(
                f"| {m} | {s['median']:.1f} | {s['q1']:.1f}-{s['q3']:.1f} | {s['mean']:.2f} | "
                f"{s['distance_between_resets']:.1f} | {ptxt[0]} | {ptxt[1]} | "
                f"{ORIGIN.get(m, '-')} |"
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
        for m in grouped(methods):
            cells = [f"{c['methods'][m]['mean']:.2f}" for c in sanity["configurations"]]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    path.write_text("\n".join(lines))


def grouped(methods: Sequence[str]) -> list[str]:
    """Methods in report order: the paper's, FairWalk's, the paper's baselines, the added
    APFs, then the rest (the reference without redirection)."""
    order = ["bottleneck", "fairwalk", *PAPER_BASELINES, *ADDED_APFS]
    return [m for m in order if m in methods] + [m for m in methods if m not in order]


def _mark(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "**no**")


def ordering_section(summary: dict[str, Any]) -> list[str]:
    """Where the paper's ordering holds, and how FairWalk's method fares, per configuration
    (criteria in :func:`ordering`)."""
    configs = [c for c in summary["configurations"] if "ordering" in c]
    if not configs:
        return []
    lines = [
        "## Where the paper's ordering holds",
        "",
        f"`bottleneck` below every paper baseline (lower median, Mann-Whitney p < {SIGNIFICANT}"
        " after Bonferroni), below the APFs this project added, and `fairwalk` below every"
        " other method, with its mean over the best other method's mean.",
        "",
        "| config | bottleneck < paper baselines | bottleneck < APFs | fairwalk lowest"
        " | fairwalk / best other |",
        "|---|---|---|---|---|",
    ]
    ratios = []
    for c in configs:
        o = c["ordering"]
        r = o["fairwalk_ratio"]
        if r is not None and r > 0:
            ratios.append(r)
        lines.append(
            f"| {c['name']} | {_mark(o['paper_holds'])} | {_mark(o['beats_apfs'])} | "
            f"{_mark(o['fairwalk_lowest'])} | {'-' if r is None else f'{r:.3f}'} |"
        )
    counts = {
        k: sum(1 for c in configs if c["ordering"][k])
        for k in ("paper_holds", "beats_apfs", "fairwalk_lowest")
    }
    lines += ["", f"In {len(configs)} configurations: the paper's ordering holds in "
              f"{counts['paper_holds']}, `bottleneck` beats the APFs in {counts['beats_apfs']}, "
              f"`fairwalk` is lowest in {counts['fairwalk_lowest']}"]  # fmt: skip
    if ratios:
        gm = float(np.exp(np.mean(np.log(ratios))))
        lines[-1] += f"; fairwalk / best other: geometric mean {gm:.3f}, worst {max(ratios):.3f}"
    lines[-1] += "."
    return [*lines, ""]


def readme_table(summary: dict[str, Any], methods: Sequence[str]) -> list[str]:
    """The README's table: median common resets per configuration, lowest in bold."""
    order = grouped(methods)
    lines = ["| config | " + " | ".join(order) + " |", "|---|" + "---|" * len(order)]
    for c in summary["configurations"]:
        medians = {m: c["methods"][m]["median"] for m in order}
        low = min(medians.values())
        cells = [f"**{v:g}**" if v == low else f"{v:g}" for v in medians.values()]
        lines.append(f"| {c['name']} | " + " | ".join(cells) + " |")
    return lines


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
            data = [
                [t.common_resets for t in by_key[(c["name"], m)].trials] for m in grouped(methods)
            ]
            ax.boxplot(data, tick_labels=grouped(methods), showfliers=True)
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
