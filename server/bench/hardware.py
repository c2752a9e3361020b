"""The drivers' own cost per command, over the protocol fakes on loopback (motions run instantly there): what a
move, a gripper command and a capture add on top of the robot's and the camera's physical time."""

from __future__ import annotations

import asyncio
import statistics
import time
from collections.abc import Awaitable, Callable
from typing import Any

from server.core import Arm, Grip, Pose

Progress = Callable[[str], None]
FRAME = (1032, 772)  # the PhoXi M's half-resolution mode


async def _median_ms(fn: Callable[[], Awaitable[Any]], repeats: int, progress: Progress | None, what: str) -> float:
    await fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        await fn()
        ts.append((time.perf_counter() - t0) * 1e3)
        if progress is not None:
            progress(what)
    return round(statistics.median(ts), 1)


async def _run(repeats: int, progress: Progress | None) -> dict[str, Any]:
    from server.robot.loopback import serve
    from server.robot.phoxi.calibration import CameraCalibration
    from server.robot.phoxi.camera import PhoXiCamera
    from server.robot.phoxi.fake import FakeHarvester, plane_scene
    from server.robot.phoxi.genicam import HarvestersBackend
    from server.robot.yumi.driver import YumiConfig, YumiRobot
    from server.robot.yumi.fake_rws import FakeRwsController, RapidServerEmulator
    from server.robot.yumi.kinematics import L_NICE_STATE, R_NICE_STATE
    from server.robot.yumi.literals import JointTarget
    from server.robot.yumi.rws import RwsConfig

    controller = FakeRwsController()
    controller.state.joints = {
        "ROB_L": JointTarget.from_urdf(L_NICE_STATE),
        "ROB_R": JointTarget.from_urdf(R_NICE_STATE),
    }
    RapidServerEmulator(controller, time_scale=0.0)
    w, h = FRAME
    cal = CameraCalibration.from_dict(
        {
            "T_base_camera": [[0, -1, 0, 0.45], [-1, 0, 0, 0], [0, 0, -1, 1.25], [0, 0, 0, 1]],
            "intrinsics": {"fx": 1105.0, "fy": 1105.0, "cx": w / 2, "cy": h / 2},
            "image_shape": [h, w],
            "date": "bench",
        }
    )
    harvester = FakeHarvester(plane_scene(w, h, 1200.0, 1105.0))
    camera = PhoXiCamera(HarvestersBackend("fake.cti", "PHOXI-FAKE-1", lambda: harvester), cal)
    async with serve(controller.app) as url, YumiRobot(YumiConfig(rws=RwsConfig(base_url=url))) as robot:
        await camera.connect()
        poses = [Pose.top_down((0.40, 0.20, 0.15)), Pose.top_down((0.42, 0.20, 0.15))]
        k = 0

        async def move() -> None:
            nonlocal k
            k += 1
            await robot.move({Arm.LEFT: poses[k % 2]})

        async def two_arms() -> None:
            nonlocal k
            k += 1
            y = poses[k % 2].position
            await robot.move({Arm.LEFT: poses[k % 2], Arm.RIGHT: Pose.top_down((y[0], -y[1], y[2]))})

        grips = [Grip.PINCH, Grip.OPEN]

        async def grip() -> None:
            nonlocal k
            k += 1
            await robot.set_grip(Arm.RIGHT, grips[k % 2])

        out = {
            "move_ms": await _median_ms(move, repeats, progress, "move"),
            "sync_move_ms": await _median_ms(two_arms, repeats, progress, "two-arm move"),
            "gripper_ms": await _median_ms(grip, repeats, progress, "gripper"),
            "state_ms": await _median_ms(robot.state, repeats, progress, "state"),
            "capture_ms": await _median_ms(camera.capture, repeats, progress, "capture"),
            "frame": f"{w} x {h}",
            "repeats": repeats,
        }
        await camera.close()
    return out


