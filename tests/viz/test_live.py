"""A trial's live viser scene: loopback only, share button off, a real websocket client, updates drawn off the
caller's thread, and a .viser recording on close."""

import asyncio
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import websockets
from viser import _messages
from websockets.asyncio.client import connect

from server.viz.live import LiveScene, VizHub
from tests.helpers.viser_client import CAMERA, SUBPROTOCOL


def _listening_addresses(port: int) -> set[str]:
    """Local addresses listening on ``port`` (IPv4), from /proc/net/tcp."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            out.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return out


def _update(t: float) -> dict:
    rng = np.random.default_rng(0)
    cable = np.column_stack([np.linspace(0.3, 0.6, 40), np.zeros(40), np.full(40, 0.005)]).astype(np.float32)
    return {
        "t": t,
        "type": "perceived",
        "cloud": (rng.uniform(0, 0.5, (2000, 3)).astype(np.float32), np.full((2000, 3), 120, np.uint8)),
        "cable": cable,
        "detections": {
            "endpoints": [[0.3, 0.0, 0.005]],
            "traces": [cable[:10].tolist()],
            "knots": [
                {
                    "center": [0.45, 0.0, 0.01],
                    "size": [0.05, 0.05, 0.02],
                    "class": "overhand",
                    "score": 0.9,
                    "pull_points": [[0.44, 0.0, 0.01]],
                }
            ],
        },
        "crop": {
            "corners_m": [[0.1 * (i & 4), 0.1 * (i & 2), 0.1 * (i & 1)] for i in range(8)],
            "decision": "straight",
        },
        "grippers": {"left": {"position": [0.4, 0.2, 0.1], "wxyz": [0, 1, 0, 0], "grip": "cage", "holding": True}},
        "primitive": "physical_trace",
    }


async def _wait(pred, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.05)


async def test_a_client_sees_the_scene_and_the_recording_is_kept(tmp_path: Path) -> None:
    scene = await asyncio.to_thread(LiveScene, 7)
    try:
        assert _listening_addresses(scene.port) == {"127.0.0.1"}
        async with connect(f"ws://127.0.0.1:{scene.port}", subprotocols=[SUBPROTOCOL], max_size=2**26) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            await ws.send(CAMERA)
            await _wait(lambda: scene.clients() == 1)
            for k in range(3):
                scene.push(_update(0.5 * k))
            await _wait(lambda: scene.updates == 3)
            received = 0
            with pytest.raises(TimeoutError):
                async with asyncio.timeout(1.0):
                    async for msg in ws:
                        received += len(msg)
            assert received > 2000 * 3 * 2  # the cloud reached the client (float16 points at least)
    finally:
        path = await asyncio.to_thread(scene.close, tmp_path / "scene.viser")
    assert path is not None and path.stat().st_size > 10_000
    assert not (tmp_path / "scene.viser.tmp").exists()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", scene.port), timeout=1).close()


async def test_a_client_of_another_viser_version_is_refused() -> None:
    scene = await asyncio.to_thread(LiveScene, 8)
    try:
        async with connect(f"ws://127.0.0.1:{scene.port}", subprotocols=["viser-v0.0.1"]) as ws:
            with pytest.raises(websockets.ConnectionClosed) as e:
                await ws.recv()
            assert e.value.rcvd is not None and e.value.rcvd.code == 1002
    finally:
        await asyncio.to_thread(scene.close, None)


def test_the_share_button_is_hidden() -> None:
    scene = LiveScene(9)
    try:
        theme = [
            m
            for m in scene.server._websock_server._broadcast_buffer.message_from_id.values()
            if isinstance(m, _messages.ThemeConfigurationMessage)
        ]
        assert theme and theme[-1].show_share_button is False
    finally:
        scene.close(None)


def test_the_hub_keeps_one_scene_per_trial(tmp_path: Path) -> None:
    hub = VizHub()
    hub.open(1)
    first = hub.port(1)
    hub.open(1)  # a second attempt replaces the first, whose server stops
    assert hub.port(1) != first and hub.port(2) is None and hub.clients(2) == 0
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", first), timeout=1).close()
    hub.push(2, _update(0.0))  # no scene: ignored
    assert hub.close(1, tmp_path / "r.viser") == tmp_path / "r.viser"
    assert hub.port(1) is None and not hub.closing(1) and hub.close(1, None) is None


def test_a_failed_recording_still_frees_the_port(tmp_path: Path) -> None:
    scene = LiveScene(10)
    port = scene.port
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError):
        scene.close(tmp_path / "file" / "scene.viser")  # a file where the folder should be
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()


def test_updates_beyond_the_queue_are_dropped_not_blocking() -> None:
    from server.viz.live import ViewConfig

    scene = LiveScene(11, ViewConfig(max_queued=2))
    try:
        scene._queue.put(None)  # stop the drawing thread, so the queue fills
        scene._thread.join(5)
        for k in range(5):
            scene.push(_update(float(k)))
        assert scene.dropped >= 2
    finally:
        with scene._queue.mutex:
            scene._queue.queue.clear()
        scene.close(None)
