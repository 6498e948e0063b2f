"""Train a model from recorded demos in a background job, run its policy, stop, delete."""

from __future__ import annotations

import json
import time

import numpy as np
from fastapi.testclient import TestClient

from server.seat_gate import SEAT_HEADER
from tests.server.conftest import receive_json, receive_until, wait_for


def _record_demo(client: TestClient, v: list[float], seconds: float) -> int:
    client.post("/api/reset", json={"seed": 0})
    with client.websocket_connect("/ws/control") as ws:
        seat = {SEAT_HEADER: receive_json(ws)["view_key"]}  # the driver's REST calls carry it
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        ws.send_text(json.dumps({"type": "mode", "mode": "space_mouse"}))
        r = client.post("/api/recording/start", json={"operator": "bot"}, headers=seat)
        assert r.status_code == 200, r.text
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ws.send_text(json.dumps({"type": "twist", "v": v}))
            time.sleep(0.05)
        r = client.post("/api/recording/stop", headers=seat)
        ws.send_text(json.dumps({"type": "mode", "mode": "idle"}))
    assert r.status_code == 200, r.text
    return r.json()["id"]


def test_train_run_stop_delete(client: TestClient) -> None:
    ids = [
        _record_demo(client, [0.0, 0.0, -0.03, 0, 0, 0], 0.8),
        _record_demo(client, [0.0, 0.0, -0.04, 0, 0, 0], 0.7),
    ]
    r = client.post("/api/models", json={"kind": "enbip", "demo_ids": ids, "observe": ["ft"]})
    assert r.status_code == 202, r.text
    job_id = r.json()["job_id"]
    wait_for(lambda: client.get(f"/api/jobs/{job_id}").json()["status"] in ("done", "failed"), 30)
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["status"] == "done", job
    assert job["progress"] == 1.0
    model_id = job["model_id"]
    models = client.get("/api/models").json()
    assert [(m["id"], m["kind"], m["demo_ids"]) for m in models] == [(model_id, "enbip", ids)]

    session = client.app.state.bm.session
    client.post("/api/reset", json={"seed": 0})
    r = client.post("/api/runs", json={"model_id": model_id})
    assert r.status_code == 200, r.text
    run = r.json()
    assert run["model_id"] == model_id and run["stopped"] is None
    assert client.post("/api/runs", json={"model_id": model_id}).status_code == 409
    wait_for(lambda: session.latest().phase_mean is not None, 5)
    phases = []
    for _ in range(10):
        phases.append(session.latest().phase_mean)
        time.sleep(0.05)
    frame = session.latest()
    assert frame.mode == "policy" and frame.run_id == run["id"]
    assert all(p is not None and np.isfinite(p) for p in phases)
    assert frame.phase_var is not None and frame.phase_var >= 0
    # the paced reference phase rides along (never behind the estimate), also in the JSON
    assert frame.phase_ref is not None and frame.phase_ref >= min(max(frame.phase_mean, 0), 1)
    assert frame.to_json()["phase_ref"] == frame.phase_ref

    stopped = client.post("/api/runs/stop").json()
    assert stopped["id"] == run["id"] and stopped["outcome"] == "stopped"
    wait_for(lambda: session.latest().mode == "idle")
    assert client.post("/api/runs/stop").json() is None
    assert client.get("/api/runs").json()[-1]["outcome"] == "stopped"

    assert client.delete(f"/api/models/{model_id}").status_code == 200
    assert client.get("/api/models").json() == []
    assert not list((client.app.state.bm.catalog.data_dir / "models").iterdir())


def test_training_failure_is_reported(client: TestClient, monkeypatch) -> None:
    ids = [d["id"] for d in client.get("/api/demos").json()][:2]
    # one demo is too few for any model: refused up front (issue 11 bug 10), no job
    r = client.post("/api/models", json={"kind": "promp", "demo_ids": ids[:1], "observe": ["ft"]})
    assert r.status_code == 422 and "at least 2 demos" in r.json()["detail"][0]["msg"]
    # a learner that fails inside the job: the job reports the learner's message
    import learning.registry
    from learning.errors import ShapeError

    def failing_train(*args: object, **kwargs: object) -> None:
        raise ShapeError("demo: expected at least 2 grasped samples, got 0")

    monkeypatch.setattr(learning.registry, "train", failing_train)
    r = client.post("/api/models", json={"kind": "promp", "demo_ids": ids, "observe": ["ft"]})
    job_id = r.json()["job_id"]
    wait_for(lambda: client.get(f"/api/jobs/{job_id}").json()["status"] in ("done", "failed"), 30)
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["status"] == "failed" and "at least 2 grasped" in job["error"]
    assert client.get("/api/health").json()["status"] == "ok"
