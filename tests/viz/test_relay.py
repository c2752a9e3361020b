"""What the relay lets through from a browser to viser: real viser messages, never a share-tunnel request."""

import msgspec
from viser import _messages

from server.viz.relay import allowed, message_type


def test_a_share_request_is_dropped_and_a_camera_update_passes() -> None:
    share = msgspec.msgpack.encode({"type": "ShareUrlRequest"})
    stop_share = msgspec.msgpack.encode({"type": "ShareUrlDisconnect"})
    camera = msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": [1, 0, 0, 0], "position": [0, 0, 1]})
    assert message_type(share) == "ShareUrlRequest"
    assert not allowed(share) and not allowed(stop_share)
    assert allowed(camera)


def test_the_blocked_names_are_viser_message_types() -> None:
    """If viser renames them, this fails rather than letting the new name through unnoticed."""
    assert hasattr(_messages, "ShareUrlRequest") and hasattr(_messages, "ShareUrlDisconnect")


def test_garbage_is_dropped() -> None:
    assert not allowed(b"\xff\x00not msgpack")
    assert not allowed(msgspec.msgpack.encode([1, 2, 3]))
    assert not allowed(msgspec.msgpack.encode({"type": 5}))


def test_gui_updates_may_change_a_value_only() -> None:
    value = msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": False}})
    label = msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"label": "pwned"}})
    assert allowed(value) and not allowed(label)


def test_oversized_client_messages_are_dropped_undecoded() -> None:
    assert not allowed(msgspec.msgpack.encode({"type": "ViewerCameraMessage", "pad": "x" * (2**20 + 10)}))
