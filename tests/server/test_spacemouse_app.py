"""The hardware SpaceMouse in the running app: seat claiming, twist forwarding, health, CLI."""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.cli import main
from server.settings import ServerSettings, SettingsError
from server.spacemouse import SPACEMOUSE_CLIENT, SpaceMouseUnavailable
from server.spacemouse_bridge import start_spacemouse
from tests.server.conftest import wait_for


class HeldDevice:
    """In-memory HID device (single-report layout) sending its current deflection at 200 Hz."""

    def __init__(self) -> None:
        self.axes = (0, 0, 0, 0, 0, 0)
        self.lock = threading.Lock()

    def hold(self, *axes: int) -> None:
        with self.lock:
            self.axes = (*axes, *(0,) * (6 - len(axes)))  # type: ignore[assignment]

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        time.sleep(0.005)
        with self.lock:
            return list(b"\x01" + struct.pack("<6h", *self.axes))

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def device() -> HeldDevice:
    return HeldDevice()


@pytest.fixture(scope="module")
def sm_client(tmp_path_factory: pytest.TempPathFactory, device: HeldDevice) -> Iterator[TestClient]:
    settings = ServerSettings(data_dir=tmp_path_factory.mktemp("data"), scene="single", ui=False)
    with TestClient(create_app(settings, open_spacemouse=lambda: device)) as c:
        yield c


def test_health_reports_the_device(sm_client: TestClient) -> None:
    health = sm_client.get("/api/health").json()
    assert health["spacemouse"] == {"available": True, "reason": None}


def test_moving_the_device_drives_the_bracket(sm_client: TestClient, device: HeldDevice) -> None:
    session = sm_client.app.state.bm.session
    device.hold(0, 0, 0)
    time.sleep(0.1)
    assert session.latest().driver is None  # idle device: the seat stays free
    start = session.latest().bracket.copy()
    device.hold(0, -350, 0)  # cap pushed away from the operator: bracket +x
    wait_for(lambda: session.latest().driver == SPACEMOUSE_CLIENT, timeout_s=3.0)
    wait_for(lambda: session.latest().mode == "space_mouse", timeout_s=3.0)
    wait_for(lambda: session.latest().twist_cmd[0] > 0.07, timeout_s=3.0)
    np.testing.assert_allclose(session.latest().twist_cmd, [0.08, 0, 0, 0, 0, 0], atol=1e-9)
    time.sleep(0.6)
    moved = session.latest().bracket - start
    device.hold(0, 0, 0)
    assert moved[0] > 0.01, moved  # >= 1 cm along +x
    assert moved[0] > 3 * max(abs(moved[1]), abs(moved[2])), moved
    wait_for(lambda: not np.any(session.latest().twist_cmd), timeout_s=2.0)
    wait_for(lambda: session.latest().driver is None, timeout_s=3.0)  # seat given back


def test_device_never_takes_the_seat_from_a_browser(
    sm_client: TestClient, device: HeldDevice
) -> None:
    session = sm_client.app.state.bm.session
    wait_for(lambda: session.driver is None, timeout_s=3.0)
    assert session.claim_driver("browser")
    try:
        device.hold(0, 0, -350)
        time.sleep(0.3)
        assert session.latest().driver == "browser"
        assert not np.any(session.latest().twist_cmd)
    finally:
        session.release_driver("browser")
    wait_for(lambda: session.latest().driver == SPACEMOUSE_CLIENT, timeout_s=3.0)  # free again
    wait_for(lambda: session.latest().twist_cmd[2] > 0.07, timeout_s=3.0)  # pulled up: +z
    device.hold(0, 0, 0)
    wait_for(lambda: session.latest().driver is None, timeout_s=3.0)


def test_unavailable_or_off_gives_a_reason() -> None:
    def absent() -> Any:
        raise SpaceMouseUnavailable("no 3Dconnexion device found")

    session = cast(Any, object())  # neither path touches the session
    off = start_spacemouse(session, ServerSettings(spacemouse="off"))
    assert off.status() == {"available": False, "reason": "disabled (--spacemouse off)"}
    missing = start_spacemouse(session, ServerSettings(), absent)
    assert missing.status() == {"available": False, "reason": "no 3Dconnexion device found"}
    missing.stop()
    with pytest.raises(SettingsError, match="spacemouse_speed"):
        ServerSettings(spacemouse_speed=0.0)


def test_serve_cli_passes_the_option(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import uvicorn

    import server.app

    seen: list[ServerSettings] = []
    monkeypatch.setattr(server.app, "create_app", lambda s: seen.append(s) or object())
    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: None)
    assert main(["serve", "--data", str(tmp_path), "--spacemouse", "off"]) == 0
    assert main(["serve", "--data", str(tmp_path)]) == 0
    assert [s.spacemouse for s in seen] == ["off", "auto"]
