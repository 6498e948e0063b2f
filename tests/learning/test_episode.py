"""The one policy episode: end conditions, outcome words, settings rules, scoped BLAS limit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from learning.episode import (
    OUTCOMES,
    Episode,
    EpisodeSettings,
    EpisodeSettingsError,
    run_timeout,
)
from learning.policy import PolicyOutput
from learning.rollout import RolloutConfig, run_policy
from sim.disturbance import Disturbances, ObstructionSpec, PushSpec
from sim.planner import reset_world


@dataclass
class ScriptedPhase:
    """Holds the world's current references and reports phase = rate × run time."""

    refs: np.ndarray
    rate: float = 0.5
    """Phase per second [1/s]; nan: a phase-less model."""
    fail_after: int | None = None
    calls: int = 0
    inputs: tuple[str, ...] = ("joint_pos[0]",)
    observed: tuple[str, ...] = ("joint_pos[0]",)
    reference_lead: float = math.nan
    """Reported reference phase − phase (nan: no reference phase)."""

    def reset(self, *, seed: int) -> None:
        self.calls = 0

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        self.calls += 1
        phase = self.rate * (self.calls - 1) * dt
        ctrl = self.refs.ravel().copy()
        if self.fail_after is not None and self.calls > self.fail_after:
            ctrl[0] = math.nan
        lead = self.reference_lead
        return PolicyOutput(control=ctrl, phase_mean=phase, phase_var=0.01,
                            reference_phase=phase + lead)  # fmt: skip


@pytest.fixture(scope="module")
def world():
    from sim.scene import SceneConfig
    from sim.world import World

    w = World(SceneConfig(scene="single", tolerance_mm=5.0))
    reset_world(w, 0)
    return w


def _run(world, policy, **settings) -> object:
    s = EpisodeSettings(reference_feedforward=False, **settings)
    return run_policy(world, policy, seed=0, config=RolloutConfig(episode=s))


def test_release_at_the_end_phase_then_the_outcome_after_settle(world) -> None:
    p = ScriptedPhase(world.observe().ref, rate=0.5)
    r = _run(world, p, release_phase=0.9, settle_s=0.3)
    # phase 0.5/s reaches 0.9 at 1.8 s: released there, the policy no longer queried
    assert r.release_t == pytest.approx(1.8, abs=1e-6)
    assert p.calls == 181 and len(r.t) == 181 and r.final_phase == pytest.approx(0.9)
    assert r.duration_s == pytest.approx(1.8 + 0.3, abs=1e-6)
    # held above the pegs and released: it drops next to them, not seated
    assert (r.outcome, r.success, r.inserted) == ("released_not_seated", False, False)
    assert not world.grasped and world.mode == "idle"


def test_timeout_and_phase_less_models(world) -> None:
    r = _run(world, ScriptedPhase(world.observe().ref, rate=math.nan), timeout_s=0.5)
    assert r.outcome == "timeout" and r.release_t is None and r.final_phase is None
    assert r.duration_s == pytest.approx(0.5, abs=1e-6) and world.grasped  # never released
    # a phase short of the release phase times out likewise
    r = _run(world, ScriptedPhase(world.observe().ref, rate=0.1), timeout_s=0.5)
    assert r.outcome == "timeout" and r.final_phase == pytest.approx(0.05)


def test_the_episode_reports_the_phase_the_control_was_read_at(world) -> None:
    reset_world(world, 0)
    s = EpisodeSettings(reference_feedforward=False, timeout_s=1.0)
    for lead, want in ((0.25, lambda p: p + 0.25), (math.nan, lambda p: None)):
        ep = Episode(world, ScriptedPhase(world.observe().ref, rate=0.3, reference_lead=lead),
                     seed=0, settings=s, policy_dt=0.05)  # fmt: skip
        assert ep.reference is None  # before the first query
        for _ in range(4):
            ep.step()
            world.step(round(0.05 / world.control_dt))
            p = ep.phase[0]
            assert p is not None and ep.reference == (
                None if want(p) is None else pytest.approx(want(p))
            )
        ep.interrupt("stopped", "test")


def test_malformed_controls_end_the_episode_as_policy_error(world) -> None:
    r = _run(world, ScriptedPhase(world.observe().ref, fail_after=5))
    assert r.outcome == "policy_error" and "finite" in r.detail and len(r.t) == 5
    assert world.mode == "idle"


