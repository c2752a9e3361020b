"""Hardware in the loop: the YuMi and PhoXi protocol fakes backed by the MuJoCo world, so a whole SGTM trial runs
through the real wire protocols (RWS, the RAPID command server, GenICam) against a simulated cable.

Commanded joint targets go through forward kinematics to the simulated grippers (``SimRobot.move``, physics on its
thread), gripper commands to the simulated jaws, and the fake camera's frames are rendered from the same world.
A synchronised two-arm command arrives as one command per task; the two are joined into one simulated motion.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from dataclasses import dataclass

import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from server.core import Arm, Grip, Pose, TrialSpec
from server.robot.faults import RobotFault
from server.robot.loopback import serve
from server.robot.phoxi.backend import BackendTimeout
from server.robot.phoxi.calibration import CameraCalibration
from server.robot.phoxi.fake import FakeHarvester, FrameSource
from server.robot.phoxi.genicam import HarvestersBackend
from server.robot.phoxi.remote import frame_bytes
from server.robot.session import RobotSession
from server.robot.sim_robot import SimCamera, SimRobot
from server.robot.sim_session import build_sim_session
from server.robot.yumi.fake_rws import FakeRwsController, RapidServerEmulator
from server.robot.yumi.kinematics import YumiKinematics
from server.robot.yumi.literals import JointTarget

TASK_ARMS = {"T_ROB_L": Arm.LEFT, "T_ROB_R": Arm.RIGHT}
GRIPS = {0: Grip.OPEN, 1: Grip.CAGE, 2: Grip.PINCH}
ELOG_MOTION_SUPERVISION = 50204
ELOG_OUT_OF_RANGE = 50050  # a target the simulated arm cannot reach (the controller's "outside working range")
SYNC_WAIT_S = 2.0  # how long one task's half of a synchronised move waits for the other's


class HilWorld:
    """The emulated command server's ``MotionDriver``: commands move the simulated robot."""

    def __init__(self, robot: SimRobot, kinematics: YumiKinematics | None = None) -> None:
        self.robot = robot
        self.kinematics = kinematics or YumiKinematics()
        self._waiting: dict[Arm, tuple[list[Pose], asyncio.Future[tuple[int, JointTarget]]]] = {}

    def _pose(self, arm: Arm, t: JointTarget) -> Pose:
        p, r = self.kinematics[arm.value].fk(t.to_urdf())
        return Pose.top_down(p, math.atan2(float(r[1, 0]), float(r[0, 0])))

    async def move(
        self, task: str, targets: list[JointTarget], force_limit_n: float, sync: bool
    ) -> tuple[int, JointTarget]:
        arm = TASK_ARMS[task]
        poses = [self._pose(arm, t) for t in targets]
        if not sync:
            return (await self._run({arm: poses}, force_limit_n, {arm: targets[-1]}))[arm]
        other = Arm.RIGHT if arm is Arm.LEFT else Arm.LEFT
        if other in self._waiting:  # the partner's half is here: move both, hand the partner its result
            their_poses, their_future = self._waiting.pop(other)
            results = await self._run(
                {arm: poses, other: their_poses},
                force_limit_n,
                {arm: targets[-1], other: self._last(other, their_poses)},
            )
            their_future.set_result(results[other])
            return results[arm]
        future: asyncio.Future[tuple[int, JointTarget]] = asyncio.get_running_loop().create_future()
        self._waiting[arm] = (poses, future)
        try:
            return await asyncio.wait_for(asyncio.shield(future), SYNC_WAIT_S)
        except TimeoutError:
            waiting = self._waiting.get(arm)
            if waiting is not None and waiting[1] is future:  # the other half never came: move this arm alone
                del self._waiting[arm]
                return (await self._run({arm: poses}, force_limit_n, {arm: targets[-1]}))[arm]
            return await future  # the other half came and is moving both arms

    def _last(self, arm: Arm, poses: list[Pose]) -> JointTarget:
        kin = self.kinematics[arm.value]
        p = poses[-1]
        return JointTarget.from_urdf(kin.check_target(np.asarray(p.position), yaw=p.yaw))

    async def _run(
        self, paths: dict[Arm, list[Pose]], force_limit_n: float, finals: dict[Arm, JointTarget]
    ) -> dict[Arm, tuple[int, JointTarget]]:
        try:
            res = await self.robot.move(dict(paths), force_limit=force_limit_n or None)
        except RobotFault:
            return {a: (ELOG_OUT_OF_RANGE, finals[a]) for a in paths}
        code = ELOG_MOTION_SUPERVISION if res.stopped_by_force else 0
        out = {}
        for a in paths:
            final = finals[a]
            if res.stopped_by_force:  # where the arm really stopped, not where it was sent
                pose = res.final_poses[a]
                with contextlib.suppress(RobotFault):
                    q = self.kinematics[a.value].check_target(
                        np.asarray(pose.position), yaw=pose.yaw, seed=final.to_urdf()
                    )
                    final = JointTarget.from_urdf(q)
            out[a] = (code, final)
        return out

    async def grip(self, task: str, command: int, width_mm: float, force_n: float) -> None:
        await self.robot.set_grip(TASK_ARMS[task], GRIPS.get(command, Grip.OPEN))


