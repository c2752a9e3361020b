"""The live 3-D view of running trials: one viser server per trial, bound to loopback on a free port, drawing the
scene updates of ``server.viz.snapshot`` and recording them to a ``.viser`` file for replay.

viser runs its own thread and event loop; updates are applied on a worker thread of each scene, so neither the
service's event loop nor the trial waits on drawing. Browsers never reach these ports directly: the service
relays them behind its login (``server.api.routes.viewer``).
"""

from __future__ import annotations

import ctypes
import logging
import queue
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from server.viz.snapshot import SceneUpdate

log = logging.getLogger("sgtm.viz")


def release_freed_memory() -> None:
    """Hand the heap pages a closed view freed back to the OS (glibc keeps them otherwise). A 30-minute soak of
    the service grew 14.9 % in RSS, about 10 MB per trial's view, while tracemalloc saw no Python object kept."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc: nothing to do
        return
    libc.malloc_trim(0)


GRIP_COLOURS = {"open": (120, 200, 120), "cage": (240, 170, 40), "pinch": (220, 60, 60)}


@dataclass(frozen=True)
class ViewConfig:
    point_size_m: float = 0.003
    cable_thickness_m: float = 0.005
    replay_speedup: float = 1.0  # recorded sleeps are trial-clock seconds times this
    max_queued: int = 64  # updates waiting to be drawn; beyond this new ones are dropped (the view falls behind)
    close_wait_s: float = 30.0  # how long closing waits for queued updates to be drawn
    # Where the viser servers listen: loopback, or a worker's address on a network the deployment keeps private
    # (the service's relay is the only way in for browsers)
    host: str = "127.0.0.1"


class LiveScene:
    """One trial's viser server: scene nodes updated from a queue on a worker thread, recorded as it goes."""

    def __init__(self, trial_id: int, cfg: ViewConfig = ViewConfig()) -> None:
        self.trial_id, self.cfg = trial_id, cfg
        self.server = viser.ViserServer(host=cfg.host, port=0, label=f"SGTM trial {trial_id}", verbose=False)
        self.server.gui.configure_theme(show_share_button=False, show_logo=False, control_width="small")
        self.server.initial_camera.position = (-0.2, 0.0, 0.95)
        self.server.initial_camera.look_at = (0.45, 0.0, 0.0)
        self._recording = self.server.get_scene_serializer()
        self._last_t: float | None = None
        self._show_cable = self.server.gui.add_checkbox(
            "Ground-truth cable", True, hint="the simulator's cable polyline"
        )
        self._show_cable.on_update(lambda _e: self._set_cable_visible(self._show_cable.value))
        self._cable: viser.LineSegmentsHandle | None = None
        self._det_nodes: list[viser.SceneNodeHandle] = []
        self.server.scene.add_grid(
            "/table", width=1.2, height=1.2, cell_size=0.1, section_size=0.5, position=(0.45, 0.0, 0.0)
        )
        self.server.scene.add_frame("/base", axes_length=0.1, axes_radius=0.004)
        self.updates = self.dropped = 0
        self._last: dict[str, object] = {}  # what was last drawn per node group: unchanged ones are not re-sent
        self._queue: queue.Queue[SceneUpdate | None] = queue.Queue(maxsize=cfg.max_queued)
        self._thread = threading.Thread(target=self._drain, daemon=True, name=f"viz-trial-{trial_id}")
        self._thread.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    def clients(self) -> int:
        return len(self.server.get_clients())

    def push(self, update: SceneUpdate) -> None:
        try:
            self._queue.put_nowait(update)
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1:
                log.warning("trial %s: the 3-D view falls behind; dropping updates", self.trial_id)

    def close(self, recording: Path | None) -> Path | None:
        """Draw what is queued, write the recording (if asked) and free the port. Blocking: call off the loop."""
        try:
            self._queue.put(None, timeout=self.cfg.close_wait_s)
            self._thread.join(timeout=self.cfg.close_wait_s)
            if recording is None:
                return None
            recording.parent.mkdir(parents=True, exist_ok=True)
            tmp = recording.with_suffix(".viser.tmp")
            tmp.write_bytes(self._recording.serialize())
            tmp.replace(recording)  # a reader never sees half a file
            return recording
        finally:
            self.server.stop()

    # ------------------------------------------------------------------ drawing (worker thread)
    def _changed(self, key: str, value: object) -> bool:
        old = self._last.get(key)
        if isinstance(value, np.ndarray):
            same = isinstance(old, np.ndarray) and np.array_equal(old, value)
        else:
            same = old == value
        self._last[key] = value
        return not same

    def _drain(self) -> None:
        while (up := self._queue.get()) is not None:
            try:
                self._apply(up)
                self.updates += 1
            except Exception:  # one bad update must not end the view of the trial
                log.exception("trial %s: scene update failed", self.trial_id)

    def _set_cable_visible(self, on: bool) -> None:
        if self._cable is not None:
            self._cable.visible = on

    def _apply(self, up: SceneUpdate) -> None:
        t = float(up.get("t", 0.0))
        if self._last_t is not None and t > self._last_t:
            self._recording.insert_sleep((t - self._last_t) * self.cfg.replay_speedup)
        self._last_t = t
        scene = self.server.scene
        with self.server.atomic():
            if "cloud" in up:
                pts, colours = up["cloud"]
                scene.add_point_cloud(
                    "/camera/cloud",
                    np.asarray(pts),
                    np.asarray(colours),
                    point_size=self.cfg.point_size_m,
                    point_shape="square",
                )
            if "cable" in up and len(up["cable"]) >= 2 and self._changed("cable", np.asarray(up["cable"])):
                cable = np.asarray(up["cable"], dtype=np.float32)
                self._cable = scene.add_line_segments(
                    "/truth/cable",
                    np.stack([cable[:-1], cable[1:]], axis=1),
                    (30, 90, 230),
                    thickness=self.cfg.cable_thickness_m,
                    visible=self._show_cable.value,
                )
            if "detections" in up:
                self._detections(up["detections"])
            if "crop" in up:
                self._crop(up["crop"])
            for arm, g in up.get("grippers", {}).items():
                if not self._changed(f"gripper-{arm}", g):
                    continue
                scene.add_frame(
                    f"/grippers/{arm}",
                    axes_length=0.06,
                    axes_radius=0.004,
                    position=tuple(g["position"]),
                    wxyz=tuple(g["wxyz"]),
                    origin_color=GRIP_COLOURS.get(g["grip"], (200, 200, 200)),
                )
                scene.add_label(
                    f"/grippers/{arm}/mode",
                    f"{arm}: {g['grip']}" + (" (holding)" if g["holding"] else ""),
                    position=(0.0, 0.0, -0.05),
                )
            if "primitive" in up and self._changed("primitive", up["primitive"]):
                scene.add_label(
                    "/status", f"{up['primitive'] or 'perceiving'} — t = {t:.1f} s", position=(0.45, 0.45, 0.05)
                )

    def _detections(self, det: dict) -> None:
        """Replace the previous perception step's nodes (absolute positions: no parent transforms to track)."""
        for h in self._det_nodes:
            h.remove()
        scene = self.server.scene
        nodes: list[viser.SceneNodeHandle] = []
        for i, p in enumerate(det.get("endpoints", [])):
            nodes.append(
                scene.add_icosphere(f"/detections/endpoint{i}", radius=0.012, color=(60, 220, 60), position=tuple(p))
            )
        for i, k in enumerate(det.get("knots", [])):
            c = np.asarray(k["center"], dtype=float)
            nodes.append(
                scene.add_box(
                    f"/detections/knot{i}",
                    color=(240, 80, 40),
                    dimensions=tuple(k["size"]),
                    position=tuple(c),
                    wireframe=True,
                )
            )
            nodes.append(
                scene.add_label(
                    f"/detections/knot{i}_label",
                    f"{k['class']} {k['score']:.2f}",
                    position=tuple(c + np.array([0.0, 0.0, k["size"][2] / 2 + 0.02])),
                )
            )
            for j, q in enumerate(k.get("pull_points", [])):
                nodes.append(
                    scene.add_icosphere(
                        f"/detections/knot{i}_pull{j}", radius=0.008, color=(30, 160, 240), position=tuple(q)
                    )
                )
        for i, line in enumerate(det.get("traces", [])):
            pts = np.asarray(line, dtype=np.float32)
            nodes.append(
                scene.add_line_segments(
                    f"/detections/trace{i}", np.stack([pts[:-1], pts[1:]], axis=1), (220, 60, 220), thickness=0.003
                )
            )
        self._det_nodes = nodes

    def _crop(self, crop: dict) -> None:
        c = np.asarray(crop.get("corners_m", []), dtype=np.float64)
        if c.shape != (8, 3):
            return
        # corners come as x-major (front), then y (across), then z: edges join corners differing in one bit
        edges = [(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit]
        colour = (240, 80, 40) if crop.get("decision") == "knot" else (230, 200, 30)
        self.server.scene.add_line_segments(
            "/stop_condition/crop",
            np.array([[c[a], c[b]] for a, b in edges], dtype=np.float32),
            colour,
            thickness=0.002,
        )


class VizHub:
    """The live scenes of the trials running in this process, by trial id."""

    def __init__(self, cfg: ViewConfig = ViewConfig()) -> None:
        self.cfg = cfg
        self._scenes: dict[int, LiveScene] = {}
        self._closing: set[int] = set()
        self._lock = threading.Lock()

    def open(self, trial_id: int) -> LiveScene:
        """Start the trial's scene (blocking: a server thread starts). A running one is replaced."""
        scene = LiveScene(trial_id, self.cfg)
        with self._lock:
            old, self._scenes[trial_id] = self._scenes.get(trial_id), scene
        if old is not None:
            old.close(None)
        return scene

    def push(self, trial_id: int, update: SceneUpdate) -> None:
        scene = self._scenes.get(trial_id)
        if scene is not None:
            scene.push(update)

    def port(self, trial_id: int) -> int | None:
        scene = self._scenes.get(trial_id)
        return scene.port if scene is not None else None

    def clients(self, trial_id: int) -> int:
        scene = self._scenes.get(trial_id)
        return scene.clients() if scene is not None else 0

    def closing(self, trial_id: int) -> bool:
        """The trial's scene is being closed (its recording written)."""
        return trial_id in self._closing

    def close(self, trial_id: int, recording: Path | None) -> Path | None:
        with self._lock:
            scene = self._scenes.pop(trial_id, None)
            if scene is not None:
                self._closing.add(trial_id)
        if scene is None:
            return None
        try:
            return scene.close(recording)
        finally:
            self._closing.discard(trial_id)
            release_freed_memory()

    def close_all(self) -> None:
        for trial_id in list(self._scenes):
            self.close(trial_id, None)