async def _hil_trial(tier: int, seed: int, cap_s: float) -> dict[str, Any]:
    from server.core import TrialSpec
    from server.jobs.composition import run_on_session
    from server.robot.hil import hil_rig
    from server.robot.phoxi.camera import PhoXiCamera
    from server.robot.phoxi.genicam import HarvestersBackend
    from server.robot.session import RobotSession
    from server.robot.yumi.driver import YumiConfig, YumiRobot
    from server.robot.yumi.mailbox import MailboxConfig
    from server.robot.yumi.rws import RwsConfig

    spec = TrialSpec(tier=tier, seed=seed, perception="classical", time_cap_s=cap_s)
    async with hil_rig(spec) as rig:
        cfg = YumiConfig(rws=RwsConfig(base_url=rig.url), mailbox=MailboxConfig(ack_factor=10.0, ack_margin_s=30.0))
        robot = YumiRobot(cfg)
        camera = PhoXiCamera(HarvestersBackend("hil.cti", rig.harvester.serial, lambda: rig.harvester), rig.calibration)
        await robot.connect()
        await camera.connect()
        session = RobotSession(robot, camera, truth=rig.sim.truth)
        t0 = time.perf_counter()
        try:
            result = (await run_on_session(spec, session)).result
        finally:
            wall = time.perf_counter() - t0
            await session.aclose()
        world = rig.sim.wall_profile()
        requests = len(rig.controller.requests)
        commands = len(rig.emulator.commands)
        captures = rig.harvester.acquirer.triggers
    books = result.wall_profile
    inside = world.get("physics_s", 0.0) + world.get("render_s", 0.0) + world.get("motion_checks_s", 0.0)
    overhead = max(0.0, wall - inside - books.get("perception_s", 0.0) - books.get("planning_s", 0.0))
    return {
        "hil_tier": tier,
        "hil_seed": seed,
        "hil_wall_s": round(wall, 1),
        "hil_actions": result.actions,
        "hil_reason": result.reason,
        "hil_world_s": round(inside, 1),
        "hil_driver_overhead_s": round(overhead, 1),
        "hil_driver_share": round(overhead / wall, 3) if wall else 0.0,
        "hil_rws_requests": requests,
        "hil_commands": commands,
        "hil_captures": captures,
    }


def run_hil_trial(tier: int = 0, seed: int = 0, cap_s: float = 120.0) -> dict[str, Any]:
    """One SGTM trial through the drivers against the HIL simulator: where its wall time went."""
    return asyncio.run(_hil_trial(tier, seed, cap_s))


def describe_hil(r: dict[str, Any]) -> list[str]:
    return [
        f"HIL trial (tier {r['hil_tier']} seed {r['hil_seed']}, classical, through RWS, RAPID and GenICam): "
        f"{r['hil_wall_s']} s of wall time, {r['hil_actions']} actions, ended by {r['hil_reason']}",
        f"  in the simulated world (physics, rendering, motion checks)  {r['hil_world_s']} s",
        f"  the drivers and the protocols (the rest, less perception and planning)  {r['hil_driver_overhead_s']} s "
        f"({r['hil_driver_share']:.1%})",
        f"  {r['hil_rws_requests']} RWS requests, {r['hil_commands']} RAPID commands, {r['hil_captures']} captures",
    ]


def run(repeats: int = 20, progress: Progress | None = None) -> dict[str, Any]:
    """Median driver overhead per command (ms) over the fakes."""
    return asyncio.run(_run(repeats, progress))


def describe(r: dict[str, Any]) -> list[str]:
    return [
        f"driver overhead per command over the loopback fakes (median of {r['repeats']}; motions take no time there):",
        f"  one-arm move (gate + IK + RWS writes + acknowledgement)  {r['move_ms']} ms",
        f"  two-arm synchronised move                                 {r['sync_move_ms']} ms",
        f"  gripper command                                           {r['gripper_ms']} ms",
        f"  robot state (both joint targets + FK)                     {r['state_ms']} ms",
        f"  capture, {r['frame']} (trigger, fetch, convert)          {r['capture_ms']} ms",
    ]
