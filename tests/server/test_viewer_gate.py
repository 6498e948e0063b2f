"""The 3D view obeys the driver seat: view keys bind viser connections to control clients."""

from __future__ import annotations

import msgspec
import pytest

from server.viewer_gate import DRAG_MESSAGE_TYPES, ViewerKeys, is_drag_message


@pytest.mark.parametrize("kind", sorted(DRAG_MESSAGE_TYPES))
def test_gizmo_messages_are_recognised(kind: str) -> None:
    assert is_drag_message(msgspec.msgpack.encode({"type": kind, "name": "/bracket_drag"}))


@pytest.mark.parametrize(
    "payload",
    [
        msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": (1, 0, 0, 0)}),
        msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "TransformControls"}),
        msgspec.msgpack.encode(["TransformControlsUpdateMessage"]),  # not a message map
        b"",
        b"\x00" * 16,
    ],
)
def test_other_messages_pass(payload: bytes) -> None:
    assert not is_drag_message(payload)


def test_undecodable_gizmo_lookalike_counts_as_a_drag() -> None:
    raw = msgspec.msgpack.encode({"type": "TransformControlsUpdateMessage"})
    assert is_drag_message(raw[:-3])


def test_keys_bind_one_client_until_revoked() -> None:
    keys = ViewerKeys()
    a, b = keys.issue("alice"), keys.issue("bob")
    assert a != b and len(a) >= 20
    assert keys.client_of(a) == "alice" and keys.drives(a, "alice")
    assert not keys.drives(b, "alice") and not keys.drives(a, None)
    assert not keys.drives("alice", "alice")  # a public client id is not a key
    assert not keys.drives(None, "alice") and not keys.drives("", "alice")
    again = keys.issue("alice")  # a reissued key replaces the old one
    assert keys.client_of(a) is None and keys.drives(again, "alice")
    keys.revoke("alice")
    assert keys.client_of(again) is None and keys.client_of(b) == "bob"
