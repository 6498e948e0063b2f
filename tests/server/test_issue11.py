"""Regression tests (API) for issue 11's bugs that do not need the page to show."""

from __future__ import annotations

import io
import json
import time

import h5py
import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.seat_gate import SEAT_HEADER
from server.settings import ServerSettings, SettingsError
from sim.bracket import start_pose
from tests.server.conftest import make_client, receive_json, receive_until, wait_for
from tests.server.test_models import _record_demo


def _record(client: TestClient, seconds: float = 0.4) -> dict:
    assert client.post("/api/recording/start").status_code == 200
    time.sleep(seconds)
    r = client.post("/api/recording/stop")
    assert r.status_code == 200, r.text
    return r.json()


def _file_success(client: TestClient, demo_id: int) -> tuple[bool, list[bytes], float]:
    f = client.get(f"/api/demos/{demo_id}/file")
    assert f.status_code == 200
    with h5py.File(io.BytesIO(f.content), "r") as h:
        g = h["data/demo_0"]
        return bool(g.attrs["success"]), list(h["mask/successful"][()]), float(g["rewards"][-1])


def test_ok_mark_is_written_into_the_demo_file(client: TestClient) -> None:
    """Bug 2: PATCH success=True changed the catalogue only; the file said success=False."""
    demo = _record(client)
    assert _file_success(client, demo["id"]) == (False, [], 0.0)
    r = client.patch(f"/api/demos/{demo['id']}", json={"success": True})
    assert r.status_code == 200 and r.json()["success"] is True
    assert _file_success(client, demo["id"]) == (True, [b"demo_0"], 1.0)
    client.patch(f"/api/demos/{demo['id']}", json={"success": False})
    assert _file_success(client, demo["id"]) == (False, [], 0.0)
    client.delete(f"/api/demos/{demo['id']}")


def test_training_on_one_demo_is_refused_up_front(client: TestClient) -> None:
    """Bug 10: one demo started a job that failed later with "ShapeError: ... at least 2"."""
    demo = _record(client, 0.2)
    r = client.post(
        "/api/models", json={"kind": "enbip", "demo_ids": [demo["id"]], "observe": ["joints"]}
    )
    assert r.status_code == 422, r.text
    msg = r.json()["detail"][0]["msg"]
    assert "demo_ids" in msg and "at least 2 demos" in msg and "got 1" in msg
    r = client.post(  # the same id twice is still one demo
        "/api/models",
        json={"kind": "promp", "demo_ids": [demo["id"], demo["id"]], "observe": ["joints"]},
    )
    assert r.status_code == 422, r.text
    client.delete(f"/api/demos/{demo['id']}")


def test_reset_without_seed_gives_a_new_start_pose(client: TestClient) -> None:
    """Bug 13: "Reset (new start pose)" always gave the same pose (the scene's fixed seed)."""
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    world = session.world
    seeds, live = [], []
    for _ in range(3):
        assert client.post("/api/reset").status_code == 200
        seeds.append(session.world.seed)
        live.append(session.world.bracket_pose()[:2].copy())
    assert len(set(seeds)) == 3
    # The start pose each seed gives; the live bracket moves on from it while the reset picks it
    # up in real time (how far by the time it is read depends on the machine's load: 0.5 mm
    # between two reads once in CI), so the live pose is checked to within 2 mm of it.
    starts = [start_pose(world.scene.layout, world.config.start_margin_m, s)[:2] for s in seeds]
    assert min(np.linalg.norm(starts[i] - starts[i - 1]) for i in (1, 2)) > 1e-3
    assert all(np.linalg.norm(p - p0) < 2e-3 for p, p0 in zip(live, starts, strict=True))
    assert client.post("/api/reset", json={"seed": seeds[0]}).status_code == 200  # a given seed
    assert session.world.seed == seeds[0]
    assert np.linalg.norm(session.world.bracket_pose()[:2] - starts[0]) < 2e-3
    assert client.get("/api/scene").json()["seed"] == seeds[0]  # the pose can be reproduced


def test_validation_errors_name_the_field(client: TestClient) -> None:
    """Bug 14: "Input should be less than or equal to 50" did not say which input."""
    r = client.post("/api/disturbance/push", json={"target": "bracket", "force_n": 60})
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["msg"].startswith("force_n: ") and "50" in err["msg"]
    assert err["loc"] == ["body", "force_n"]


def test_pages_have_a_favicon(client: TestClient) -> None:
    """Bug 14: study pages had no favicon; the browser's /favicon.ico was a 404."""
    r = client.get("/favicon.ico")
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
    for page in ("/", "/study/", "/study/1/participant/P01"):
        html = client.get(page).text
        assert '<link rel="icon" href="/static/favicon.svg"' in html, page
    assert client.get("/static/favicon.svg").status_code == 200


def test_run_refuses_to_start_from_a_finished_insertion(client: TestClient) -> None:
    """Bug 6: Run again after a successful run (bracket seated, grippers open) stored
    "success, 0.012 s, final phase 0.002": the world was already a success at the start."""
    ids = [
        _record_demo(client, [0.0, 0.0, -0.03, 0, 0, 0], 0.8),
        _record_demo(client, [0.0, 0.0, -0.04, 0, 0, 0], 0.7),
    ]
    r = client.post("/api/models", json={"kind": "promp", "demo_ids": ids, "observe": ["joints"]})
    job_id = r.json()["job_id"]
    wait_for(lambda: client.get(f"/api/jobs/{job_id}").json()["status"] in ("done", "failed"), 30)
    model_id = client.get(f"/api/jobs/{job_id}").json()["model_id"]
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    with session.lock:  # how a successful run leaves the cell: the grippers let go
        session.world.release()
    n_runs = len(client.get("/api/runs").json())
    r = client.post("/api/runs", json={"model_id": model_id})
    assert r.status_code == 409, r.text
    assert "Reset" in r.json()["detail"] and "grippers" in r.json()["detail"]
    assert len(client.get("/api/runs").json()) == n_runs  # no run row for a refused start
    assert client.post("/api/reset").status_code == 200  # picks the bracket up again
    r = client.post("/api/runs", json={"model_id": model_id})
    assert r.status_code == 200, r.text
    client.post("/api/runs/stop")


