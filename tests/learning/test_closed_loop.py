"""Closed loop in the simulator: insertion, phase hold under obstruction, evaluation harness."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from learning.episode import EpisodeSettings
from learning.evaluate import EvalConfig, evaluate, push_magnitudes
from learning.registry import TrainedModel, train
from learning.rollout import RolloutConfig, run_model
from sim.disturbance import Disturbances, ObstructionSpec, PushSpec, push_force_w
from sim.planner import reset_world
from tests.learning.conftest import scripted_demo_file

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five short scripted single-arm demos on the 1 mm bracket (as the paper trains)."""
    return scripted_demo_file(tmp_path_factory, n=5, duration_s=7.0)


@pytest.fixture(scope="module")
def enbip(demo_file: Path) -> TrainedModel:
    from sim.dataset import load_demos

    return train("enbip", list(load_demos(demo_file)), observe=["joints", "ft"])


@pytest.fixture(scope="module")
def world():
    from sim.scene import SceneConfig
    from sim.world import World

    return World(SceneConfig(scene="single", tolerance_mm=5.0))


def test_enbip_inserts_the_bracket_in_closed_loop(enbip: TrainedModel, world) -> None:
    r = run_model(world, enbip, seed=7)
    assert r.outcome == "success" and r.success and world.success() and r.inserted
    assert not world.reference_feedforward  # scripted demos: static targets, restored at the end
    assert r.phase_mean[-1] >= 0.98
    # the phase tracks the demonstrations' speed
    T = float(np.mean(enbip.model.durations))
    assert 0.6 * T < r.release_t < 1.6 * T
    assert np.all(np.diff(r.phase_mean) > -0.01)  # no jumps backwards without a disturbance


def test_phase_holds_while_obstructed_and_moves_on_once_free(enbip: TrainedModel, world) -> None:
    t_off = 9.0
    cfg = RolloutConfig(
        disturbances=Disturbances(obstruction=ObstructionSpec(t_on=0.0, t_off=t_off))
    )
    r = run_model(world, enbip, seed=3, config=cfg)
    z = r.bracket[:, 2]
    before = r.t < t_off
    # stuck: the bracket stops on the block well above the seat, while the obstruction is there
    stuck = before & (np.abs(z - z[before][-1]) < 5e-4)
    t_stuck = r.t[stuck][0]
    assert t_stuck < t_off - 1.5
    held = r.phase_mean[stuck & (r.t > t_stuck + 0.5)]
    # no progress while stuck: the tracking hold lets the phase creep at s·φ̇ with s ≈ 0.02
    # (+0.014 in these 5 s); a clock would gain > 0.8
    assert held.max() < held[0] + 0.03
    assert held.min() > held[0] - 0.05 and held.max() < 0.95  # held, far from the release
    assert r.outcome == "success" and r.release_t > t_off
    assert not world.obstruction


def test_push_is_backwards_and_its_magnitude_has_the_papers_distribution(world) -> None:
    reset_world(world, 0)
    f = push_force_w(world, 2.0, "backwards")
    L = world.scene.layout
    back = np.subtract(world.bracket_pose()[:2], L.fixture_xy)
    assert np.linalg.norm(f) == pytest.approx(2.0) and f[2] == 0.0
    assert np.dot(f[:2], back) > 0.999 * 2.0 * np.linalg.norm(back)
    m = push_magnitudes(EvalConfig(trials=20_000, seed=1, disturbance="push"))
    assert m.mean() == pytest.approx(1.75, abs=0.02)
    assert m.var() == pytest.approx(0.5, rel=0.05)  # 0.5 is the variance [N²], not the std


def test_evaluation_harness_writes_results_table_and_figures(demo_file: Path, tmp_path) -> None:
    episode = EpisodeSettings(timeout_s=15.0)
    cfg = EvalConfig(scene="single", models=("enbip", "promp"), trials=1, seed=0, workers=1,
                     train_path=str(demo_file), episode=episode, disturbance="push",
                     push_trigger="over_pegs", push_start_s=1.0, push_end_s=2.0,
                     policy_overrides={"ensemble_size": 40})  # fmt: skip
    res = evaluate(cfg, tmp_path, progress=False)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["summary"] == res["summary"]
    # the settings the policies ran with: the trained models' own, the override replacing one
    ran = saved["policy_settings"]["enbip"]
    assert ran["ensemble_size"] == 40 and ran["reference_lead_s"] == 2.0
    assert saved["policy_settings"]["promp"]["noise_scale"] == 1000.0
    # the push waited for the bracket to arrive over the pegs (the approach takes seconds)
    assert all(r["push_t"] is not None and r["push_t"] > 2.0 for r in saved["trials"])
    assert {r["model"] for r in saved["trials"]} == {"enbip", "promp"}
    assert res["summary"]["enbip"]["n"] == 1
    rows = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert rows[0].startswith("model,trial,seed,outcome,success") and len(rows) == 3
    assert "push_t" in rows[0].split(",")
    assert (tmp_path / "phase_enbip.png").stat().st_size > 1000
    assert (tmp_path / "models" / "enbip.npz").is_file()


