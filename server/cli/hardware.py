"""``sgtm doctor`` (the lab's hardware checked, one line per check, each with its fix), ``sgtm hil serve`` (the
hardware-in-the-loop simulator), ``sgtm bench hardware`` and ``sgtm bench pointcloud``."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
from pathlib import Path

from server.cli.output import CliError


def _doctor(args: argparse.Namespace) -> int:
    from server.robot.doctor import run_checks
    from server.robot.lab_config import LabConfig, LabConfigError

    try:
        cfg = LabConfig.load(args.robot_config)
    except LabConfigError as e:
        raise CliError(str(e)) from e
    checks = asyncio.run(run_checks(cfg))
    if args.json:
        print(json.dumps({"ok": all(c.ok for c in checks), "checks": [c.to_dict() for c in checks]}))
    else:
        for c in checks:
            print(c.line())
    return 0 if all(c.ok for c in checks) else 1


def _bench_hardware(args: argparse.Namespace) -> int:
    from server.bench.hardware import describe, run
    from server.cli.output import step_bar

    if args.repeats < 1:
        raise CliError("--repeats must be at least 1")
    with step_bar(not args.json, "bench hardware", total=5 * args.repeats, unit="cmd") as step:
        out = run(args.repeats, step)
    lines = describe(out)
    if args.hil_trial:
        from server.bench.hardware import describe_hil, run_hil_trial

        if args.cap <= 0:
            raise CliError("--cap must be positive (seconds)")
        hil = run_hil_trial(cap_s=args.cap)
        out |= hil
        lines += describe_hil(hil)
    print(json.dumps(out) if args.json else "\n".join(lines))
    return 0


FAULTS = "estop | estop@SECONDS | supervision@SECONDS | rws503"


def _bench_pointcloud(args: argparse.Namespace) -> int:
    from server.bench.pointcloud import describe, run
    from server.cli.output import print_figures, step_bar

    if args.repeats < 1 or args.flying < 0:
        raise CliError("--repeats must be at least 1 and --flying at least 0")
    with step_bar(not args.json, "bench pointcloud", total=4) as step:
        out = run(args.repeats, args.seed, args.flying, step)
    return print_figures(out, describe, args.json)


def _parse_fault(text: str | None) -> tuple[str, float | None] | None:
    if text is None:
        return None
    kind, _, at = text.partition("@")
    if kind not in ("estop", "supervision", "rws503") or (kind != "estop" and kind != "supervision" and at):
        raise CliError(f"--fault {text!r}: expected {FAULTS}")
    if kind == "supervision" and not at:
        raise CliError("--fault supervision needs @SECONDS (supervision@5)")
    try:
        return kind, float(at) if at else None
    except ValueError:
        raise CliError(f"--fault {text!r}: SECONDS must be a number") from None


def _write_lab_config(path: Path, rws_url: str, camera_url: str, calibration: dict) -> None:
    cal = path.with_name(path.stem + "-calibration.json")
    cal.write_text(json.dumps(calibration, indent=1))
    host, port = rws_url.removeprefix("http://").split(":")
    path.write_text(
        "# written by sgtm hil serve: the hardware-in-the-loop simulator's YuMi and PhoXi\n"
        f'[yumi]\nhost = "{host}"\nport = {port}\n'
        "ack_timeout_factor = 10.0  # the simulated world runs slower than real time\nack_margin_s = 30.0\n"
        f'[phoxi]\nbackend = "remote"\nurl = "{camera_url}"\n'
        f'[calibration]\nfile = "{cal.name}"\n'
    )


def _hil_serve(args: argparse.Namespace) -> int:
    from server.core import TrialSpec
    from server.robot.hil import camera_app, hil_rig
    from server.robot.loopback import serve

    fault = _parse_fault(args.fault)
    spec = TrialSpec(tier=args.tier, seed=args.seed, perception="classical")

    async def main() -> None:
        async with (
            hil_rig(spec, port=args.rws_port) as rig,
            serve(camera_app(rig.harvester), port=args.camera_port) as cam,
        ):
            if fault is not None:
                kind, at = fault
                if kind == "estop" and at is None:
                    rig.controller.emergency_stop()
                elif kind == "estop":
                    rig.emulator.faults.estop_after_s = at
                elif kind == "supervision":
                    rig.emulator.faults.supervision_after_s = at
                else:
                    rig.controller.fail_with_503(5)
            if args.write_config is not None:
                _write_lab_config(args.write_config, rig.url, cam, rig.calibration.to_dict())
            print(f"sgtm: HIL tier {args.tier} seed {args.seed}: RWS at {rig.url}, camera at {cam}", flush=True)
            if args.write_config is not None:
                print(f"sgtm: lab config written to {args.write_config}", flush=True)
            await asyncio.Event().wait()

    with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C ends the instance
        asyncio.run(main())
    return 0


def register(sub, bench) -> None:
    d = sub.add_parser("doctor", help="check the attached YuMi and PhoXi against a lab config")
    d.add_argument("--robot-config", type=Path, required=True, help="the lab config (TOML)")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=_doctor)

    hil = sub.add_parser("hil", help="the hardware-in-the-loop simulator").add_subparsers(
        dest="hil_command", required=True
    )
    hs = hil.add_parser("serve", help="a fake YuMi controller and PhoXi on loopback, backed by a simulated start state")
    hs.add_argument("--tier", type=int, choices=(0, 1, 2), default=0)
    hs.add_argument("--seed", type=int, default=0)
    hs.add_argument("--rws-port", type=int, default=0, help="default: a free port")
    hs.add_argument("--camera-port", type=int, default=0, help="default: a free port")
    hs.add_argument("--fault", help=FAULTS)
    hs.add_argument("--write-config", type=Path, help="write the lab config (TOML) that points at this instance")
    hs.set_defaults(func=_hil_serve)

    bh = bench.add_parser("hardware", help="the YuMi and PhoXi drivers' overhead per command, over the fakes")
    bh.add_argument("--repeats", type=int, default=20)
    bh.add_argument("--hil-trial", action="store_true", help="also one tier-0 trial through the HIL simulator")
    bh.add_argument("--cap", type=float, default=120.0, help="the HIL trial's time cap (s)")
    bh.add_argument("--json", action="store_true")
    bh.set_defaults(func=_bench_hardware)

    bp = bench.add_parser("pointcloud", help="NumPy against open3d: table plane, outliers, voxels, the stop crop")
    bp.add_argument("--repeats", type=int, default=5)
    bp.add_argument("--seed", type=int, default=0)
    bp.add_argument("--flying", type=int, default=2000, help="flying pixels added for the outlier test")
    bp.add_argument("--json", action="store_true")
    bp.set_defaults(func=_bench_pointcloud)
