"""The browser side of a live 3-D view goes through the service: what may pass from a browser to viser.

viser has no authentication, lets any client ask it to open a public share tunnel, and applies whatever GUI
property a client sends to every client. The service relays the websocket behind its login and lets through only
well-formed messages of the kinds a viewer needs, GUI changes only to a control's value.
"""

from __future__ import annotations

import msgspec

BLOCKED_MESSAGES = frozenset({"ShareUrlRequest", "ShareUrlDisconnect"})
MAX_MESSAGE_BYTES = 50 * 2**20  # viser's own websocket limit (scene updates to the browser)
MAX_CLIENT_MESSAGE_BYTES = 2**20  # a browser sends camera moves, clicks and control values: small


def message(raw: bytes) -> dict | None:
    """A viser client message (a msgpack map with a string ``type``), or None if it is not one."""
    if len(raw) > MAX_CLIENT_MESSAGE_BYTES:
        return None
    try:
        msg = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return None
    return msg if isinstance(msg, dict) and isinstance(msg.get("type"), str) else None


def message_type(raw: bytes) -> str | None:
    msg = message(raw)
    return msg["type"] if msg is not None else None


def allowed(raw: bytes) -> bool:
    """Whether a browser's message may reach viser: well formed, small, not a share-tunnel request, and a GUI
    update only of a control's value (not its label, visibility or anything else shown to other viewers)."""
    msg = message(raw)
    if msg is None or msg["type"] in BLOCKED_MESSAGES:
        return False
    if msg["type"] == "GuiUpdateMessage":
        updates = msg.get("updates")
        return isinstance(updates, dict) and set(updates) <= {"value"}
    return True
