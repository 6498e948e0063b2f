"""Policy runs end by themselves: success, release at the end phase, timeout; outcomes stored."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.catalog import Catalog
from server.runs import PolicyRun, RunSettings, RunSettingsError
from tests.server.conftest import wait_for
from tests.server.test_models import _record_demo


@dataclass
class _World:
    time: float = 10.0
    seated: bool = False
    released: bool = False
    releases: list[float] = field(default_factory=list)

    def success(self) -> bool:
        return self.seated and self.released

    def release(self) -> None:
        self.released = True
        self.releases.append(self.time)


def _run(**settings: float) -> PolicyRun:
    return PolicyRun(
        run_id=1,
        model_id=1,
        policy=None,
        observed=(),
        t_start=10.0,
        settings=RunSettings(**settings),
    )  # type: ignore[arg-type]


def test_end_phase_releases_then_reads_the_outcome() -> None:
    w, run = _World(seated=True), _run(release_phase=0.9, settle_s=0.5)
    run.phase_mean = 0.5
    assert run.check_end(w) is None and not w.released
    run.phase_mean, w.time = 0.95, 12.0
    assert run.check_end(w) is None  # releases now, outcome after settle_s
    assert w.releases == [12.0] and run.release_t == pytest.approx(2.0)
    w.seated = False  # (a world that is not seated after the release)
    w.time = 12.4
    assert run.check_end(w) is None
    w.time = 12.5
    end = run.check_end(w)
    assert end is not None and (end.outcome, end.success) == ("released_not_seated", False)
    assert end.duration_s == pytest.approx(2.5) and end.final_phase == 0.95


def test_world_success_ends_the_run_at_once() -> None:
    w, run = _World(seated=True, released=True, time=13.0), _run()
    run.phase_mean = 0.7
    end = run.check_end(w)
    assert end is not None and (end.outcome, end.success, end.duration_s) == ("success", True, 3.0)


def test_timeout_and_phase_less_models() -> None:
    w, run = _World(), _run(timeout_s=4.0)
    w.time = 13.9
    assert run.check_end(w) is None
    w.time = 14.0
    end = run.check_end(w)
    assert end is not None and end.outcome == "timeout" and end.final_phase is None
    assert not w.released  # no phase: never released


def test_held_references_after_release() -> None:
    class Boom:
        def act(self, y: np.ndarray, dt: float) -> None:
            raise AssertionError("queried after the release")

    run = _run()
    run.policy, run.release_t = Boom(), 1.0  # type: ignore[assignment]
    run.tick(_World(), 0.02)  # does not query the policy


@pytest.mark.parametrize(
    "bad", [{"timeout_s": 0.0}, {"settle_s": math.nan}, {"release_phase": 1.5}]
)
def test_run_settings_are_checked(bad: dict) -> None:
    with pytest.raises(RunSettingsError):
        RunSettings(**bad)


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
    session.config = replace(config, run=RunSettings(timeout_s=1.5, settle_s=0.3))
    try:
        client.post("/api/reset", json={"seed": 0})
        t0 = time.monotonic()
        run = client.post("/api/runs", json={"model_id": job["model_id"]}).json()
        wait_for(lambda: client.get("/api/runs").json()[-1]["stopped"] is not None, 15)
        wall = time.monotonic() - t0
    finally:
        session.config = config
    rec = client.get("/api/runs").json()[-1]
    assert rec["id"] == run["id"]
    assert rec["outcome"] in ("success", "released_not_seated", "timeout"), rec
    assert rec["success"] is (rec["outcome"] == "success")
    # timeout: the configured 1.5 s, raised to 2.5 × the longest demo (0.8 s) = 2.0 s
    assert 0.0 < rec["duration_s"] <= 2.0 + 0.3 + 0.05 and wall < 10
    if rec["outcome"] == "timeout":
        assert rec["duration_s"] >= 2.0 - 0.05
    assert rec["final_phase"] is not None and 0.0 <= rec["final_phase"] <= 1.5
    wait_for(lambda: session.latest().mode == "idle" and session.latest().run_id is None)
    assert client.post("/api/runs/stop").json() is None  # nothing left to stop
