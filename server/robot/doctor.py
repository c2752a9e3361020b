"""``sgtm doctor``: is the lab's hardware ready for a trial? One check per line, each with what to fix."""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass
from typing import Any

import httpx
import numpy as np

from server.core import Arm, Observation
from server.pointcloud import fit_plane
from server.robot.faults import RobotFault
from server.robot.lab_config import LabConfig
from server.robot.phoxi.calibration import CalibrationError, CameraCalibration
from server.robot.yumi.gate import ReachGate
from server.robot.yumi.kinematics import YumiKinematics
from server.robot.yumi.mailbox import RapidMailbox
from server.robot.yumi.rws import RwsAuthError, RwsClient

GRIPPER_CALIBRATED = {Arm.LEFT: "hand_StatusCalibrated_L", Arm.RIGHT: "hand_StatusCalibrated_R"}
BOX_GRID = 5  # points per side of the workspace box checked against the arms' reach
BOX_REACHABLE = 0.75  # a box mostly out of reach is misconfigured (units, frame); its corners may lie beyond
# The table must be the plane z = 0 of the base frame: grasp heights and the stop condition's crop assume it. A
# calibration off by more than these moves a pinch by a jaw's depth or tilts the table across the workspace.
TABLE_HEIGHT_MM = 10.0
TABLE_TILT_DEG = 2.0
TABLE_MIN_INLIERS = 0.3  # of the valid points: less and the dominant plane is not the table


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""

    def line(self) -> str:
        mark = "ok  " if self.ok else "FAIL"
        return f"{mark} {self.name}: {self.detail}" + ("" if self.ok or not self.fix else f" -> {self.fix}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


async def _guard(name: str, fix: str, fn: Callable[[], Awaitable[Check]]) -> Check:
    try:
        return await fn()
    except RobotFault as e:
        return Check(name, False, str(e), fix)


async def run_checks(cfg: LabConfig, harvester_factory: Callable[[], Any] | None = None) -> list[Check]:
    """Every check, in order; later robot checks are skipped once the controller cannot be reached or logged into."""
    out: list[Check] = []
    base = cfg.yumi.rws.base_url
    try:
        async with httpx.AsyncClient(timeout=cfg.yumi.rws.connect_timeout_s + 1) as http:
            r = await http.get(f"{base}/rw/system")
        out.append(Check("controller", True, f"{base} answers (HTTP {r.status_code})"))
    except httpx.HTTPError as e:
        out.append(
            Check(
                "controller",
                False,
                f"{base} does not answer ({type(e).__name__})",
                "check [yumi] host and port, the cable and the controller's WAN port",
            )
        )
    if out[-1].ok:
        out += await _robot_checks(cfg)
    out += await _camera_checks(cfg, harvester_factory)
    out.append(_box_check(cfg))
    return out


async def _robot_checks(cfg: LabConfig) -> list[Check]:
    out: list[Check] = []
    async with RwsClient(cfg.yumi.rws) as rws:
        try:
            system = await rws.system()
        except RwsAuthError:
            return [Check("auth", False, "the controller refused the credentials", "check [yumi] user and password")]
        except RobotFault as e:
            return [Check("auth", False, str(e), "check the controller's RWS settings")]
        out.append(Check("auth", True, f"logged in as {cfg.yumi.rws.user!r}"))
        version = system["rwversion"]
        out.append(
            Check(
                "robotware",
                version.startswith("6."),
                f"RobotWare {version} ({system['name']})",
                "RobotWare 6 (RWS 1.0) is what this driver speaks",
            )
        )

        async def panel() -> Check:
            opmode, state = await rws.opmode(), await rws.ctrlstate()
            ok = opmode == "AUTO" and state == "motoron"
            return Check(
                "opmode and motors",
                ok,
                f"{opmode}, {state}",
                "turn the key to AUTO, reset any stop and switch the motors on at the FlexPendant",
            )

        out.append(await _guard("opmode and motors", "check the controller", panel))
        mailbox = RapidMailbox(rws, cfg.yumi.mailbox)

        async def rapid() -> Check:
            execution = await rws.execution()
            versions = {t: await mailbox.installed_version(t) for t in cfg.yumi.mailbox.tasks.values()}
            ok = execution == "running" and all(v == mailbox.version for v in versions.values())
            shown = ", ".join(f"{t} v{v}" if v is not None else f"{t} none" for t, v in versions.items())
            return Check(
                "RAPID and command server",
                ok,
                f"RAPID {execution}; {shown} (shipped v{mailbox.version})",
                "start the service with --backend robot once: it installs the command server",
            )

        out.append(await _guard("RAPID and command server", "check the RAPID tasks T_ROB_L and T_ROB_R", rapid))

        async def grippers() -> Check:
            states = {a: await rws.signal(s) for a, s in GRIPPER_CALIBRATED.items()}
            ok = all(v == "1" for v in states.values())
            return Check(
                "gripper calibration",
                ok,
                ", ".join(f"{a.value} {'calibrated' if v == '1' else 'not calibrated'}" for a, v in states.items()),
                "run g_Calibrate on both SmartGrippers",
            )

        out.append(await _guard("gripper calibration", "check the SmartGripper IO signals", grippers))
    return out


async def _camera_checks(cfg: LabConfig, harvester_factory: Callable[[], Any] | None) -> list[Check]:
    try:
        cal = CameraCalibration.load(cfg.calibration_file)
    except CalibrationError as e:
        return [
            Check(
                "calibration file",
                False,
                str(e),
                "run the camera-to-robot calibration and point [calibration] file at it",
            )
        ]
    k = cal.delivered_intrinsics()
    out = [
        Check("calibration file", True, f"{cfg.calibration_file.name}, {k.width} x {k.height}, calibrated {cal.date}")
    ]
    cam = cfg.camera(harvester_factory)
    try:
        await cam.connect()
        obs = await cam.capture()
        valid = float((obs.depth > 0).mean())
        out.append(
            Check(
                "camera frame",
                True,
                f"frame {obs.frame_id}: {obs.depth.shape[1]} x {obs.depth.shape[0]}, {valid:.0%} valid depth",
            )
        )
        out.append(_table_check(obs, cfg))
    except RobotFault as e:
        out.append(
            Check(
                "camera frame",
                False,
                str(e),
                "check [phoxi] gentl_producer and device_id, and that the PhoXi is powered and on the network",
            )
        )
    finally:
        with contextlib.suppress(Exception):  # a camera that never connected has nothing to close
            await cam.close()
    return out


def _table_check(obs: Observation, cfg: LabConfig) -> Check:
    """The table plane seen through the calibration (RANSAC on the frame) against z = 0 of the base frame."""
    fix = "redo the camera-to-robot calibration: the table should be the plane z = 0 of the robot base frame"
    try:
        plane = fit_plane(obs.points)
    except ValueError as e:
        return Check("table plane", False, str(e), fix)
    box = cfg.yumi.safety.boxes[Arm.LEFT]
    cx, cy = (box.x_m[0] + box.x_m[1]) / 2, 0.0
    height_mm = plane.height_at(cx, cy) * 1e3
    ok = (
        plane.inlier_fraction >= TABLE_MIN_INLIERS
        and abs(height_mm) <= TABLE_HEIGHT_MM
        and plane.tilt_deg <= TABLE_TILT_DEG
    )
    detail = (
        f"{height_mm:+.1f} mm at ({cx:.2f}, {cy:.2f}) m, tilted {plane.tilt_deg:.2f} deg, "
        f"{plane.inlier_fraction:.0%} of the points on it (limits {TABLE_HEIGHT_MM:g} mm, {TABLE_TILT_DEG:g} deg)"
    )
    return Check("table plane", ok, detail, "" if ok else fix)


def _box_check(cfg: LabConfig) -> Check:
    """Most of a grid over the box (5 cm above its floor) must be within some arm's reach. A rectangle cannot follow
    the reach's rounded edge, and the gate refuses its unreachable corners anyway."""
    gate = ReachGate(YumiKinematics(cfg.yumi.kinematics))
    box = cfg.yumi.safety.boxes[Arm.LEFT]
    z = box.z_m[0] + 0.05
    missing = []
    for x in np.linspace(*box.x_m, BOX_GRID):
        for y in np.linspace(*box.y_m, BOX_GRID):
            reached = False
            for arm in Arm:
                try:
                    gate.check(arm, np.array([x, y, z, 0.0]))
                    reached = True
                    break
                except RobotFault:
                    continue
            if not reached:
                missing.append((round(float(x), 3), round(float(y), 3)))
    n = BOX_GRID * BOX_GRID
    share = 1 - len(missing) / n
    detail = f"{n - len(missing)} of {n} grid points at z = {z:.2f} m within an arm's reach"
    if missing:
        detail += f" (out of reach: {missing[:3]}{' ...' if len(missing) > 3 else ''})"
    return Check(
        "workspace box",
        share >= BOX_REACHABLE,
        detail,
        "shrink [safety] workspace_x_m / workspace_y_m to the arms' reach",
    )
