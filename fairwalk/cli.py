"""The ``fairwalk`` command: one entry point, a subcommand per job."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from server.shell.settings import Settings


def _demo(_: argparse.Namespace) -> int:
    """Run the controller once on two players in unequal rooms and print its decisions."""
    from rdw_core import (
        ControllerParams,
        MultiUserController,
        PhysicalSpace,
        SkeletonTable,
        UserState,
    )

    params = ControllerParams()
    small = SkeletonTable.build(PhysicalSpace.rectangle(2.5, 5, name="2.5 x 5 m"), params)
    large = SkeletonTable.build(PhysicalSpace.rectangle(8, 8, name="8 x 8 m"), params)
    users = [
        UserState(
            user_id="alice", table=small, x=0.45, y=2.5, heading=math.pi, remaining_distance=20
        ),
        UserState(user_id="bob", table=large, x=6.0, y=2.0, heading=0.0, remaining_distance=20),
    ]
    print("A common reset: alice is at her wall in a 2.5 x 5 m room, bob in an 8 x 8 m room.")
    for d in MultiUserController(params).on_common_reset(users):
        heading = "-" if d.reset_heading is None else f"{math.degrees(d.reset_heading):6.1f} deg"
        dest = "-" if d.destination is None else f"({d.destination[0]:.2f}, {d.destination[1]:.2f})"
        radius = "straight" if d.curvature == 0 else f"r = {1 / d.curvature:+.1f} m"
        print(
            f"  {d.user_id:<6} {d.role.value:<10} turn to {heading}, {radius}, "
            f"g_t = {d.translation_gain:.3f}, walks {d.walk_time:.2f} s, goes to {dest}"
        )
    print(f"  next common reset predicted in {d.bottleneck_time:.2f} s")
    return 0


def _serve(args: argparse.Namespace) -> int:
    """Run the room service on uvicorn (settings: flags, else FAIRWALK_* variables)."""
    from pydantic import ValidationError

    from server.shell import logs
    from server.shell.runner import serve
    from server.shell.settings import Settings

    try:
        settings = Settings.from_env(
            host=args.host,
            port=args.port,
            data_dir=args.data_dir,
            insecure=args.insecure or None,
            log_level=args.log_level,
            log_format=args.log_format,
            redis_url=args.redis,
        )
    except ValidationError as exc:
        err = exc.errors()[0]
        name = "FAIRWALK_" + str(err["loc"][0]).upper() if err["loc"] else "a setting"
        print(f"fairwalk serve: {name}: {err['msg']}", file=sys.stderr)
        return 2
    logs.configure(settings.log_level, settings.log_format)
    print(f"FairWalk on http://{settings.host}:{settings.port} (data in {settings.data_dir})")
    if not settings.api_keys:
        if not (_loopback(settings.host) or settings.insecure):
            print(
                f"refusing to serve {settings.host} with no API keys: anyone who reaches it "
                "could delete rooms and read players' poses. Set FAIRWALK_API_KEYS="
                "'server:<key>,read:<key>', or pass --insecure to serve it open anyway.",
                file=sys.stderr,
            )
            return 2
        print("open: no API keys are set, so every caller may create, seat and delete")
    if settings.redis_url:
        try:
            import redis
        except ImportError:
            print(
                "fairwalk serve: a cluster needs the Redis client: pip install -e '.[cluster]'",
                file=sys.stderr,
            )
            return 2
        try:  # one clear line now, rather than a traceback from the app's start-up
            redis.Redis.from_url(settings.redis_url, socket_connect_timeout=3).ping()
        except (redis.RedisError, ValueError) as exc:
            print(
                f"fairwalk serve: cannot reach Redis at {settings.redis_url}: {exc}",
                file=sys.stderr,
            )
            return 2
    if args.workers > 1:
        if not settings.redis_url:
            print(
                "fairwalk serve: --workers needs --redis (the processes share it)", file=sys.stderr
            )
            return 2
        return _serve_many(settings, args.workers)
    serve(settings)
    return 0


def _serve_many(settings: Settings, workers: int) -> int:
    """This process serves on the port given; ``workers - 1`` more ``fairwalk serve``
    processes on the ports after it, each with its own data folder, all in one cluster."""
    import os
    import signal
    import socket
    import subprocess

    from server.shell.runner import serve

    # Ids unique across machines sharing one Redis: the host name and the port.
    base = settings.node_id or f"{socket.gethostname()}-{settings.port}"
    # A wildcard bind address is no address to give clients: name this machine instead.
    public_host = socket.gethostname() if settings.host in ("0.0.0.0", "::") else settings.host
    redis_url = str(settings.redis_url)
    # uvicorn re-raises the signal that stopped it once it has shut down: exiting through
    # Python (not the default handler) lets the children be stopped below. Set before any
    # child starts, so a signal during the start stops them too.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    children: list[subprocess.Popen[bytes]] = []
    try:
        for i in range(1, workers):
            port = settings.port + i
            env = {
                **os.environ,
                "FAIRWALK_REDIS_URL": redis_url,
                "FAIRWALK_NODE_ID": f"{base}-{i}",
                "FAIRWALK_PUBLIC_URL": f"http://{public_host}:{port}",
            }
            data = str(settings.data_dir / f"node-{i}")
            cmd = [sys.executable, "-m", "fairwalk", "serve", "--host", settings.host,
                   "--port", str(port), "--data-dir", data]  # fmt: skip
            cmd += ["--log-level", settings.log_level, "--log-format", settings.log_format]
            if settings.insecure:
                cmd.append("--insecure")
            children.append(subprocess.Popen(cmd, env=env, preexec_fn=_die_with_parent))
            print(f"room process {i} on http://{settings.host}:{port}")
        # Each process announces its own address (a load balancer's would bounce redirects).
        public = f"http://{public_host}:{settings.port}"
        update = {"node_id": f"{base}-0", "public_url": public}
        serve(settings.model_copy(update=update))
    finally:
        for child in children:
            child.terminate()
        for child in children:
            try:
                child.wait(timeout=20)
            except subprocess.TimeoutExpired:
                child.kill()
    return 0


def _die_with_parent() -> None:
    """In a child of ``--workers``: get SIGTERM when the parent dies, however it dies
    (Linux's PR_SET_PDEATHSIG; elsewhere the parent's own shutdown stops the children)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # 1: PR_SET_PDEATHSIG


