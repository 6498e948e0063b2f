"""The predicted-path ghost and the phase along a demo, without the page: a session stepped
deterministically (``SimHost.advance``, no sim thread, no wall clock) and three scripted demos."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from learning.ghost import GhostPredictor, grasp_offsets
from learning.phase_trace import PhaseTraceError, demo_inputs, demo_phase_trace, phase_policy
from learning.registry import TrainedModel, grasp_span, train
from server.ghost import GhostService, GhostUnavailableError
from server.session import Session, SessionConfig
from sim.dataset import Demo, load_demos
from sim.scene import SceneConfig


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> list[Demo]:
    from server.cli import main

    out: Path = tmp_path_factory.mktemp("demos")
    argv = ["demos", "generate", "--scene", "single", "--n", "3", "--seed", "5", "--workers", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    return list(load_demos(out / "demos.hdf5"))


@pytest.fixture(scope="module")
def joints_model(demos: list[Demo]) -> TrainedModel:
    return train("enbip", demos, observe=["joints"])


@pytest.fixture(scope="module")
def session() -> Iterator[Session]:
    s = Session(SessionConfig(scene=SceneConfig(scene="single")))
    yield s
    s.stop()


def _ghost(session: Session, model: TrainedModel) -> GhostService:
    g = GhostService(session, rate_hz=1e-3)  # its thread never wakes: the test calls update()
    g.enable(model, model_id=1)
    return g


def test_phase_rises_along_each_demo(joints_model: TrainedModel, demos: list[Demo]) -> None:
    for demo in demos:
        tr = demo_phase_trace(joints_model, demo)
        assert tr.t[0] == 0 and tr.phase_mean.shape == tr.t.shape == tr.phase_std.shape
        assert tr.phase_mean[0] < 0.02 and tr.phase_mean[-1] > 0.97
        quarters = tr.phase_mean[np.linspace(0, len(tr.t) - 1, 5).astype(int)]
        assert np.all(np.diff(quarters) > 0.1), quarters
        assert np.all(tr.phase_std >= 0)


def test_phase_trace_needs_a_phase_model(demos: list[Demo]) -> None:
    promp = train("promp", demos[:2], observe=["joints"])
    with pytest.raises(PhaseTraceError, match="expected an enbip model"):
        demo_phase_trace(promp, demos[0])


def test_bracket_and_reference_columns_predict_the_same_path(demos: list[Demo]) -> None:
    """A model observing the bracket reads the path from its bracket columns; one observing the
    joints derives it from its reference TCP poses and the grasp offset: the two agree."""
    paths = []
    for observe in (["bracket"], ["joints"]):
        trained = train("enbip", demos, observe=observe)
        policy = phase_policy(trained)
        d = demos[0]
        a, b, _ = grasp_span(d, "grasped").indices(d.n_samples)
        k = a + (b - a) // 3
        Y, t = demo_inputs(d, policy.inputs), np.asarray(d.obs["time"]).ravel()
        for i in range(a, k + 1):
            policy.act(Y[i], float(t[i] - t[i - 1]) if i > a else trained.model.dt)
        assert isinstance(trained.model, type(policy.model))
        predictor = GhostPredictor(policy.model, n_points=20)
        p_tb = grasp_offsets(d.obs["tcp_pose"][k].reshape(-1, 7), d.obs["bracket_pose"][k])
        paths.append(predictor.predict(policy.ensemble(), p_tb))
    bracket, refs = paths
    assert (bracket.source, refs.source) == ("bracket_pose", "ref_pose")
    end = np.asarray(demos[0].obs["bracket_pose"][-1][:3])
    for p in paths:
        assert np.linalg.norm(p.mean[-1] - end) < 0.01
    # The reference poses lead the measured ones while moving (the admittance tracking lag):
    # the reference path runs a few cm ahead mid-motion and meets the bracket path at the end.
    gap = np.linalg.norm(bracket.mean - refs.mean, axis=1)
    assert gap.max() < 0.05 and gap[-1] < 0.005, gap


def test_ghost_follows_the_live_world_and_restarts_on_reset(
    session: Session, joints_model: TrainedModel
) -> None:
    g = _ghost(session, joints_model)
    assert g.update() is None  # nothing sampled yet
    ticks = round(0.25 / session.world.control_dt)  # one ghost update per 0.25 s of sim time
    for _ in range(20):
        session.advance(ticks)
        path = g.update()
    assert path is not None and g.why_hidden is None
    per_update = round(0.25 / joints_model.model.dt)
    assert g.updates == pytest.approx(20 * per_update, abs=20)  # every model.dt of sim time
    layout = session.world.scene.layout
    # The bracket held still at the start for 5 s: the phase does not run away with the clock.
    assert path.phase_mean < 0.3
    # It starts where the model thinks the bracket should be at that phase: near the bracket
    # (a frame error would put it tens of cm away), ahead by the reference lead.
    assert np.linalg.norm(path.mean[0] - session.latest().bracket[:3]) < 0.08
    assert np.linalg.norm(path.mean[-1][:2] - np.asarray(layout.fixture_xy)) < 0.02
    assert path.band.max() > 5e-4
    session.reset(seed=4)
    session.advance(ticks)
    path = g.update()
    assert path is not None and path.phase_mean < 0.05  # a fresh filter for the new attempt
    g.disable()
    g.stop()


def test_ghost_hides_without_a_grasp_and_refuses_phase_less_models(
    session: Session, joints_model: TrainedModel, demos: list[Demo]
) -> None:
    g = _ghost(session, joints_model)
    shown: list[object] = []
    g.sinks.append(shown.append)
    session.advance(50)
    assert g.update() is not None and shown[-1] is not None
    with session.lock:
        session.world.release()
    session.advance(50)
    assert g.update() is None and shown[-1] is None
    assert g.why_hidden == "the bracket is not held"
    with pytest.raises(GhostUnavailableError, match="expected an enbip model"):
        g.enable(train("bc", demos[:2], observe=["joints"]), model_id=2)
    g.stop()
    session.reset(seed=1)


def test_a_finished_run_is_stored_with_its_states_and_phase_trace(
    tmp_path: Path, joints_model: TrainedModel
) -> None:
    """The run's joint states (at ``rate_hz`` of sim time) and its episode's phase trace go to
    ``runs/run_<id>.npz``; replay reads them back, and a file of another run is refused."""
    from server.catalog import Catalog
    from server.run_traces import RunTraceError, run_trace_path

    catalog = Catalog(tmp_path)
    model = catalog.add_model(kind="enbip", observe=("joints",), demo_ids=(), suffix=".npz")
    s = Session(SessionConfig(scene=SceneConfig(scene="single")), catalog=catalog)
    try:
        run = catalog.add_run(model.id)
        s.start_run(joints_model.make_policy(seed=0), run_id=run.id, model_id=model.id)
        while s.runs.active and s.world.time < 60.0:
            s.advance(250)
        assert s.run_traces is not None
        for w in s.run_traces.writers:
            w.join(10)
        record = catalog.get_run(run.id)
        assert record.outcome == "success"
        a = s.run_traces.load(run.id)
        t, qpos = s.load_run_states(run.id)
        assert t[0] == 0 and np.all(np.diff(t) > 0) and qpos.shape == (len(t), s.model.nq)
        assert abs(len(t) - (30 * t[-1] + 1)) <= 2  # 30 samples per second of sim time
        assert np.diff(t).max() < 0.05
        assert t[-1] == pytest.approx(record.duration_s, abs=0.1)
        assert a["phase_mean"][0] < 0.05 and a["phase_mean"][-1] >= 0.98
        assert np.all(np.diff(a["phase_t"]) > 0)
        assert list(run_trace_path(tmp_path, run.id).parent.iterdir()) == [
            run_trace_path(tmp_path, run.id)
        ]  # no temp file left behind
        other = catalog.add_model(kind="enbip", observe=("joints",), demo_ids=(), suffix=".npz")
        run2 = catalog.add_run(other.id)
        run_trace_path(tmp_path, run2.id).write_bytes(run_trace_path(tmp_path, run.id).read_bytes())
        with pytest.raises(RunTraceError, match="belongs to another run"):
            s.run_traces.load(run2.id)
        with pytest.raises(RunTraceError, match="no stored trace"):
            s.run_traces.load(catalog.add_run(model.id).id)
    finally:
        s.stop()
        catalog.close()


def test_ghost_rest_switches_and_names_what_is_wrong(
    tmp_path: Path, joints_model: TrainedModel, demos: list[Demo]
) -> None:
    from tests.server.conftest import make_client

    files = {"enbip": joints_model, "promp": train("promp", demos[:2], observe=["joints"])}
    with make_client(tmp_path / "data") as c:
        ids = {}
        for kind, trained in files.items():
            path = trained.save(tmp_path / f"{kind}.npz")
            r = c.post(f"/api/models/import?name={path.name}", content=path.read_bytes())
            assert r.status_code == 201, r.text
            ids[kind] = r.json()["id"]
        r = c.post("/api/ghost", json={"enabled": True, "model_id": ids["promp"]})
        assert r.status_code == 409 and "expected an enbip model" in r.json()["detail"]
        assert c.post("/api/ghost", json={"enabled": True, "model_id": 999}).status_code == 404
        r = c.post("/api/ghost", json={"enabled": True})
        assert r.status_code == 409 and "model_id" in r.json()["detail"]
        r = c.post("/api/ghost", json={"enabled": True, "model_id": ids["enbip"]})
        assert r.status_code == 200 and r.json()["enabled"] and r.json()["model_id"] == ids["enbip"]
        assert c.get("/api/ghost").json()["enabled"]
        assert not c.post("/api/ghost", json={"enabled": False}).json()["enabled"]
        r = c.get(f"/api/replay/phase?model_id={ids['enbip']}")
        assert r.status_code == 409 and "replayed" in r.json()["detail"]
