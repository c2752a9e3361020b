"""``sgtm serve``, ``sgtm db upgrade|set-password`` and ``sgtm bench api|dashboard|labels``: the service's command
line."""

from __future__ import annotations

import argparse
import asyncio
import errno
import json
import os
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from server.cli.arguments import add_db_arguments, service_settings
from server.cli.output import CliError

if TYPE_CHECKING:
    from server.config import Settings


def _check_port(host: str, port: int) -> None:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            why = "is in use" if e.errno == errno.EADDRINUSE else f"cannot be bound ({e.strerror})"
            raise CliError(f"--port {port} on {host} {why}") from None


def _warn_coarse_cable(settings: Settings) -> None:
    """Say so when this process's simulated trials run on another cable than the protocol's."""
    from server.sim.world import CABLE_VERTICES_ENV, WorldConfig

    default = WorldConfig().cable.n_vertices
    if settings.sim_cable_vertices not in (None, default):
        print(
            f"sgtm: warning: {CABLE_VERTICES_ENV}={settings.sim_cable_vertices}: simulated trials run on a coarser "
            f"cable than the protocol's {default} vertices (for smoke tests, not for figures)",
            file=sys.stderr,
        )


def _serve(args: argparse.Namespace) -> int:
    settings = service_settings(args)  # checked before the app's imports (seconds), so a bad flag fails at once
    _check_port(settings.host, settings.port)
    if (
        settings.backend == "robot"
        and settings.robot_config is None
        and settings.run_jobs
        and not settings.robot_standin
    ):
        raise CliError(
            "--backend robot needs --robot-config lab.toml (docs/hardware.md describes the file), or --no-runner "
            "with a robot worker (sgtm worker --kinds robot --robot-config lab.toml)"
        )
    if settings.robot_config is not None:
        from server.robot.lab_config import LabConfig, LabConfigError

        try:
            LabConfig.load(settings.robot_config)
        except LabConfigError as e:
            raise CliError(str(e)) from e
    _warn_coarse_cable(settings)
    if settings.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"sgtm: warning: listening on {settings.host}, not loopback: put it behind HTTPS", file=sys.stderr)
    shown = "localhost" if settings.host in ("127.0.0.1", "::1") else settings.host
    db = "SQLite in " + str(settings.data_dir) if settings.database_url is None else "PostgreSQL"
    jobs = f"{settings.workers} simulation workers" if settings.run_jobs else "no job runner: sgtm worker runs jobs"
    print(
        f"sgtm: serving on http://{shown}:{settings.port}/  (API docs: http://{shown}:{settings.port}/api/docs; "
        f"backend {settings.backend}; {jobs}; {db})",
        flush=True,
    )
    import uvicorn

    from server.api.transport import ConnectionLimits, uvicorn_options
    from server.app import create_app

    limits = ConnectionLimits(
        header_timeout_s=settings.header_timeout_s,
        body_timeout_s=settings.body_timeout_s,
        max_header_bytes=settings.max_header_bytes,
        max_connections=settings.max_connections,
    )
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=args.log_level,
        timeout_graceful_shutdown=10,
        **uvicorn_options(limits),
    )
    return 0


def _kinds(text: str) -> tuple[str, ...]:
    names = tuple(dict.fromkeys(k.strip() for k in text.split(",") if k.strip()))
    bad = [k for k in names if k not in ("sim", "train", "robot")]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{', '.join(bad) or 'nothing'}: the kinds are sim, train and robot")
    return names