def test_push_holds_enbip_phase_back_while_a_clock_runs_on(
    demo_file: Path, enbip: TrainedModel, world
) -> None:
    """A backwards push over the end of the approach (φ ≈ 0.55, as the paper's 4.5–7.5 s is in
    9 s demos; these demos take 5.5 s): EnBIP's phase holds and the run inserts, ProMP's clock
    runs on and it descends displaced."""
    from sim.dataset import load_demos

    promp = train("promp", list(load_demos(demo_file)), observe=["joints", "ft"])
    push = PushSpec(magnitude_n=2.5, t_start=3.0, t_end=6.0)
    cfg = RolloutConfig(disturbances=Disturbances(pushes=(push,)))
    seed = 1
    rs = {m.kind: run_model(world, m, seed=seed, config=cfg) for m in (enbip, promp)}
    gain = {k: np.subtract(*np.interp([6.0, 3.0], r.t, r.phase_mean)) for k, r in rs.items()}
    assert gain["promp"] > 0.35  # the fixed clock: 3 s of a 5.5 s task
    # held back while displaced: 0.12 against 0.49 undisturbed in the same 3 s (without the
    # tracking hold 0.39, and it releases unseated)
    assert gain["enbip"] < 0.15
    assert rs["enbip"].outcome == "success"
    assert rs["promp"].outcome != "success"


def test_tracking_hold_keeps_a_push_in_a_dwell_from_reading_as_progress(world) -> None:
    """Demos that stop above the pegs (sequential profile: the joints do not change with phase
    there) and a push in that dwell: the paper's filter reads the displaced arm and its F/T as
    progress, descends displaced and jams; holding the phase while the tool is further from its
    reference than the demos ever were keeps it back, and the run inserts once the push ends."""
    from sim.cli import GenerateConfig, generate_demos

    demos, _ = generate_demos(
        GenerateConfig(scene="single", tolerance_mm=1.0, n=5, seed=0, duration_s=7.0,
                       approach_end=0.7, descent_start=0.7)
    )  # fmt: skip
    tm = train("enbip", demos, observe=["joints", "ft"])
    push = PushSpec(magnitude_n=1.75, t_start=4.0, t_end=6.0)
    cfg = RolloutConfig(disturbances=Disturbances(pushes=(push,)))
    rs = {hold: run_model(world, tm, seed=1, config=cfg, overrides={"tracking_hold": hold})
          for hold in (True, False)}  # fmt: skip
    gain = {k: np.subtract(*np.interp([6.0, 4.0], r.t, r.phase_mean)) for k, r in rs.items()}
    assert rs[True].outcome == "success" and gain[True] < 0.06
    assert rs[False].outcome != "success" and gain[False] > 0.1


def test_push_sweep_moves_the_window_and_the_clock_passes_each_window_on_time(
    demo_file: Path, tmp_path
) -> None:
    from learning.sweep import push_sweep

    cfg = EvalConfig(scene="single", models=("promp",), trials=1, seed=0, train_path=str(demo_file),
                     disturbance="push", push_start_s=1.0, push_end_s=2.0, workers=1)  # fmt: skip
    res = push_sweep(cfg, [1.0, 3.0], tmp_path)
    assert [(w["start_s"], w["end_s"]) for w in res["windows"]] == [(1.0, 2.0), (3.0, 4.0)]
    for w in res["windows"]:
        rec = json.loads((tmp_path / f"push_{w['start_s']:g}s" / "results.json").read_text())
        assert rec["config"]["push_start_s"] == w["start_s"]
        assert rec["config"]["push_end_s"] == w["end_s"]
    assert (tmp_path / "sweep.md").read_text().count("\n") == 4
