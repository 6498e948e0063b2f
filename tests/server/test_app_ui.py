"""The app starts the real 3D view (web.ui) on an internal port and serves it under /viser/."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from unittest import mock

import msgspec
import pytest
import viser
from fastapi.testclient import TestClient

from tests.server.conftest import make_client, receive_json, receive_until
from tests.server.test_proxy import decode_viser


@pytest.fixture(scope="module")
def ui_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    # Even when viser believes it is an editable install (the case where it would run npm),
    # the app serves the packaged build and never starts a client build.
    with (
        mock.patch("viser._client_autobuild._is_editable_install", return_value=True),
        mock.patch("viser._client_autobuild._build_viser_client") as build,
        make_client(tmp_path_factory.mktemp("ui"), ui=True) as c,
    ):
        yield c
    build.assert_not_called()


def test_one_origin_serves_page_api_and_viser(ui_client: TestClient) -> None:
    health = ui_client.get("/api/health").json()
    assert health["ui"] is True and ui_client.app.state.bm.ui.port != 8000
    page = ui_client.get("/")
    index = Path(__file__).parents[2] / "web" / "static" / "index.html"
    if index.exists():
        assert page.status_code == 200 and "/static/app.js" in page.text
        assert ui_client.get("/static/app.js").status_code == 200
    viser_page = ui_client.get("/viser/")
    assert viser_page.status_code == 200 and "<html" in viser_page.text.lower()


def test_viser_websocket_through_app(ui_client: TestClient) -> None:
    protocol = f"viser-v{viser.__version__}"
    with ui_client.websocket_connect("/viser", subprotocols=[protocol]) as ws:
        assert ws.accepted_subprotocol == protocol
        first = decode_viser(ws.receive_bytes())
    assert first["messages"]


def _drag_through_view(client: TestClient, query: str, z: float) -> None:
    """What a browser's gizmo sends: start, one pose update, end (over the proxied socket)."""
    protocol = f"viser-v{viser.__version__}"
    with client.websocket_connect(f"/viser/{query}", subprotocols=[protocol]) as ws:
        ws.receive_bytes()
        pose = {"position": (0.5, 0.0, z), "wxyz": (1.0, 0.0, 0.0, 0.0)}
        for msg in (
            {"type": "TransformControlsDragStartMessage", "name": "/bracket_drag"},
            {"type": "TransformControlsUpdateMessage", "name": "/bracket_drag", **pose},
            {"type": "TransformControlsDragEndMessage", "name": "/bracket_drag"},
        ):
            ws.send_bytes(msgspec.msgpack.encode(msg))
        time.sleep(0.5)


def test_only_the_drivers_own_view_drags(ui_client: TestClient) -> None:
    session = ui_client.app.state.bm.session
    calls: list[tuple[str, object]] = []
    with (
        ui_client.websocket_connect("/ws/control") as driver,
        ui_client.websocket_connect("/ws/control") as watcher,
    ):
        mine, theirs = receive_json(driver), receive_json(watcher)
        assert mine["view_key"] != theirs["view_key"] != mine["client_id"]
        driver.send_text(json.dumps({"type": "claim"}))
        receive_until(driver, lambda m: m["type"] == "driver" and m["you"])
        driver.send_text(json.dumps({"type": "mode", "mode": "kinesthetic"}))
        deadline = time.monotonic() + 5
        while session.latest().mode != "kinesthetic" and time.monotonic() < deadline:
            time.sleep(0.02)
        record = mock.patch.object(
            session, "set_drag_target", side_effect=lambda cid, pose: calls.append((cid, pose))
        )
        with record:
            for query in ("", f"?view_key={mine['client_id']}", f"?view_key={theirs['view_key']}"):
                _drag_through_view(ui_client, query, 1.0)  # no key, spoofed id, watcher's key
            assert calls == []
            _drag_through_view(ui_client, f"?view_key={mine['view_key']}", 1.0)
            assert calls and all(cid == mine["client_id"] for cid, _ in calls)
            assert calls[-1][1] is None and any(p and p[2] == 1.0 for _, p in calls)
            driver.send_text(json.dumps({"type": "release"}))
            receive_until(driver, lambda m: m["type"] == "driver" and m["driver"] is None)
            calls.clear()
            _drag_through_view(ui_client, f"?view_key={mine['view_key']}", 1.0)
            assert calls == []  # the seat is gone: so is the view's right to drag


def test_scene_change_rebuilds_view(ui_client: TestClient) -> None:
    port0 = ui_client.app.state.bm.ui.port
    scene = ui_client.get("/api/scene").json()
    r = ui_client.put("/api/scene", json={**scene, "tolerance_mm": 3.0})
    assert r.status_code == 200 and r.json()["tolerance_mm"] == 3.0
    health = ui_client.get("/api/health").json()
    assert health["ui"] is True
    assert ui_client.app.state.bm.ui is not None and ui_client.app.state.bm.ui_error is None
    assert ui_client.get("/viser/").status_code == 200
    assert isinstance(port0, int)


def test_internal_view_port_refuses_direct_clients(ui_client: TestClient) -> None:
    """viser's own port (found e.g. by a port scan) refuses anyone but the gated /viser/ relay."""
    import httpx
    import websockets.exceptions
    import websockets.sync.client

    health = ui_client.get("/api/health").json()
    assert "ui_port" not in health and health["ui"] is True  # the port is not revealed
    port = ui_client.app.state.bm.ui.port
    protocol = f"viser-v{viser.__version__}"
    session = ui_client.app.state.bm.session
    calls: list[object] = []
    drag = mock.patch.object(session, "set_drag_target", side_effect=lambda *a: calls.append(a))
    with (
        drag,
        pytest.raises(websockets.exceptions.InvalidStatus) as err,
        websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}/", subprotocols=[protocol], open_timeout=5
        ) as ws,
    ):  # what an attacker would do next: drag the bracket
        ws.recv(timeout=5)
        pose = {"position": (0.5, 0.0, 1.0), "wxyz": (1.0, 0.0, 0.0, 0.0)}
        for msg in (
            {"type": "TransformControlsDragStartMessage", "name": "/bracket_drag"},
            {"type": "TransformControlsUpdateMessage", "name": "/bracket_drag", **pose},
        ):
            ws.send(msgspec.msgpack.encode(msg))
        time.sleep(0.5)
    assert err.value.response.status_code == 403
    assert calls == []
    direct = httpx.get(f"http://127.0.0.1:{port}/", timeout=5)
    assert direct.status_code == 403 and "<html" not in direct.text.lower()
    assert ui_client.get("/viser/").status_code == 200  # the relay still gets through
    with ui_client.websocket_connect("/viser/", subprotocols=[protocol]) as ws:
        assert decode_viser(ws.receive_bytes())["messages"]
