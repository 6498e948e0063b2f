"""Pushes (direction, magnitude, limits) and the obstruction through the session and the API.

The session tests never start the sim thread: they step the world through the loop's own
``_advance`` so that every figure is deterministic.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.frames import InvalidCommandError
from server.session import Session
from server.settings import SessionConfig
from sim.disturbance import backwards_xy
from sim.scene import SceneConfig
from tests.server.conftest import wait_for


@pytest.fixture(scope="module")
def session() -> Iterator[Session]:
    s = Session(SessionConfig(scene=SceneConfig(scene="bimanual"), max_push_n=45.0, max_push_s=2.0))
    yield s
    s.stop()


def _frame(s: Session):
    with s.lock:
        return s.publish_locked()


def _push_displacement(s: Session, direction: str, *, force_n: float = 40.0) -> np.ndarray:
    """UR5 TCP displacement (3,) [m] after 0.5 s of a push on its gripper (from a fresh reset)."""
    s.reset(seed=0)
    tcp0 = _frame(s).tcp[0, :3].copy()
    s.push("ur5_gripper", force_n=force_n, duration_s=0.6, direction=direction)
    s.advance(250)  # 0.5 s at 500 Hz; the queued push starts at the first tick
    f = _frame(s)
    assert f.pushing
    return f.tcp[0, :3] - tcp0


def test_backwards_push_moves_the_gripper_centimetres_against_the_approach(session) -> None:
    layout = session.world.scene.layout
    u = backwards_xy(layout, session.world.bracket_pose()[:2])
    np.testing.assert_allclose(u, [0.0, 1.0], atol=0.05)  # bimanual: pegs at -y, start at +y
    d = _push_displacement(session, "backwards")
    assert d[:2] @ u > 0.02  # [m] centimetres backwards under 40 N (K = 1200 / 2000 N/m arms)
    assert abs(d[0]) < 0.005 and abs(d[2]) < 0.005
    weak = _push_displacement(session, "backwards", force_n=5.0)
    assert 0.0 < weak[:2] @ u < 0.006  # the old 5 N default: millimetres


def test_sideways_push_is_perpendicular_and_pushes_end(session) -> None:
    d = _push_displacement(session, "sideways")
    # Backwards turned +90°: −x, along the bracket, so both arms resist (stiffer than along y).
    assert d[0] < -0.01 and abs(d[1]) < 0.3 * abs(d[0])
    session.advance(100)  # the push (0.6 s) is over
    assert not _frame(session).pushing


def test_random_push_direction_is_seeded() -> None:
    def first_force(seed: int) -> np.ndarray:
        s = Session(SessionConfig(scene=SceneConfig(scene="single"), pick_up=False, seed=seed))
        s.push("bracket", force_n=10.0, duration_s=0.5, direction="random")
        s.advance(1)
        return s.world.forces.pushes[-1].force_w

    a, b, c = first_force(3), first_force(3), first_force(4)
    np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(a) == pytest.approx(10.0) and a[2] == 0.0
    assert not np.allclose(a, c)


def test_push_validation_names_the_limits(session) -> None:
    with pytest.raises(InvalidCommandError, match=r"force_n must be in \[0, 45.0\] N, got 46"):
        session.push("ur5_gripper", force_n=46.0)
    with pytest.raises(InvalidCommandError, match=r"duration_s must be in \(0, 2.0\] s, got 3"):
        session.push("ur5_gripper", duration_s=3.0)
    with pytest.raises(InvalidCommandError, match="direction must be one of"):
        session.push("ur5_gripper", direction="up")
    assert not session._pending  # nothing was queued


def test_obstruction_flag_is_in_the_frame(session) -> None:
    session.set_obstruction(True)
    session.advance(1)
    assert _frame(session).obstruction and _frame(session).to_json()["obstruction"] is True
    session.set_obstruction(False)
    session.advance(1)
    assert not _frame(session).obstruction


def test_disturbance_api_reports_limits_and_state(client: TestClient) -> None:
    d = client.get("/api/disturbance").json()
    assert d == {
        "max_push_n": 50.0,
        "max_push_s": 5.0,
        "directions": ["backwards", "sideways", "random"],
        "triggers": ["time", "over_pegs"],
        "obstruction": False,
        "push_armed": False,
    }
    assert client.post("/api/disturbance/obstruction", json={"enabled": True}).status_code == 200
    wait_for(lambda: client.get("/api/disturbance").json()["obstruction"])
    client.post("/api/disturbance/obstruction", json={"enabled": False})
    wait_for(lambda: not client.get("/api/disturbance").json()["obstruction"])


def test_push_api_takes_direction_and_rejects_bad_ones(client: TestClient) -> None:
    body = {"target": "bracket", "force_n": 30.0, "duration_s": 0.2, "direction": "sideways"}
    assert client.post("/api/disturbance/push", json=body).json() == {"ok": True}
    r = client.post("/api/disturbance/push", json={**body, "direction": "up"})
    assert r.status_code == 422 and "direction" in r.json()["detail"][0]["loc"]
    r = client.post("/api/disturbance/push", json={**body, "force_n": 51.0})
    assert r.status_code == 422 and "force_n" in r.json()["detail"][0]["loc"]
