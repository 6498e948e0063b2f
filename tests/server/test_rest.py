"""REST round trips against a running single-arm session."""

from __future__ import annotations

import io
import time

import h5py
import numpy as np
import pytest
from fastapi.testclient import TestClient

from sim.dataset import load_demos


def test_health_reports_running_sim(client: TestClient) -> None:
    h1 = client.get("/api/health").json()
    time.sleep(0.2)
    h2 = client.get("/api/health").json()
    assert h1["status"] == "ok" and h1["sim_running"] is True
    assert h2["t"] > h1["t"]  # the sim thread advances sim time on its own
    assert h1["scene"] == "single" and h1["ui"] is False


def test_openapi_and_docs(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    assert "/api/recording/stop" in spec["paths"]
    body = spec["components"]["schemas"]["TrainRequest"]["properties"]["kind"]
    assert set(body["enum"]) == {"enbip", "promp", "promp_dtw", "bc"}
    assert client.get("/docs").status_code == 200


def test_scene_get_and_bad_put(client: TestClient) -> None:
    scene = client.get("/api/scene").json()
    assert scene == {"scene": "single", "tolerance_mm": 5.0, "start_margin_m": 0.01, "seed": 0}
    r = client.put("/api/scene", json={**scene, "tolerance_mm": 50})
    assert r.status_code == 422
    r = client.put("/api/scene", json={**scene, "scene": "trimanual"})
    assert r.status_code == 422
    assert client.get("/api/scene").json() == scene  # nothing changed


def test_recording_round_trip(client: TestClient) -> None:
    assert client.post("/api/recording/stop").status_code == 409  # not recording
    r = client.post("/api/recording/start", json={"operator": "alice"})
    assert r.status_code == 200, r.text
    assert client.post("/api/recording/start").status_code == 409  # already recording
    time.sleep(0.6)
    r = client.post("/api/recording/stop")
    assert r.status_code == 200, r.text
    demo = r.json()
    assert demo["operator"] == "alice" and demo["scene"] == "single"
    # 50 Hz in sim time: the sample count follows the recorded duration
    assert demo["n_samples"] == pytest.approx(demo["duration_s"] * 50 + 1, abs=1)
    assert demo["n_samples"] >= 10
    assert "file" not in demo  # ids, never paths

    listed = client.get("/api/demos").json()
    assert [d["id"] for d in listed] == [demo["id"]]

    f = client.get(f"/api/demos/{demo['id']}/file")
    assert f.status_code == 200
    assert f.headers["content-type"] == "application/x-hdf5"
    with h5py.File(io.BytesIO(f.content), "r") as h:
        assert h["data/demo_0"].attrs["num_samples"] == demo["n_samples"]

    r = client.patch(f"/api/demos/{demo['id']}", json={"success": True})
    assert r.status_code == 200 and r.json()["success"] is True
    assert client.get(f"/api/demos/{demo['id']}").json()["success"] is True
    assert client.patch(f"/api/demos/{demo['id']}", json={"success": "maybe"}).status_code == 422

    r = client.delete(f"/api/demos/{demo['id']}")
    assert r.status_code == 200
    assert client.get(f"/api/demos/{demo['id']}").status_code == 404
    assert client.get(f"/api/demos/{demo['id']}/file").status_code == 404
    assert client.get("/api/demos").json() == []


def test_stored_file_loads_with_expected_samples(client: TestClient) -> None:
    client.post("/api/recording/start")
    time.sleep(0.3)
    demo = client.post("/api/recording/stop").json()
    data_dir = client.app.state.bm.catalog.data_dir
    files = list((data_dir / "demos").glob("*.hdf5"))
    assert len(files) == 1
    loaded = load_demos(files[0])[0]
    assert loaded.n_samples == demo["n_samples"]
    assert loaded.obs["joint_pos"].shape == (demo["n_samples"], 6)  # single arm
    assert np.all(np.diff(loaded.obs["time"][:, 0]) > 0)
    client.delete(f"/api/demos/{demo['id']}")


def test_discard_recording(client: TestClient) -> None:
    client.post("/api/recording/start")
    time.sleep(0.1)
    assert client.post("/api/recording/discard").status_code == 200
    assert client.post("/api/recording/discard").status_code == 409
    assert client.get("/api/demos").json() == []


def test_bad_operator_rejected(client: TestClient) -> None:
    r = client.post("/api/recording/start", json={"operator": "../../etc/passwd"})
    assert r.status_code == 422
    assert client.post("/api/recording/discard").status_code == 409  # nothing started


@pytest.mark.parametrize(
    "body",
    [
        {"target": "elbow"},
        {"target": "bracket", "force_n": 1e9},
        {"target": "bracket", "duration_s": -1},
        {"target": "bracket", "extra": 1},
    ],
)
def test_bad_push_rejected(client: TestClient, body: dict) -> None:
    r = client.post("/api/disturbance/push", json=body)
    assert r.status_code == 422
    assert client.get("/api/health").json()["sim_running"]


def test_nan_in_json_body_rejected(client: TestClient) -> None:
    r = client.post(
        "/api/disturbance/push",
        content=b'{"target": "bracket", "force_n": NaN}',
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422


def test_push_moves_bracket(client: TestClient) -> None:
    client.post("/api/reset", json={"seed": 0})
    session = client.app.state.bm.session
    before = session.latest().bracket.copy()
    assert client.post(
        "/api/disturbance/push", json={"target": "bracket", "force_n": 40, "duration_s": 0.3}
    ).json() == {"ok": True}
    moved = 0.0
    t_end = time.monotonic() + 0.8
    while time.monotonic() < t_end:  # the admittance pulls it back afterwards: take the peak
        moved = max(moved, float(np.linalg.norm(session.latest().bracket[:3] - before[:3])))
        time.sleep(0.01)
    assert moved > 1e-3


def test_obstruction_toggle(client: TestClient) -> None:
    session = client.app.state.bm.session
    assert client.post("/api/disturbance/obstruction", json={"enabled": True}).status_code == 200
    time.sleep(0.1)
    assert session.world.obstruction is True
    client.post("/api/disturbance/obstruction", json={"enabled": False})
    time.sleep(0.1)
    assert session.world.obstruction is False


def test_train_validation(client: TestClient) -> None:
    assert client.post("/api/models", json={"kind": "gpt", "demo_ids": [1], "observe": ["ft"]})
    r = client.post("/api/models", json={"kind": "enbip", "demo_ids": [999], "observe": ["ft"]})
    assert r.status_code == 404 and "999" in r.json()["detail"]
    r = client.post("/api/models", json={"kind": "enbip", "demo_ids": [], "observe": ["ft"]})
    assert r.status_code == 422
    assert client.get("/api/jobs/12345").status_code == 404
    assert client.post("/api/runs", json={"model_id": 777}).status_code == 404
    assert client.delete("/api/models/777").status_code == 404


def test_divergence_resets_with_reason(client: TestClient) -> None:
    session = client.app.state.bm.session
    assert client.post("/api/recording/start").status_code == 200
    with session.lock:
        session.world.data.qvel[:] = 1e6
    deadline = time.monotonic() + 5
    while session.latest().last_reset_reason is None and time.monotonic() < deadline:
        time.sleep(0.02)
    reason = session.latest().last_reset_reason
    assert reason is not None and "diverged" in reason
    assert client.get("/api/health").json()["sim_running"]
    assert np.all(np.isfinite(session.latest().tcp))
    assert session.latest().grasped  # picked up again, ready to continue
    r = client.post("/api/recording/stop")  # the recording did not survive the divergence
    assert r.status_code == 409 and "diverged" in r.json()["detail"]
    client.post("/api/reset")
    assert session.latest().last_reset_reason is None


@pytest.mark.parametrize(
    "path", ["/api/demos/0", "/api/demos/99999999999999999999", "/api/jobs/-1"]
)
def test_out_of_range_ids_are_422(client: TestClient, path: str) -> None:
    assert client.get(path).status_code == 422


def test_replay_states_and_missing_file(client: TestClient) -> None:
    client.post("/api/recording/start")
    time.sleep(0.3)
    demo = client.post("/api/recording/stop").json()
    session = client.app.state.bm.session
    t, qpos = session.load_demo_states(demo["id"])
    assert t.shape == (demo["n_samples"],) and qpos.shape == (demo["n_samples"], session.model.nq)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    cat = client.app.state.bm.catalog
    cat.path_of(cat.get_demo(demo["id"]).file).unlink()  # lost behind the server's back
    r = client.get(f"/api/demos/{demo['id']}/file")
    assert r.status_code == 404 and "missing" in r.json()["detail"]
    client.delete(f"/api/demos/{demo['id']}")


def test_study_routes_are_mounted_with_their_store(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    study_paths = [p for p in spec["paths"] if p.startswith("/api/studies")]
    assert study_paths
    r = client.get("/api/studies")
    assert r.status_code == 200, r.text  # the store is configured (500 otherwise)