def frame_source(camera: SimCamera, loop: asyncio.AbstractEventLoop, timeout_s: float = 60.0) -> FrameSource:
    """The fake PhoXi's frames, rendered from the simulated world (called on the camera's thread)."""

    def frame() -> tuple[np.ndarray, np.ndarray]:
        obs = asyncio.run_coroutine_threadsafe(camera.capture(), loop).result(timeout_s)
        r, t = obs.T_base_camera[:3, :3], obs.T_base_camera[:3, 3]
        valid = obs.depth > 0
        xyz = ((obs.points.astype(np.float64) - t) @ r) * 1000.0
        xyz[~valid] = 0.0
        # the device's raw texture, so that the driver's gamma correction gives back the rendered gray
        texture = (obs.intensity.astype(np.float32) / 255.0) ** 2.2 * 4000.0
        return texture, xyz.astype(np.float32)

    return frame


def calibration_of(camera: SimCamera) -> CameraCalibration:
    """The simulated camera's pose and intrinsics (of the delivered frame) as a calibration file holds them."""
    cam = camera.renderer.camera
    k = cam.intrinsics
    return CameraCalibration.from_dict(
        {
            "T_base_camera": cam.T_base_camera.tolist(),
            "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
            "image_shape": [k.height, k.width],
            "date": "hil",
        }
    )


def camera_app(harvester: FakeHarvester) -> Starlette:
    """The fake PhoXi served for ``RemoteBackend``: every device call runs off the event loop (its frame source
    renders through the simulated robot's thread)."""
    backend = HarvestersBackend("hil.cti", harvester.serial, lambda: harvester)
    backend.connect()
    backend.configure()

    async def health(request: Request) -> Response:
        return JSONResponse({"ok": True, "device": harvester.serial})

    async def trigger(request: Request) -> Response:
        return JSONResponse({"frame_id": await asyncio.to_thread(backend.trigger)})

    async def frame(request: Request) -> Response:
        try:
            timeout = min(float(request.query_params.get("timeout", "10")), 120.0)
        except ValueError:
            return JSONResponse({"detail": "timeout must be a number of seconds"}, status_code=422)
        try:
            raw = await asyncio.to_thread(backend.fetch, timeout)
        except BackendTimeout:
            return JSONResponse({"detail": "no frame in time"}, status_code=504)
        return Response(frame_bytes(raw), media_type="application/octet-stream")

    return Starlette(
        routes=[
            Route("/health", health, methods=["GET"]),
            Route("/trigger", trigger, methods=["POST"]),
            Route("/frame", frame, methods=["GET"]),
        ]
    )


@dataclass
class HilRig:
    """A running HIL instance: the fake controller's URL, the fake camera, and the simulated session behind them."""

    url: str
    controller: FakeRwsController
    emulator: RapidServerEmulator
    harvester: FakeHarvester
    calibration: CameraCalibration
    sim: RobotSession


@contextlib.asynccontextmanager
async def hil_rig(spec: TrialSpec, host: str = "127.0.0.1", port: int = 0) -> AsyncIterator[HilRig]:
    """Build the spec's start state, put the fakes in front of it and serve the controller on loopback."""
    sim = await asyncio.to_thread(build_sim_session, spec)
    robot, camera = sim.robot, sim.camera
    assert isinstance(robot, SimRobot) and isinstance(camera, SimCamera)
    kin = YumiKinematics()
    controller = FakeRwsController()
    state = await robot.state()
    for arm, mu in ((Arm.LEFT, "ROB_L"), (Arm.RIGHT, "ROB_R")):
        p = state.poses[arm]
        q = kin[arm.value].check_target(np.asarray(p.position), yaw=p.yaw)
        controller.state.joints[mu] = JointTarget.from_urdf(q)
    controller.state.signals.update({"hand_StatusCalibrated_L": "1", "hand_StatusCalibrated_R": "1"})
    emulator = RapidServerEmulator(controller)
    emulator.driver = HilWorld(robot, kin)
    harvester = FakeHarvester(frame_source(camera, asyncio.get_running_loop()))
    try:
        async with serve(controller.app, host, port) as url:
            yield HilRig(url, controller, emulator, harvester, calibration_of(camera), sim)
    finally:
        emulator.cancel_motions()
        await asyncio.to_thread(sim.close)
