"""``bimanual eval`` and the app run one episode engine: same model, seed and push → same run.

Also: per-trial outcomes do not depend on the number of eval workers (nor on which trials a
worker ran before), and a second evaluation in one process uses the model it just trained.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from learning.episode import POLICY_HZ
from learning.evaluate import EvalConfig, evaluate
from learning.registry import load_model
from learning.rollout import RolloutConfig, run_model
from sim.disturbance import Disturbances, PushSpec
from tests.learning.conftest import scripted_demo_file

pytestmark = pytest.mark.slow

KEEP = max(1, round(POLICY_HZ / 20))
"""Eval keeps every KEEP-th policy step in its traces (~20 Hz); the app keeps them all."""
PHASE_TOL = 1e-4
"""results.json rounds phases to 4 decimals; the runs themselves are expected bit-identical."""


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four short scripted single-arm demos on the 1 mm bracket (seeded)."""
    return scripted_demo_file(tmp_path_factory, n=4, duration_s=6.0)


def _config(demo_file: Path, **kw: object) -> EvalConfig:
    base = EvalConfig(scene="single", models=("enbip",), trials=1, seed=3, workers=1,
                      train_path=str(demo_file), policy_hz=POLICY_HZ, disturbance="push",
                      push_start_s=2.0, push_end_s=3.5)  # fmt: skip
    return replace(base, **kw)


def _trace(rec: dict) -> tuple[list[float], np.ndarray]:
    return rec["t"], np.array(rec["phase_mean"], dtype=float)


def _world():
    from sim.scene import SceneConfig
    from sim.world import World

    return World(SceneConfig(scene="single"))


def test_eval_and_an_app_session_run_the_same_episode(demo_file: Path, tmp_path: Path) -> None:
    from server.session import Session
    from server.settings import SessionConfig
    from sim.scene import SceneConfig

    cfg = _config(demo_file)
    rec = evaluate(cfg, tmp_path, progress=False)["trials"][0]
    assert rec["push_n"] > 0
    tm = load_model(tmp_path / "models" / "enbip.npz")
    seed = rec["seed"]

    # The app: a session (no sim thread; its loop's own _advance) hosting the same episode.
    session = Session(SessionConfig(scene=SceneConfig(scene="single"), policy_hz=POLICY_HZ))
    ended = []
    session.on_run_end.append(lambda _id, result: ended.append(result))
    session.reset(seed=seed)
    settings = session.config.run.for_model(
        demo_durations=tm.demo_durations, teleoperated=tm.teleoperated
    )
    assert settings == cfg.episode.for_model(demo_durations=tm.demo_durations,
                                             teleoperated=tm.teleoperated)  # fmt: skip
    push = cfg.push_spec(rec["push_n"])
    session.start_run(tm.make_policy(seed=seed), run_id=1, model_id=1, settings=settings,
                      disturbances=Disturbances(pushes=(push,)), seed=seed)  # fmt: skip
    for _ in range(20_000):
        if ended:
            break
        session.advance(25)
        session.recover()
    (app,) = ended

    assert (app.outcome, app.success, app.inserted) == (
        rec["outcome"], rec["success"], rec["inserted"],
    )  # fmt: skip
    assert app.duration_s == pytest.approx(rec["duration_s"], abs=1e-9)
    t, phase = _trace(rec)
    assert np.round(app.t[::KEEP], 3).tolist() == t
    assert len(t) >= 80  # a whole run, several seconds at 20 Hz
    np.testing.assert_allclose(app.phase_mean[::KEEP], phase, rtol=0, atol=PHASE_TOL)
    # the push acted in both: the phase trace dips against an undisturbed run of the same seed
    calm = run_model(_world(), tm, seed=seed, config=RolloutConfig(policy_hz=POLICY_HZ))
    n = min(len(calm.phase_mean), len(app.phase_mean))
    assert np.max(np.abs(calm.phase_mean[:n] - app.phase_mean[:n])) > 0.02


def test_trial_outcomes_do_not_depend_on_the_worker_count(demo_file: Path, tmp_path: Path) -> None:
    cfg = _config(demo_file, trials=3, seed=5)
    one = evaluate(replace(cfg, workers=1), tmp_path / "w1", progress=False)["trials"]
    two = evaluate(replace(cfg, workers=2), tmp_path / "w2", progress=False)["trials"]

    def key(r: dict) -> tuple:
        return (r["trial"], r["seed"], r["outcome"], r["duration_s"], r["push_n"], r["t"],
                r["phase_mean"])  # fmt: skip

    assert [key(r) for r in one] == [key(r) for r in two]
    assert len({tuple(r["phase_mean"]) for r in one}) == 3  # three different trials


