"""The viser 3D view against a small real-MuJoCo session (no browser)."""

from __future__ import annotations

import time
import urllib.request
import warnings
from collections.abc import Iterator
from unittest import mock

import mujoco
import numpy as np
import pytest

from tests.web.fake_session import FakeSession
from web.replay import ReplayError
from web.ui import DragBridge, UiHandle, ViewConfig, ViserClientMissingError, start_ui


@pytest.fixture
def session() -> FakeSession:
    return FakeSession()


@pytest.fixture
def ui(session: FakeSession) -> Iterator[UiHandle]:
    with mock.patch("viser._client_autobuild.ensure_client_is_built"):
        handle = start_ui(session, config=ViewConfig(max_rate_hz=30.0))
    try:
        yield handle
    finally:
        handle.stop()


def _wait(pred, timeout: float = 3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_serves_viser_client_on_loopback(ui: UiHandle) -> None:
    assert ui.port > 0
    assert ui.server.get_host() == "127.0.0.1"
    with urllib.request.urlopen(f"http://127.0.0.1:{ui.port}/", timeout=5) as resp:
        body = resp.read(4096).decode("utf-8", "replace")
    assert "<html" in body.lower()


def test_frames_pose_the_bracket(ui: UiHandle, session: FakeSession) -> None:
    session.publish(bracket_xyz=(0.1, 0.2, 1.1))
    bid = session.bracket_id
    assert _wait(lambda: np.allclose(ui.view.body_positions().get(bid), [0.1, 0.2, 1.1]))
    # Static geometry is not in the moving groups; the arm links are.
    link2 = mujoco.mj_name2id(session.model, mujoco.mjtObj.mjOBJ_BODY, "link2")
    np.testing.assert_allclose(ui.view.body_positions()[link2], session.data.xpos[link2])
    # Mocap bodies (the obstruction block) are posed from their body transforms too.
    marker = mujoco.mj_name2id(session.model, mujoco.mjtObj.mjOBJ_BODY, "marker")
    np.testing.assert_allclose(ui.view.body_positions()[marker], [0.2, 0.3, 0.8], atol=1e-6)


def test_render_rate_is_capped_and_subscribe_never_blocks(
    ui: UiHandle, session: FakeSession
) -> None:
    drawn0 = ui.frames_drawn
    t0 = time.monotonic()
    worst = 0.0
    while time.monotonic() - t0 < 1.0:
        s = time.perf_counter()
        session.publish(bracket_xyz=(0.0, 0.0, 1.0 + 0.1 * (time.monotonic() - t0)))
        worst = max(worst, time.perf_counter() - s)
        time.sleep(0.002)
    drawn = ui.frames_drawn - drawn0
    assert 10 <= drawn <= 30 * 1.2 + 2
    # publish includes our kinematics; the view's callback itself only parks the frame
    assert worst < 0.05


def test_wrench_arrow_points_along_force(ui: UiHandle, session: FakeSession) -> None:
    session.publish()
    assert _wait(lambda: ui.view._arrows is not None)
    pts = np.asarray(ui.view._arrows.points)
    np.testing.assert_allclose(pts[0, 0], [0.6, 0.0, 0.2], atol=1e-6)
    np.testing.assert_allclose(pts[0, 1] - pts[0, 0], [0.0, 0.0, 0.1], atol=1e-6)  # 10 N


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf], ids=["zero", "nan", "inf"])
def test_degenerate_wrench_draws_a_stub_without_warnings(ui: UiHandle, bad: float) -> None:
    tcp = np.array([[0.6, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]])
    wrench = np.zeros((2, 6))
    wrench[0, :3] = bad
    wrench[1, :3] = [1e4, 0.0, 0.0]  # far past the cap: clipped to max_arrow_m
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ui.view.show_wrenches(tcp, wrench)
    pts = np.asarray(ui.view._arrows.points, dtype=float)
    assert np.all(np.isfinite(pts))
    np.testing.assert_allclose(pts[0, 1] - pts[0, 0], [0.0, 0.0, 1e-4], atol=1e-7)
    np.testing.assert_allclose(pts[1, 1] - pts[1, 0], [0.4, 0.0, 0.0], atol=1e-6)


