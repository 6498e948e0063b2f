"""``/api/replay``: load a recorded demo into the 3D view, seek, play, speed, back to live."""

from __future__ import annotations

from collections.abc import Iterator
from unittest import mock

import mujoco
import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.server.conftest import make_client, wait_for
from tests.server.test_models import _record_demo


@pytest.fixture(scope="module")
def ui_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with (
        mock.patch("viser._client_autobuild.ensure_client_is_built"),
        make_client(tmp_path_factory.mktemp("replay"), ui=True) as c,
    ):
        yield c


def _bracket_at(client: TestClient, demo_id: int, t: float) -> np.ndarray:
    """Bracket position of the demo sample the replay shows at ``t`` [s]."""
    session = client.app.state.bm.session
    times, qpos = session.load_demo_states(demo_id)
    i = int(np.clip(np.searchsorted(times, times[0] + t), 0, len(times) - 1))
    data = mujoco.MjData(session.model)
    data.qpos[:] = qpos[i]
    mujoco.mj_kinematics(session.model, data)
    bid = mujoco.mj_name2id(session.model, mujoco.mjtObj.mjOBJ_BODY, "bracket")
    return data.xpos[bid].copy()


def test_replay_round_trip(ui_client: TestClient) -> None:
    c = ui_client
    assert c.get("/api/replay").json()["active"] is False
    r = c.post("/api/replay/control", json={"action": "play"})
    assert r.status_code == 409 and "no demo loaded" in r.json()["detail"]
    assert c.post("/api/replay", json={"demo_id": 999}).status_code == 404

    demo_id = _record_demo(c, [0.0, 0.0, 0.05, 0, 0, 0], 1.2)  # the bracket rises
    demo = c.get(f"/api/demos/{demo_id}").json()
    st = c.post("/api/replay", json={"demo_id": demo_id}).json()
    assert st["active"] and st["demo_id"] == demo_id and not st["playing"]
    assert st["t"] == 0.0 and st["duration"] == pytest.approx(demo["duration_s"], abs=0.05)

    ui = c.app.state.bm.ui
    bid = mujoco.mj_name2id(c.app.state.bm.session.model, mujoco.mjtObj.mjOBJ_BODY, "bracket")
    # the 3D view shows the sample at the seek time (times inside the demo, which spans less
    # than the 1.2 s of wall time it was recorded over when the machine is busy)
    for t in (round(0.75 * st["duration"], 3), 0.1):
        st = c.post("/api/replay/control", json={"action": "seek", "t": t}).json()
        assert st["t"] == pytest.approx(t) and c.get("/api/replay").json()["t"] == pytest.approx(t)
        np.testing.assert_allclose(
            ui.view.body_positions()[bid], _bracket_at(c, demo_id, t), atol=1e-5
        )
    z_early = ui.view.body_positions()[bid][2]
    st = c.post("/api/replay/control", json={"action": "seek", "t": 1e5}).json()
    assert st["t"] == pytest.approx(st["duration"])  # clipped to the demo
    assert ui.view.body_positions()[bid][2] > z_early + 0.01

    bad = [{"action": "seek"}, {"action": "play", "speed": 3}, {"action": "rewind"}]
    for body in bad:
        assert c.post("/api/replay/control", json=body).status_code == 422, body

    c.post("/api/replay/control", json={"action": "seek", "t": 0.0})
    st = c.post("/api/replay/control", json={"action": "play", "speed": 4}).json()
    assert st["playing"] and st["speed"] == 4.0
    wait_for(lambda: not c.get("/api/replay").json()["playing"], timeout_s=5.0)
    assert c.get("/api/replay").json()["t"] == pytest.approx(st["duration"])

    drawn = ui.frames_drawn
    st = c.post("/api/replay/control", json={"action": "live"}).json()
    assert st["active"] is False and st["demo_id"] is None
    wait_for(lambda: ui.frames_drawn > drawn + 3)  # live frames are drawn again


def test_replay_needs_the_3d_view(tmp_path) -> None:
    with make_client(tmp_path) as c:  # ui=False
        r = c.get("/api/replay")
        assert r.status_code == 409 and "3D view is not running" in r.json()["detail"]
        assert c.post("/api/replay", json={"demo_id": 1}).status_code == 409
