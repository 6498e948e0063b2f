"""The app starts the real 3D view (web.ui) on an internal port and serves it under /viser/."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from unittest import mock

import pytest
import viser
from fastapi.testclient import TestClient

from tests.server.conftest import make_client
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
    assert health["ui_port"] is not None and health["ui_port"] != 8000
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


def test_scene_change_rebuilds_view(ui_client: TestClient) -> None:
    port0 = ui_client.get("/api/health").json()["ui_port"]
    scene = ui_client.get("/api/scene").json()
    r = ui_client.put("/api/scene", json={**scene, "tolerance_mm": 3.0})
    assert r.status_code == 200 and r.json()["tolerance_mm"] == 3.0
    health = ui_client.get("/api/health").json()
    assert health["ui_port"] is not None
    assert ui_client.app.state.bm.ui is not None and ui_client.app.state.bm.ui_error is None
    assert ui_client.get("/viser/").status_code == 200
    assert isinstance(port0, int)
