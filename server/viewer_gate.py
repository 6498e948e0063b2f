"""Who may move the bracket through the 3D view: only the driver's own viser connection.

Each ``/ws/control`` client gets a secret *view key* in its ``hello``; the page passes it to the
viser iframe as ``?view_key=`` on the viser websocket URL. The ``/viser/`` relay looks the key up
for every gizmo message (``TransformControls*``) a browser sends and forwards it only while the
key's control client holds the driver seat. Client ids are public (every page sees who drives),
so the binding is by key, never by client id.
"""

from __future__ import annotations

import secrets
import threading

import msgspec

VIEW_KEY_PARAM = "view_key"
"""Query parameter of the viser websocket URL carrying the page's view key."""
DRAG_MESSAGE_TYPES = frozenset(
    {
        "TransformControlsUpdateMessage",
        "TransformControlsDragStartMessage",
        "TransformControlsDragEndMessage",
    }
)
"""Client → viser messages (viser's msgpack protocol) that move a transform gizmo."""
_MARKER = b"TransformControls"  # msgpack stores str values as raw UTF-8: a cheap pre-filter


def is_drag_message(payload: bytes) -> bool:
    """True if ``payload`` (one client → viser frame: a msgpack map with a ``type``) may move a
    gizmo; undecodable frames mentioning transform controls count as such (viser drops them)."""
    if _MARKER not in payload:
        return False
    try:
        decoded = msgspec.msgpack.decode(payload)
    except msgspec.DecodeError:
        return True
    return isinstance(decoded, dict) and decoded.get("type") in DRAG_MESSAGE_TYPES


class ViewerKeys:
    """View keys of the connected control clients (issued on connect, revoked on disconnect)."""

    def __init__(self) -> None:
        self._client_of: dict[str, str] = {}
        self._key_of: dict[str, str] = {}
        self._lock = threading.Lock()

    def issue(self, client_id: str) -> str:
        """A fresh secret key bound to ``client_id`` (replacing any earlier one)."""
        key = secrets.token_urlsafe(18)
        with self._lock:
            old = self._key_of.pop(client_id, None)
            if old is not None:
                self._client_of.pop(old, None)
            self._key_of[client_id] = key
            self._client_of[key] = client_id
        return key

    def revoke(self, client_id: str) -> None:
        with self._lock:
            key = self._key_of.pop(client_id, None)
            if key is not None:
                self._client_of.pop(key, None)

    def client_of(self, key: str | None) -> str | None:
        """The control client ``key`` was issued to, None for unknown or revoked keys."""
        if not key:
            return None
        with self._lock:
            return self._client_of.get(key)

    def drives(self, key: str | None, driver: str | None) -> bool:
        """True if ``key`` belongs to ``driver`` (the current seat holder, None: nobody)."""
        client = self.client_of(key)
        return client is not None and client == driver
