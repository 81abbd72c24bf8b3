"""``fairwalk sim``: the paper's experiments, or a user's own rooms, side by side."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from experiments.configs import Configuration, configurations, load_space
from experiments.errors import ExperimentError, LayoutFileError
from experiments.report import summarise, write_csv, write_json, write_markdown, write_plots
from experiments.sweep import run_sweep
from rdw_core.errors import RdwError
from rdw_core.params import ControllerParams
from rdw_sim import METHODS, SimConfig
from rdw_sim.batch import fitting_dt
from rdw_sim.errors import InvalidSetupError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--experiment",
        choices=["A", "B", "C", "D", "all", "H"],
        default=None,
        help="the paper's A-D (all: the four), or H: rooms held out from all tuning",
    )
    p.add_argument(
        "--spaces", nargs="+", type=Path, default=None, help="your own room layouts (one per user)"
    )
    p.add_argument("--method", default=None, help="with --spaces: one method")
    p.add_argument("--methods", nargs="+", default=None, choices=METHODS)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--distance", type=float, default=400.0, help="virtual metres per user per trial"
    )
    p.add_argument(
        "--dt",
        type=float,
        default=None,
        help=f"simulation step, seconds (default {SimConfig().dt}, or less where a step "
        "would cross the reset buffer)",
    )
    p.add_argument(
        "--buffer",
        type=float,
        default=ControllerParams().buffer,
        help="reset distance from walls and obstacles, metres",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a ControllerParams field (k, delta, orientations, min_radius, ...); repeatable",
    )
    p.add_argument(
        "--speeds",
        nargs="+",
        type=float,
        default=None,
        help="virtual walking speed of each user, m/s (one per user; default 1 for all)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the jobs on this Dask distributed cluster (its workers need FairWalk "
        "installed) instead of --workers local processes",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=5.0,
        metavar="SECONDS",
        help="how long to wait for the Dask scheduler to answer before giving up",
    )
    p.add_argument("--out", type=Path, default=Path("out/sim"))
    p.add_argument("--no-sanity", action="store_true", help="skip the single-user sanity table")


def run(args: argparse.Namespace) -> int:
    command = "fairwalk sim " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    if args.spaces:
        try:
            spaces = tuple(load_space(p) for p in args.spaces)
        except LayoutFileError as exc:
            print(f"fairwalk sim: {exc}", file=sys.stderr)
            return 2
        configs = [Configuration("custom", "custom", spaces)]
        methods = [args.method] if args.method else list(args.methods or METHODS)
    else:
        configs = configurations(args.experiment or "all")
        methods = list(args.methods or METHODS)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        print(
            f"fairwalk sim: unknown method {bad[0]!r}; choose from {', '.join(METHODS)}",
            file=sys.stderr,
        )
        return 2
    if args.trials < 1:
        print("fairwalk sim: --trials must be at least 1", file=sys.stderr)
        return 2
    try:
        params = controller_params(args.param, args.buffer)
    except ExperimentError as exc:
        print(f"fairwalk sim: {exc}", file=sys.stderr)
        return 2
    speeds = tuple(args.speeds) if args.speeds else None
    if speeds is not None and any(c.users != len(speeds) for c in configs):
        counts = sorted({c.users for c in configs})
        print(
            f"fairwalk sim: --speeds gives {len(speeds)} speeds; the configurations have "
            f"{', '.join(map(str, counts))} users",
            file=sys.stderr,
        )
        return 2
    dt = args.dt
    try:  # distance, dt and speeds named as the simulator checks them
        SimConfig(distance=args.distance, dt=SimConfig().dt if dt is None else dt, speeds=speeds)
    except InvalidSetupError as exc:
        print(f"fairwalk sim: {exc}", file=sys.stderr)
        return 2
    top = max(speeds) if speeds else SimConfig().speed
    if dt is None:
        dt = fitting_dt(params.buffer, top, params.gain_t_min, SimConfig().dt)
    elif not 0 < dt <= fitting_dt(params.buffer, top, params.gain_t_min, dt):
        print(
            f"fairwalk sim: --dt {dt} lets a user walk through the {params.buffer} m buffer in "
            f"one step; use --dt {fitting_dt(params.buffer, top, params.gain_t_min, 1.0)} or less",
            file=sys.stderr,
        )
        return 2
    sim = SimConfig(distance=args.distance, dt=dt, speeds=speeds)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = run_sweep(
        configs,
        methods,
        trials=args.trials,
        seed=args.seed,
        workers=args.workers,
        sim=sim,
        params=params,
        scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
    )
    sanity = None
    if not args.spaces and not args.no_sanity:
        sanity_configs = configurations("sanity")
        sanity_results = run_sweep(
            sanity_configs,
            methods,
            trials=args.trials,
            seed=args.seed,
            workers=args.workers,
            sim=replace(sim, speeds=None),
            params=params,
            scheduler=args.scheduler,
            scheduler_timeout=args.scheduler_timeout,
        )
        sanity = summarise(sanity_configs, methods, sanity_results)
        write_json(args.out / "sanity.json", sanity)
    wall = time.perf_counter() - t0
    summary = summarise(configs, methods, results)
    summary["command"] = command
    summary["settings"] = {
        "dt": sim.dt,
        "distance": sim.distance,
        "speeds": list(speeds) if speeds else None,
        "params": params_dict(params),
    }
    summary["wall_time"] = wall
    write_csv(args.out / "trials.csv", results, configs)
    write_json(args.out / "summary.json", summary)
    write_markdown(args.out / "report.md", summary, methods, command, wall, sanity)
    plots = write_plots(args.out, summary, results, methods)
    size = f"{len(configs)} configurations x {len(methods)} methods x {args.trials} trials"
    print(f"{size} in {wall:.0f} s")
    for c in summary["configurations"]:
        best = min(methods, key=lambda m: c["methods"][m]["median"])
        med = ", ".join(f"{m} {c['methods'][m]['median']:.0f}" for m in methods)
        print(f"  {c['name']:<8} median common resets: {med}  (fewest: {best})")
    print(f"wrote {args.out / 'report.md'}, summary.json, trials.csv and {len(plots)} box plots")
    return 0


def controller_params(assignments: list[str], buffer: float) -> ControllerParams:
    """``ControllerParams`` from ``NAME=VALUE`` strings (typed by each field's default)."""
    default = ControllerParams()
    known = {f.name: f for f in fields(ControllerParams) if f.init}
    values: dict[str, Any] = {"buffer": buffer}
    for item in assignments:
        name, sep, raw = item.partition("=")
        if not sep or name not in known:
            raise ExperimentError(
                f"--param takes NAME=VALUE with NAME one of {', '.join(known)}; got {item!r}"
            )
        kind = type(getattr(default, name))
        try:
            values[name] = kind(raw)
        except ValueError:
            raise ExperimentError(f"--param {name}: {raw!r} is not a {kind.__name__}") from None
    try:
        return ControllerParams(**values)
    except RdwError as exc:
        raise ExperimentError(f"--param: {exc}") from None


def params_dict(params: ControllerParams) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in fields(ControllerParams) if f.init}