def _settings_table(_: argparse.Namespace) -> int:
    """Print the settings as the README's table (generated from the settings' own fields)."""
    from server.shell.settings import settings_table

    print(settings_table())
    return 0


def _loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _schema(args: argparse.Namespace) -> int:
    """Write the protocol's JSON Schemas (generated from the server's own models)."""
    from pathlib import Path

    import orjson

    from server.room.schema import client_schema, server_schema

    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    for side, schema in (("client", client_schema()), ("server", server_schema())):
        path = folder / f"{side}.schema.json"
        path.write_bytes(orjson.dumps(schema, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS))
        print(path)
    return 0


def _sim(args: argparse.Namespace) -> int:
    from experiments.cli import run

    return run(args)


def _bots(args: argparse.Namespace) -> int:
    import json

    from clients.sim_client.load import LoadPlan, format_summary, run_load

    plan = LoadPlan(
        server=args.server,
        rooms=args.rooms,
        players=args.players,
        rate=args.rate,
        duration=args.duration,
        spaces=tuple(args.spaces),
        method=args.method,
        procs=args.procs,
        seed=args.seed,
    )
    summary = run_load(plan)
    print(format_summary(summary))
    if args.json:
        with open(args.json, "w") as fh:
            # JSON has no NaN (a run without pings has no percentiles): null instead.
            json.dump(_json_safe(summary), fh, indent=2, allow_nan=False)
    return 0 if summary["failed"] == 0 else 1


def _json_safe(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def build_parser() -> argparse.ArgumentParser:
    from fairwalk import __version__
    from server.room.methods import METHODS as ROOM_METHODS

    parser = argparse.ArgumentParser(
        prog="fairwalk",
        description=__doc__,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"fairwalk {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    fmt = argparse.ArgumentDefaultsHelpFormatter
    bots = sub.add_parser(
        "bots", help="load-test a server on this machine with bot headsets", formatter_class=fmt
    )
    bots.add_argument("--server", default="http://127.0.0.1:8000", help="the service's URL")
    bots.add_argument("--rooms", type=int, default=1, help="rooms to create")
    bots.add_argument("--players", type=int, default=3, help="bots per room")
    bots.add_argument("--rate", type=float, default=90.0, help="poses per second per bot")
    bots.add_argument("--duration", type=float, default=30.0, help="seconds")
    bots.add_argument(
        "--spaces", nargs="*", default=[], help="layout JSON files, one per bot in turn"
    )
    bots.add_argument(
        "--method", default="bottleneck", choices=ROOM_METHODS, help="the rooms' method"
    )
    bots.add_argument("--procs", type=int, default=1, help="bot processes")
    bots.add_argument("--seed", type=int, default=0, help="seeds the bots' walks")
    bots.add_argument("--json", default=None, help="write the summary here")
    bots.set_defaults(run=_bots)
    from experiments.cli import add_arguments

    sim = sub.add_parser(
        "sim", help="run the paper's experiments in the simulator", formatter_class=fmt
    )
    add_arguments(sim)
    sim.set_defaults(run=_sim)
    from experiments import srl_train

    train = sub.add_parser(
        "train-srl",
        help="train the SRL baseline's policy for one room size (needs the train extra)",
        formatter_class=fmt,
    )
    srl_train.add_arguments(train)
    train.set_defaults(run=srl_train.run)
    serve = sub.add_parser("serve", help="run the room service")
    serve.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=None, help="port (default 8000)")
    serve.add_argument("--data-dir", default=None, help="where SQLite and the secret live")
    serve.add_argument(
        "--log-level",
        default=None,
        choices=("debug", "info", "warning", "error"),
        help="the service log's level (default info)",
    )
    serve.add_argument(
        "--log-format", default=None, choices=("text", "json"), help="log lines (default text)"
    )
    serve.add_argument(
        "--insecure",
        action="store_true",
        help="serve a non-loopback address with no API keys (anyone may do anything)",
    )
    serve.add_argument(
        "--redis",
        default=None,
        metavar="URL",
        help="join the cluster sharing this Redis (redis://host:port/db); none: run alone",
    )
    serve.add_argument(
        "--workers",
        type=int,
        default=1,
        help="room processes on this machine, on --port and the ports after it (needs --redis)",
    )
    serve.set_defaults(run=_serve)
    schema = sub.add_parser(
        "schema", help="write the WebSocket protocol's JSON Schemas", formatter_class=fmt
    )
    schema.add_argument("--out", default="docs/schema", help="folder to write them into")
    schema.set_defaults(run=_schema)
    table = sub.add_parser("settings", help="print every FAIRWALK_* setting as a table")
    table.set_defaults(run=_settings_table)
    demo = sub.add_parser("demo", help="show one controller decision for two players")
    demo.set_defaults(run=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from clients.errors import ClientError
    from experiments.errors import ExperimentError
    from rdw_core.errors import RdwError
    from rdw_sim.errors import SimError
    from server.errors import ServerError

    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except (ClientError, ExperimentError, RdwError, SimError, ServerError) as exc:
        print(f"fairwalk {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
