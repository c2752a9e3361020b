"""What a viser browser client sends first: the websocket subprotocol of the installed viser and a camera
message (a server sends its scene once a client reports its camera)."""

from __future__ import annotations

import msgspec
import viser
from viser import _messages

SUBPROTOCOL = f"viser-v{viser.__version__}"
CAMERA = msgspec.msgpack.encode(
    _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(0.0, 0.0, 1.0),
        fov=1.0,
        near=0.01,
        far=10.0,
        image_height=480,
        image_width=640,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    ).as_serializable_dict()
)