def test_drag_needs_driver_and_kinesthetic_mode(session: FakeSession) -> None:
    notes: list[str] = []
    bridge = DragBridge(session, lambda title, body: notes.append(title))
    pose = np.array([0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    bridge.start(pose)
    assert notes == ["Nobody drives"] and session.drag_targets == []
    session.driver = "alice"
    session.publish()
    bridge.start(pose)
    assert notes[-1] == "Not in kinesthetic mode" and session.drag_targets == []
    session.mode = "kinesthetic"
    session.publish()
    bridge.start(pose)
    bridge.update(pose + np.array([0.05, 0, 0, 0, 0, 0, 0]))
    bridge.end()
    assert [t[0] for t in session.drag_targets] == ["alice"] * 3
    assert session.drag_targets[1][1][0] == pytest.approx(0.55)
    assert session.drag_targets[-1][1] is None
    assert not bridge.dragging


def test_drag_refusal_is_reported_not_raised(session: FakeSession) -> None:
    notes: list[str] = []
    bridge = DragBridge(session, lambda title, body: notes.append(body))
    session.driver, session.mode = "alice", "kinesthetic"
    session.publish()
    bridge.start(np.array([0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]))
    bridge.update(np.array([99.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]))  # out of bounds
    assert "pose position" in notes[-1]
    assert not bridge.dragging


def test_drag_stays_with_its_view_and_ends_when_the_driver_leaves(session: FakeSession) -> None:
    bridge = DragBridge(session, lambda title, body: None)
    session.driver, session.mode = "alice", "kinesthetic"
    session.publish()
    pose = np.array([0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    bridge.start(pose, source=3)
    bridge.update(pose + np.array([0.0, 0, 0.2, 0, 0, 0, 0]), source=4)  # another viser client
    bridge.end(source=4)
    assert bridge.dragging and len(session.drag_targets) == 1
    bridge.update(pose + np.array([0.0, 0, 0.1, 0, 0, 0, 0]), source=3)
    assert session.drag_targets[-1][1][2] == pytest.approx(1.1)
    session.driver = None  # the driver released the seat mid-drag (its end never arrives)
    bridge.follow(session.publish())
    assert not bridge.dragging
    bridge.update(pose, source=3)
    assert len(session.drag_targets) == 2


def test_gizmo_follows_bracket_only_in_kinesthetic(ui: UiHandle, session: FakeSession) -> None:
    gizmo = ui.gizmo
    session.publish(bracket_xyz=(0.3, 0.0, 1.0))
    assert _wait(lambda: np.allclose(gizmo.position, [0.3, 0.0, 1.0]))
    assert not gizmo.visible
    session.mode = "kinesthetic"
    session.publish()
    assert _wait(lambda: gizmo.visible)


def test_replay_shows_demo_states_and_returns_live(ui: UiHandle, session: FakeSession) -> None:
    nq = session.model.nq
    t = np.linspace(0.0, 1.0, 11)
    qpos = np.tile(session.data.qpos, (11, 1))
    qpos[:, 2 + 0] = 0.5  # bracket x column after the 2 hinge joints
    qpos[:, 2 + 2] = np.linspace(1.0, 2.0, 11)  # bracket z rises
    session.demo_states[7] = (t, qpos)
    session.demo_states[8] = (t, np.zeros((11, nq + 1)))
    with pytest.raises(ReplayError, match="demo 8"):
        ui.replay.load(8)
    ui.replay.load(7)
    assert ui.replay.active and ui.replay.duration == pytest.approx(1.0)
    with pytest.raises(ReplayError, match="speed"):
        ui.replay.set_speed(3)
    ui.replay.set_speed(4)
    assert ui.replay.status()["speed"] == 4.0 and ui.replay.status()["demo_id"] == 7
    ui.replay.seek(0.5)
    bid = session.bracket_id
    assert ui.view.body_positions()[bid][2] == pytest.approx(1.5)
    session.publish(bracket_xyz=(0.0, 0.0, 0.5))  # live frames are ignored while replaying
    time.sleep(0.15)
    assert ui.view.body_positions()[bid][2] == pytest.approx(1.5)
    ui.replay.play()
    assert _wait(lambda: not ui.replay.playing, timeout=3.0)
    assert ui.view.body_positions()[bid][2] == pytest.approx(2.0)
    ui.replay.live()
    assert ui.replay.status()["active"] is False
    session.publish(bracket_xyz=(0.0, 0.0, 0.5))
    assert _wait(lambda: ui.view.body_positions()[bid][2] == pytest.approx(0.5))


def test_view_is_rebuilt_when_the_session_model_changes(ui: UiHandle, session: FakeSession) -> None:
    session.publish()
    assert _wait(lambda: ui.frames_drawn > 0)
    old_view = ui.view
    extra = FakeSession.MJCF_EXTRA_BODY
    session.model = mujoco.MjModel.from_xml_string(extra)
    session.data = mujoco.MjData(session.model)
    session.bracket_id = mujoco.mj_name2id(session.model, mujoco.mjtObj.mjOBJ_BODY, "bracket")
    session.publish(bracket_xyz=(0.2, 0.1, 1.3))
    assert _wait(lambda: ui.view is not old_view)
    assert ui.view.model.nbody == session.model.nbody
    bid = session.bracket_id
    assert _wait(lambda: np.allclose(ui.view.body_positions().get(bid), [0.2, 0.1, 1.3]))


def test_missing_viser_client_is_a_named_error(session: FakeSession, tmp_path) -> None:
    with (
        mock.patch("viser._client_autobuild.build_dir", tmp_path),
        pytest.raises(ViserClientMissingError, match="not built"),
    ):
        start_ui(session)