def test_recording_stops_and_is_saved_when_its_driver_leaves(client: TestClient) -> None:
    """Bug 8: closing the page while recording left the server recording with no driver."""
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    n_demos = len(client.get("/api/demos").json())
    with client.websocket_connect("/ws/control") as ws:
        seat = {SEAT_HEADER: receive_json(ws)["view_key"]}
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        assert client.post("/api/recording/start", headers=seat).status_code == 200
        time.sleep(0.4)
        assert session.latest().recording
    # the page closed: its control socket is gone
    wait_for(lambda: len(client.get("/api/demos").json()) == n_demos + 1, 10)
    assert not session.latest().recording
    wait_for(lambda: "saved as demo" in (session.latest().rec_notice or ""), 5)
    notice = session.latest().rec_notice
    assert "left the driver seat" in notice, notice
    demo = client.get("/api/demos").json()[-1]
    assert f"saved as demo {demo['id']}" in notice and demo["duration_s"] >= 0.3
    r = client.post("/api/recording/stop")
    assert r.status_code == 409 and "left the driver seat" in r.json()["detail"]


def test_recording_stops_at_the_maximum_length(tmp_path) -> None:
    """Bug 8: a recording had no length limit (936 s, 46,822 samples)."""
    with make_client(tmp_path, max_recording_s=1.0, trim_keep_s=None) as client:  # no trimming
        session = client.app.state.bm.session  # type: ignore[attr-defined]
        assert client.post("/api/recording/start").status_code == 200
        wait_for(lambda: not session.latest().recording, 10)
        wait_for(lambda: len(client.get("/api/demos").json()) == 1, 5)
        (demo,) = client.get("/api/demos").json()
        assert abs(demo["duration_s"] - 1.0) <= 0.03
        wait_for(lambda: "saved as demo" in (session.latest().rec_notice or ""), 5)
        assert "maximum recording length of 1 s" in session.latest().rec_notice
    assert ServerSettings(data_dir=tmp_path, max_recording_s=600).max_recording_s == 600
    with pytest.raises(SettingsError, match="max_recording_s"):
        ServerSettings(data_dir=tmp_path, max_recording_s=0.1)


def test_driver_releases_and_grasps_the_bracket_again(client: TestClient) -> None:
    """Bug 3: teleop had no gripper control, so a teleop demo could never end released."""
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    client.post("/api/reset", json={"seed": 0})
    with client.websocket_connect("/ws/control") as ws:
        receive_json(ws)
        ws.send_text(json.dumps({"type": "gripper", "action": "release"}))  # not the driver
        assert "not the driver" in receive_until(ws, lambda m: m["type"] == "error")["message"]
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        gravity = session.world.model.opt.gravity.copy()
        with session.lock:  # weightless: a bracket let go in mid-air stays where it was held
            session.world.model.opt.gravity[:] = 0.0
        try:
            ws.send_text(json.dumps({"type": "gripper", "action": "release"}))
            wait_for(lambda: not session.latest().grasped, 5)
            ws.send_text(json.dumps({"type": "gripper", "action": "release"}))
            assert "already open" in receive_until(ws, lambda m: m["type"] == "error")["message"]
            time.sleep(0.3)
            ws.send_text(json.dumps({"type": "gripper", "action": "grasp"}))  # where it let go
            wait_for(lambda: session.latest().grasped, 5)
        finally:
            with session.lock:
                session.world.model.opt.gravity[:] = gravity
        ws.send_text(json.dumps({"type": "gripper", "action": "release"}))
        wait_for(lambda: session.latest().bracket[2] < 0.01, 5)  # let go, it fell to the table
        ws.send_text(json.dumps({"type": "gripper", "action": "grasp"}))
        msg = receive_until(ws, lambda m: m["type"] == "error")["message"]
        assert "from their grasp on the bracket" in msg and "Reset" in msg
        ws.send_text(json.dumps({"type": "gripper", "action": "squeeze"}))
        msg = receive_until(ws, lambda m: m["type"] == "error")["message"]
        assert "release, grasp" in msg and "squeeze" in msg
    client.post("/api/reset", json={"seed": 0})
    assert session.latest().grasped


def test_push_while_idle_moves_the_gripper(client: TestClient) -> None:
    """Bug 14 (last part), not reproduced: a push while idle is applied; the page's default
    20 N moves the single-arm UR5 gripper by centimetres (bimanual: 7–16 mm)."""
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    client.post("/api/reset", json={"seed": 0})
    assert session.latest().mode == "idle"
    p0 = session.latest().tcp[0, :3].copy()
    r = client.post(
        "/api/disturbance/push", json={"target": "ur5_gripper", "force_n": 20, "duration_s": 1.0}
    )
    assert r.status_code == 200
    moved = 0.0
    t_end = time.monotonic() + 1.2
    while time.monotonic() < t_end:
        moved = max(moved, float(np.linalg.norm(session.latest().tcp[0, :3] - p0)))
        time.sleep(0.02)
    assert moved > 0.005