def test_world_reset_is_history_free(demo_file: Path, tmp_path: Path) -> None:
    """A world that ran another (pushed) trial first gives the same trial as a fresh one."""
    from learning.registry import train
    from sim.dataset import load_demos

    tm = train("enbip", list(load_demos(demo_file)), observe=["joints", "ft"])
    cfg = RolloutConfig(policy_hz=POLICY_HZ)
    fresh = run_model(_world(), tm, seed=21, config=cfg)
    used = _world()
    pushed = RolloutConfig(
        policy_hz=POLICY_HZ,
        disturbances=Disturbances(pushes=(PushSpec(magnitude_n=3.0, t_start=1.0, t_end=3.0),)),
    )
    run_model(used, tm, seed=22, config=pushed)
    again = run_model(used, tm, seed=21, config=cfg)
    assert again.outcome == fresh.outcome and again.duration_s == fresh.duration_s
    np.testing.assert_array_equal(again.phase_mean, fresh.phase_mean)
    np.testing.assert_array_equal(again.bracket, fresh.bracket)


def test_a_second_evaluation_in_one_process_uses_the_new_model(
    demo_file: Path, tmp_path: Path
) -> None:
    cfg = _config(demo_file, disturbance="none", n_basis=8)
    first = evaluate(cfg, tmp_path, progress=False)["trials"][0]
    second = evaluate(replace(cfg, n_basis=5), tmp_path, progress=False)["trials"][0]
    tm = load_model(tmp_path / "models" / "enbip.npz")  # the second model, read directly
    assert tm.model.spec.n_basis == 5
    direct = run_model(_world(), tm, seed=second["seed"], config=RolloutConfig(policy_hz=POLICY_HZ))
    _, phase = _trace(second)
    np.testing.assert_allclose(direct.phase_mean[::KEEP], phase, rtol=0, atol=PHASE_TOL)
    assert first["phase_mean"] != second["phase_mean"]


def test_a_push_armed_in_the_app_is_the_episode_s_over_pegs_push(demo_file: Path) -> None:
    """A run started with a push armed for the pegs (the page's Monitor, ``server.armed_push``)
    is the episode with ``PushSpec(t_start=0, trigger="over_pegs")`` in its plan, which is what
    ``bimanual eval --push-trigger over_pegs`` runs: the push starts at the same policy step and
    the two runs are the same run (armed before the run starts, its checks fall on the run's
    policy steps from then on)."""
    from learning.registry import train
    from server.session import Session
    from server.settings import SessionConfig
    from sim.dataset import load_demos
    from sim.scene import SceneConfig

    tm = train("enbip", list(load_demos(demo_file)), observe=["joints", "ft"])
    push = PushSpec(target="ur5_gripper", magnitude_n=3.0, t_start=0.0, t_end=2.0,
                    trigger="over_pegs")  # fmt: skip
    seed = 8

    def run(armed: bool) -> tuple[Session, object]:
        session = Session(SessionConfig(scene=SceneConfig(scene="single"), policy_hz=POLICY_HZ))
        ended: list[object] = []
        session.on_run_end.append(lambda _id, result: ended.append(result))
        session.reset(seed=seed)
        settings = session.config.run.for_model(
            demo_durations=tm.demo_durations, teleoperated=tm.teleoperated
        )
        if armed:  # the page's push form, "when over the pegs", then ▶ Run
            session.push(push.target, force_n=push.magnitude_n, duration_s=push.duration_s,
                         trigger="over_pegs")  # fmt: skip
        session.advance(7)  # armed 7 ticks before the run: checks must move to its steps
        plan = Disturbances() if armed else Disturbances(pushes=(push,))
        session.start_run(tm.make_policy(seed=seed), run_id=1, model_id=1, settings=settings,
                          disturbances=plan, seed=seed)  # fmt: skip
        t0 = session.world.time
        for _ in range(20_000):
            if ended:
                break
            session.advance(25)
        (result,) = ended
        return session, (t0, result)

    app, (t0_app, in_app) = run(armed=True)
    _, (t0_eval, in_eval) = run(armed=False)
    (started,) = in_eval.push_started_t  # type: ignore[attr-defined]
    assert started is not None and started > 1.0  # the push met the descent, not the start
    assert app.teleop.armed.started_t == pytest.approx(t0_app + started, abs=1e-9)
    assert t0_app == t0_eval
    assert in_app.outcome == in_eval.outcome  # type: ignore[attr-defined]
    np.testing.assert_array_equal(in_app.phase_mean, in_eval.phase_mean)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(in_app.bracket, in_eval.bracket)  # type: ignore[attr-defined]
