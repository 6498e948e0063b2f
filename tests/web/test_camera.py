"""Camera presets and screen axes (web.camera) and their REST face without a 3D view."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import viser.transforms as vtf
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import ServerSettings
from web.camera import (
    CAMERA_PRESETS,
    CameraPresetError,
    preset_offset,
    screen_right_of_offset,
    screen_right_of_wxyz,
)
from web.scene_view import ViewConfig

START = ViewConfig().camera_offset


@pytest.mark.parametrize(
    ("preset", "right"), [("top", (1, 0)), ("front", (1, 0)), ("side", (0, 1))]
)
def test_screen_right_of_the_presets(preset: str, right: tuple[float, float]) -> None:
    assert screen_right_of_offset(preset_offset(preset, START)) == pytest.approx(right, abs=1e-3)


def test_screen_right_of_a_viser_camera_is_its_x_axis() -> None:
    # OpenCV camera axes (x right, y down, z forward), looking along world −y from +y: right = −x
    R_wc = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
    wxyz = vtf.SO3.from_matrix(R_wc).wxyz
    assert screen_right_of_wxyz(wxyz) == pytest.approx((-1.0, 0.0), abs=1e-9)
    down_x = vtf.SO3.from_matrix(np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])).wxyz  # x ↑
    assert screen_right_of_wxyz(down_x) is None


def test_unknown_preset_is_a_named_error() -> None:
    with pytest.raises(CameraPresetError, match=r"one of \['start', 'top'.*got 'iso'"):
        preset_offset("iso", START)


def test_camera_route_without_a_3d_view(tmp_path: Path) -> None:
    settings = ServerSettings(scene="single", data_dir=tmp_path, ui=False, spacemouse="off")
    with TestClient(create_app(settings)) as c:
        r = c.get("/api/view/camera").json()
        assert r["preset"] == "start" and r["presets"] == list(CAMERA_PRESETS) and not r["live"]
        assert r["screen_right"] == pytest.approx(list(screen_right_of_offset(START)), abs=1e-6)
        r = c.put("/api/view/camera", json={"preset": "side"}).json()
        assert r["preset"] == "side" and r["screen_right"] == pytest.approx([0, 1], abs=1e-3)
        assert c.get("/api/view/camera").json()["preset"] == "side"
        bad = c.put("/api/view/camera", json={"preset": "iso"})
        assert bad.status_code == 422 and "preset" in bad.text


def test_routes_keep_their_state_in_the_typed_app_state(tmp_path: Path) -> None:
    """The camera preset and the demo-quality cache live in ``AppState``: no route adds a
    string-keyed ``app.state`` attribute beside the app state and the study wiring."""
    from server.state import STATE_ATTR
    from server.study.wiring import WIRING_ATTR

    settings = ServerSettings(scene="single", data_dir=tmp_path, ui=False, spacemouse="off")
    app = create_app(settings)
    with TestClient(app) as c:
        assert c.put("/api/view/camera", json={"preset": "top"}).status_code == 200
        assert c.get("/api/dataset").status_code == 200
        assert app.state.bm.camera_preset == "top"
        assert set(app.state._state) <= {STATE_ATTR, WIRING_ATTR}, set(app.state._state)
