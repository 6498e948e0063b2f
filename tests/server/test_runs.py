"""Policy runs end by themselves: success, release at the end phase, timeout; outcomes stored."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fastapi.testclient import TestClient

from learning.episode import EpisodeSettings
from learning.policy import PolicyOutput
from server.catalog import Catalog
from server.frames import SessionStateError
from server.runs import PolicyRun
from tests.server.conftest import wait_for
from tests.server.test_models import _record_demo


class _CountingPolicy:
    """Holds the given references; phase = 0.1 per query; records the world time of each query."""

    inputs = ("ft[0]",)

    def __init__(self, world) -> None:
        self.world, self.refs, self.times = world, world.observe().ref, []

    def reset(self, *, seed: int) -> None:
        self.times = []

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        self.times.append(self.world.time)
        return PolicyOutput(control=self.refs.ravel(), phase_mean=0.1 * len(self.times),
                            phase_var=0.0)  # fmt: skip


def test_ticks_to_step_counts_from_the_run_start() -> None:
    run = PolicyRun(run_id=1, model_id=1, episode=None, tick0=7, every=10)  # type: ignore[arg-type]
    assert [run.ticks_to_step(k) for k in (7, 8, 16, 17, 27)] == [0, 9, 1, 0, 0]


def test_session_hosts_the_episode_from_the_run_start_and_stores_its_result() -> None:
    from server.session import Session
    from server.settings import SessionConfig
    from sim.scene import SceneConfig

    s = Session(SessionConfig(scene=SceneConfig(scene="single"), policy_hz=50.0))
    ended = []
    s.on_run_end.append(lambda run_id, result: ended.append((run_id, result)))
    s.advance(3)  # the clock is not at a multiple of the policy step
    policy = _CountingPolicy(s.world)
    t0 = s.world.time
    settings = EpisodeSettings(release_phase=0.5, settle_s=0.1, reference_feedforward=True)
    s.start_run(policy, run_id=4, model_id=2, settings=settings)
    assert s.world.mode == "policy" and s.world.reference_feedforward
    for _ in range(40):
        s.advance(7)  # chunks that do not divide the 10-tick policy step
        s.recover()
    assert np.diff(policy.times) == pytest.approx(0.02) and policy.times[0] == pytest.approx(t0)
    ((run_id, r),) = ended
    # phase 0.5 at the 5th query (t = 0.08 s): released, outcome read 0.1 s later
    assert run_id == 4 and r.release_t == pytest.approx(0.08) and len(policy.times) == 5
    assert r.outcome == "released_not_seated" and r.duration_s == pytest.approx(0.18)
    assert s.run_id is None and s.world.mode == "idle" and not s.world.reference_feedforward
    with pytest.raises(SessionStateError, match="not held"):  # released: Reset first
        s.start_run(_CountingPolicy(s.world), run_id=5, model_id=2)


def test_old_catalogue_gets_outcome_columns(tmp_path) -> None:
    import sqlite3

    db = sqlite3.connect(tmp_path / "catalog.sqlite3")
    db.execute(
        "CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, model_id INTEGER NOT NULL,"
        " started REAL NOT NULL, stopped REAL, outcome TEXT)"
    )
    db.execute("INSERT INTO runs (model_id, started) VALUES (3, 1.0)")
    db.commit()
    db.close()
    cat = Catalog(tmp_path)
    try:
        assert cat.get_run(1).success is None
        rec = cat.finish_run(1, "timeout", success=False, duration_s=2.5, final_phase=0.4)
        assert (rec.outcome, rec.success, rec.duration_s, rec.final_phase) == (
            "timeout", False, 2.5, 0.4,
        )  # fmt: skip
    finally:
        cat.close()


def test_trained_policy_run_ends_by_itself(client: TestClient) -> None:
    ids = [
        _record_demo(client, [0.0, 0.0, -0.03, 0, 0, 0], 0.8),
        _record_demo(client, [0.0, 0.0, -0.04, 0, 0, 0], 0.7),
    ]
    r = client.post("/api/models", json={"kind": "enbip", "demo_ids": ids, "observe": ["ft"]})
    job_id = r.json()["job_id"]
    wait_for(lambda: client.get(f"/api/jobs/{job_id}").json()["status"] in ("done", "failed"), 30)
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["status"] == "done", job
    session = client.app.state.bm.session
    config = session.config
    session.config = replace(config, run=EpisodeSettings(timeout_s=1.5, settle_s=0.3))
    try:
        client.post("/api/reset", json={"seed": 0})
        run = client.post("/api/runs", json={"model_id": job["model_id"]}).json()
        wait_for(lambda: client.get("/api/runs").json()[-1]["stopped"] is not None, 60)
    finally:
        session.config = config
    rec = client.get("/api/runs").json()[-1]
    assert rec["id"] == run["id"]
    assert rec["outcome"] in ("success", "released_not_seated", "timeout"), rec
    assert rec["success"] is (rec["outcome"] == "success")
    # timeout: the configured 1.5 s, raised to 2.5 × the longest demo. The demos were recorded
    # for 0.8 and 0.7 s of wall time, so their sim length is what the machine's load made it:
    # the bound comes from the catalogued durations, not from the wall-clock intent.
    longest = max(client.get(f"/api/demos/{i}").json()["duration_s"] for i in ids)
    timeout = max(1.5, 2.5 * longest)
    assert 0.0 < rec["duration_s"] <= timeout + 0.3 + 0.05, (rec, longest)
    if rec["outcome"] == "timeout":
        assert rec["duration_s"] >= timeout - 0.05, (rec, longest)
    assert rec["final_phase"] is not None and 0.0 <= rec["final_phase"] <= 1.5
    wait_for(lambda: session.latest().mode == "idle" and session.latest().run_id is None)
    assert client.post("/api/runs/stop").json() is None  # nothing left to stop