def test_divergence_and_stop_are_reported_by_the_host(world) -> None:
    reset_world(world, 0)
    e = Episode(world, ScriptedPhase(world.observe().ref), seed=0, policy_dt=0.01,
                settings=EpisodeSettings(reference_feedforward=True))  # fmt: skip
    assert world.reference_feedforward and world.mode == "policy"
    assert e.step() is None
    world.step(5)
    r = e.interrupt("diverged", "diverged: NaN in qvel")
    assert (r.outcome, r.detail, r.inserted) == ("diverged", "diverged: NaN in qvel", False)
    assert e.step() is r and e.interrupt("stopped", "late") is r  # ended once
    assert not world.reference_feedforward  # restored: the world's own setting
    assert set(OUTCOMES) == {"success", "released_not_seated", "timeout", "diverged",
                             "policy_error", "stopped"}  # fmt: skip


def test_scheduled_disturbances_start_on_time_and_the_obstruction_is_removed(world) -> None:
    reset_world(world, 0)
    push = PushSpec(target="ur5_gripper", magnitude_n=3.0, t_start=0.2, t_end=0.4)
    plan = Disturbances(pushes=(push,), obstruction=ObstructionSpec(t_on=0.1, t_off=5.0))
    s = EpisodeSettings(reference_feedforward=False)
    policy = ScriptedPhase(world.observe().ref, rate=0.0)
    e = Episode(world, policy, seed=0, policy_dt=0.01, settings=s, disturbances=plan)
    seen = []
    for _ in range(30):
        assert e.step() is None
        seen.append((round(e.t, 3), world.obstruction, len(world.forces.pushes)))
        world.step(5)
    assert seen[9] == (0.09, False, 0) and seen[10] == (0.1, True, 0)
    assert seen[19] == (0.19, True, 0) and seen[20] == (0.2, True, 1)
    f = e.schedule.forces_w[0]
    assert f is not None and np.linalg.norm(f) == pytest.approx(3.0)
    r = e.interrupt("stopped", "test")
    assert not world.obstruction and r.push_forces_w[0] is f


def test_settings_are_checked_and_resolved_per_model() -> None:
    for bad in ({"timeout_s": 0.0}, {"settle_s": math.nan}, {"release_phase": 1.5}):
        with pytest.raises(EpisodeSettingsError):
            EpisodeSettings(**bad)
    s = EpisodeSettings(timeout_s=10.0)
    slow = s.for_model(demo_durations=np.array([3.0, 6.0]), teleoperated=False)
    assert slow.timeout_s == run_timeout(10.0, np.array([6.0])) == 15.0
    assert slow.reference_feedforward is False
    assert s.for_model(demo_durations=None, teleoperated=True).reference_feedforward is True
    assert s.for_model(demo_durations=None, teleoperated=None).reference_feedforward is True
    forced = EpisodeSettings(reference_feedforward=False)
    assert forced.for_model(demo_durations=None, teleoperated=True).reference_feedforward is False
    with pytest.raises(EpisodeSettingsError, match="for_model"):
        Episode(None, None, seed=0, settings=s, policy_dt=0.01)  # type: ignore[arg-type]


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_blas_is_single_threaded_only_while_an_episode_runs(world) -> None:
    from learning.enbip import EnBIP

    if not _blas_threads():
        pytest.skip("no BLAS seen by threadpoolctl")
    with threadpool_limits(limits=2, user_api="blas"):
        rng = np.random.default_rng(0)
        t = np.linspace(0, 1, 50)
        Ys = [np.c_[np.sin(t + rng.normal(0, 0.05)), t] for _ in range(4)]
        EnBIP.fit(Ys, dim_names=["a[0]", "b[0]"], n_basis=5, dt=0.02).filter(
            observed=["a[0]"], seed=0
        )  # constructs a PhaseEnKF
        assert set(_blas_threads()) == {2}
        reset_world(world, 0)
        e = Episode(world, ScriptedPhase(world.observe().ref), seed=0, policy_dt=0.01,
                    settings=EpisodeSettings(reference_feedforward=False))  # fmt: skip
        assert set(_blas_threads()) == {1}
        e.interrupt("stopped", "test")
        assert set(_blas_threads()) == {2}