def _worker(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    settings = service_settings(args)  # before the runner's imports, as in ``sgtm serve``
    if settings.robot_config is not None:
        from server.robot.lab_config import LabConfig, LabConfigError

        try:
            LabConfig.load(settings.robot_config)
        except LabConfigError as e:
            raise CliError(str(e)) from e
    from server.jobs.worker import run_worker

    _warn_coarse_cable(settings)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    asyncio.run(run_worker(settings, announce=lambda m: print(m, flush=True)))
    return 0


def _db_upgrade(args: argparse.Namespace) -> int:
    from server.db.migrate import current, upgrade

    settings = service_settings(args)
    try:
        upgrade(settings.db_url, args.revision)
        print(f"sgtm: database at revision {current(settings.db_url)}")
    except (OSError, ConnectionError) as e:
        raise CliError(f"cannot reach the database: {e}") from None
    except RuntimeError as e:  # a migration that refuses the data it found names it
        raise CliError(str(e)) from None
    return 0


def _set_password(args: argparse.Namespace) -> int:
    from server.db.credentials import random_password

    settings = service_settings(args)
    pw = args.password or os.environ.get("SGTM_NEW_PASSWORD") or random_password()
    if len(pw) < 8:
        raise CliError("--password: at least 8 characters")

    async def go() -> bool:
        from sqlalchemy import update

        from server.db.credentials import hash_password
        from server.db.engine import make_engine, make_sessionmaker
        from server.db.migrate import upgrade_async
        from server.db.models import User
        from server.db.usernames import named

        await upgrade_async(settings.db_url)
        engine = make_engine(settings.db_url)
        try:
            async with make_sessionmaker(engine)() as s:
                res = await s.execute(update(User).where(named(args.username)).values(password_hash=hash_password(pw)))
                await s.commit()
                return res.rowcount == 1
        finally:
            await engine.dispose()

    if not asyncio.run(go()):
        raise CliError(f"no user {args.username!r}")
    print(
        f"sgtm: new password for {args.username}: {pw}"
        if not args.password
        else f"sgtm: password of {args.username} changed"
    )
    return 0


def _bench_api(args: argparse.Namespace) -> int:
    from server.bench.api import describe, run

    out = run(
        clients=args.clients,
        duration_s=args.duration,
        sim_trials=args.sim_trials,
        listed=args.listed,
        database_url=args.database_url,
        progress=not args.json,
        client=args.client,
    )
    print(json.dumps(out) if args.json else "\n".join(describe(out)))
    return 0


def _bench_events(args: argparse.Namespace) -> int:
    from server.bench.events import describe, run
    from server.cli.output import print_figures, step_bar

    if args.events < 1 or args.rate <= 0:
        raise CliError("--events must be at least 1 and --rate positive")
    with step_bar(not args.json, "bench events") as step:
        out = run(args.database_url, args.events, args.rate, step)
    return print_figures(out, describe, args.json)


def _bench_scale(args: argparse.Namespace) -> int:
    from server.bench.scale import describe, run
    from server.cli.output import print_figures, step_bar

    for p in (args.events, *args.log):
        if not p.is_file():
            raise CliError(f"{p}: no such file")
    if any(n < 1 for n in args.writers):
        raise CliError("--writers takes counts of at least 1")
    with step_bar(not args.json, "bench scale") as step:
        try:
            out = run(args.events, args.log, args.database_url, args.writers, step)
        except (ValueError, KeyError, json.JSONDecodeError) as e:
            raise CliError(f"cannot read the recorded events or logs: {e}") from None
    return print_figures(out, describe, args.json)


def _bench_soak(args: argparse.Namespace) -> int:
    from server.bench.soak import SoakConfig, describe, run
    from server.cli.output import print_figures, step_bar

    if args.minutes <= 0 or args.readers < 1 or args.streams < 0:
        raise CliError("--minutes must be positive, --readers at least 1 and --streams at least 0")
    if args.trial_every <= 0:
        raise CliError("--trial-every must be positive")
    cfg = SoakConfig(minutes=args.minutes, readers=args.readers, streams=args.streams, trial_every_s=args.trial_every)
    ticks = int(args.minutes * 6) + 1
    with step_bar(not args.json, "bench soak", total=ticks, unit="10s") as step:
        out = run(cfg, args.database_url, step)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")
    return print_figures(out, describe, args.json)


def _bench_dashboard(args: argparse.Namespace) -> int:
    from server.bench.dashboard import describe, run

    if args.trials < 1 or args.list_size < 1 or args.cap <= 0:
        raise CliError("--trials and --list-size must be at least 1, and --cap positive")
    out = run(trials=args.trials, cap_s=args.cap, list_size=args.list_size, progress=not args.json)
    print(json.dumps(out) if args.json else "\n".join(describe(out)))
    return 0


def _bench_labels(args: argparse.Namespace) -> int:
    from server.bench.labels import describe, run

    if args.frames < 1 or args.images < 2 or args.iterations < 1 or args.iterations >= args.images:
        raise CliError("--frames must be at least 1, and --iterations at least 1 and below --images")
    out = run(frames=args.frames, images=args.images, iterations=args.iterations, progress=not args.json)
    print(json.dumps(out) if args.json else "\n".join(describe(out)))
    return 0


def register(sub, bench) -> None:
    sv = sub.add_parser("serve", help="run the web service (API, job runner) under uvicorn")
    sv.add_argument("--host", help="bind address (default 127.0.0.1)")
    sv.add_argument("--port", type=int, help="default 8000")
    add_db_arguments(sv)
    sv.add_argument("--backend", choices=("sim", "robot"), help="default sim; robot: a YuMi + PhoXi is attached")
    sv.add_argument("--robot-config", type=Path, help="the lab config (TOML) of the YuMi and PhoXi (--backend robot)")
    sv.add_argument("--workers", type=int, help="simulated trials in parallel (default 2)")
    sv.add_argument(
        "--ray",
        dest="ray_address",
        metavar="ADDRESS",
        help="run simulated trials as tasks on this Ray cluster (local: start one here); needs sgtm[ray]",
    )
    sv.add_argument(
        "--no-runner", action="store_true", help="serve only: `sgtm worker` processes on the same database run jobs"
    )
    sv.add_argument("--log-level", default="info", choices=("critical", "error", "warning", "info", "debug"))
    sv.set_defaults(func=_serve)

    wk = sub.add_parser("worker", help="run jobs without the web server (many workers share one PostgreSQL)")
    add_db_arguments(wk)
    wk.add_argument("--kinds", type=_kinds, help="what it takes, comma-separated: sim,train,robot (default all)")
    wk.add_argument("--slots", dest="workers", type=int, help="simulated trials in parallel (default 2)")
    wk.add_argument(
        "--ray", dest="ray_address", metavar="ADDRESS", help="run its simulated trials as tasks on this Ray cluster"
    )
    wk.add_argument("--name", help="names the jobs it runs in their worker id (letters, digits, . _ -)")
    wk.add_argument("--robot-config", type=Path, help="the lab config (TOML) of the YuMi and PhoXi it drives")
    wk.add_argument("--log-level", default="info", choices=("critical", "error", "warning", "info", "debug"))
    wk.set_defaults(func=_worker)

    db = sub.add_parser("db", help="database commands").add_subparsers(dest="db_command", required=True)
    up = db.add_parser("upgrade", help="apply the Alembic migrations")
    add_db_arguments(up)
    up.add_argument("--revision", default="head")
    up.set_defaults(func=_db_upgrade)
    pw = db.add_parser("set-password", help="set a user's password (random and printed unless --password)")
    pw.add_argument("username")
    pw.add_argument("--password")
    add_db_arguments(pw)
    pw.set_defaults(func=_set_password)

    ba = bench.add_parser("api", help="GET /api/trials latency under concurrent clients while sim trials run")
    ba.add_argument("--clients", type=int, default=50)
    ba.add_argument("--duration", type=float, default=20.0, help="seconds of load")
    ba.add_argument("--sim-trials", type=int, default=2, help="simulated trials running during the load")
    ba.add_argument("--listed", type=int, default=50, help="trials in the database (the page the clients read)")
    ba.add_argument(
        "--database-url",
        help="a PostgreSQL server to use instead of SQLite (the bench works in a "
        "scratch database beside the one named, and drops it)",
    )
    ba.add_argument(
        "--client",
        choices=("auto", "wrk", "httpx"),
        default="auto",
        help="load generator: wrk when installed (make bench installs it), else Python httpx",
    )
    ba.add_argument("--json", action="store_true")
    ba.set_defaults(func=_bench_api)

    be = bench.add_parser("events", help="delay from a worker's commit to another process's SSE client")
    be.add_argument("--events", type=int, default=200)
    be.add_argument("--rate", type=float, default=10.0, help="events per second")
    be.add_argument(
        "--database-url",
        help="a PostgreSQL server to measure beside SQLite (the bench works in a scratch database and drops it)",
    )
    be.add_argument("--json", action="store_true")
    be.set_defaults(func=_bench_events)

    bc = bench.add_parser("scale", help="the scale model's terms: database ingest rate, events and core time per trial")
    bc.add_argument(
        "--events",
        type=Path,
        default=Path("docs/benchmarks/events-tier1-seed3.jsonl"),
        help="a recorded trial's events.jsonl (sgtm trial --out DIR)",
    )
    bc.add_argument("--log", type=Path, nargs="*", default=[], help="protocol logs for the core time per trial")
    bc.add_argument("--writers", type=int, nargs="+", default=[1, 2, 4, 8], help="concurrent trials writing")
    bc.add_argument(
        "--database-url",
        help="a PostgreSQL server to measure instead of SQLite (the bench works in a scratch database and drops it)",
    )
    bc.add_argument("--json", action="store_true")
    bc.set_defaults(func=_bench_scale)

    bs = bench.add_parser("soak", help="a mix of clients for M minutes: latency, 5xx, memory growth, descriptors")
    bs.add_argument("--minutes", type=float, default=30.0)
    bs.add_argument("--readers", type=int, default=8, help="clients reading lists, trials, metrics and health")
    bs.add_argument("--streams", type=int, default=2, help="clients opening and closing SSE streams")
    bs.add_argument("--trial-every", type=float, default=120.0, help="seconds between two short tier-0 launches")
    bs.add_argument("--database-url", help="a PostgreSQL server to use instead of SQLite (a scratch database)")
    bs.add_argument("--out", type=Path, help="also write the figures (with the memory samples) to this JSON file")
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=_bench_soak)

    bd = bench.add_parser("dashboard", help="trial-page event latency in Chromium, and the trials list at 500 trials")
    bd.add_argument("--trials", type=int, default=2, help="trials watched with and without the 3-D view, each")
    bd.add_argument("--cap", type=float, default=20.0, help="simulated seconds per watched trial")
    bd.add_argument("--list-size", type=int, default=500, help="trials in the list")
    bd.add_argument("--json", action="store_true")
    bd.set_defaults(func=_bench_dashboard)

    bl = bench.add_parser(
        "labels", help="simulated label-set generation rate, and the label page's latency in Chromium"
    )
    bl.add_argument("--frames", type=int, default=6, help="simulated frames to generate and time")
    bl.add_argument("--images", type=int, default=500, help="images in the set the page is timed on")
    bl.add_argument("--iterations", type=int, default=40, help="images labelled, saved and left with 'next'")
    bl.add_argument("--json", action="store_true")
    bl.set_defaults(func=_bench_labels)
