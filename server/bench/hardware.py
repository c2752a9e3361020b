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
