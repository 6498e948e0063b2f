"""Recorder sampling logic against a small fake world (a real MuJoCo model, fake observations)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim.dataset import actions_to_deltas, load_demos, save_demos, state_qpos
from sim.observation import Observation
from sim.planner import reset_world
from sim.recorder import Recorder, RecorderStateError

_XML = """
<mujoco><option timestep="0.002"/>
  <worldbody><body><freejoint/><geom size="0.1"/></body></worldbody>
</mujoco>
"""


class FakeWorld:
    """Advances a falling ball at ``control_dt``; references move on a known curve."""

    arms = ("ur5", "ur10")

    def __init__(self, control_dt: float = 0.002) -> None:
        self.model = mujoco.MjModel.from_xml_string(_XML)
        self.model.opt.timestep = control_dt
        self.data = mujoco.MjData(self.model)
        self.on_reset: list[Callable[[str], None]] = []
        self.mode = "scripted"
        self.n_observe = 0

    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def reset(self, reason: str) -> None:
        mujoco.mj_resetData(self.model, self.data)
        for cb in self.on_reset:
            cb(reason)

    def ref(self) -> np.ndarray:
        t = self.time
        pose = np.array([0.3 * np.sin(t), 0.1 * t, 0.5, 1.0, 0.0, 0.0, 0.0])
        return np.stack([pose, pose + 0.2])

    def observe(self) -> Observation:
        self.n_observe += 1
        t = self.time
        q = np.full((2, 6), t)
        return Observation.of(
            t=t, mode=self.mode, grasped=True, q=q, dq=np.ones((2, 6)),
            wrench=np.zeros((2, 6)), tcp=self.ref(), ref=self.ref(),
            bracket=np.array([0.0, 0.0, t, 1.0, 0.0, 0.0, 0.0]),
            twist_cmd=np.zeros(6), user_wrench=np.zeros(6), phase_gt=min(t, 1.0),
        )  # fmt: skip

    def success(self) -> bool:
        return self.time > 0.5

    def inserted(self) -> bool:
        return self.time > 0.4


def run(world: FakeWorld, recorder: Recorder, seconds: float, ticks_per_call: int = 1) -> int:
    """Step and tick for ``seconds`` of sim time; returns how many ticks sampled."""
    sampled = 0
    while world.time < seconds - 1e-9:
        world.step(ticks_per_call)
        sampled += recorder.tick()
    return sampled


def test_samples_at_exact_sim_times_when_control_rate_is_a_multiple() -> None:
    world = FakeWorld(control_dt=0.002)  # 500 Hz
    rec = Recorder(world, rate_hz=100.0)
    rec.start(operator="tester")
    run(world, rec, 1.0)
    assert rec.n_samples == 101
    demo = rec.stop()
    t = demo.obs["time"][:, 0].astype(np.float64)
    np.testing.assert_allclose(t, np.arange(101) / 100.0, atol=1e-6)
    assert rec.duration == pytest.approx(1.0, abs=1e-6)
    assert world.n_observe == 101  # the world is only observed when a sample is due


def test_non_multiple_control_rate_samples_at_first_tick_after_each_due_time() -> None:
    dt = 1.0 / 300.0
    world = FakeWorld(control_dt=dt)
    rec = Recorder(world, rate_hz=100.0)
    world.step(17)  # recording need not start at t = 0
    t0 = world.time
    rec.start()
    run(world, rec, t0 + 2.0)
    t = rec.stop().obs["time"][:, 0].astype(np.float64)
    k = np.arange(len(t))
    assert len(t) == 201
    assert np.all(t >= k / 100.0 - 1e-6)
    assert np.all(t - k / 100.0 < dt + 1e-6)


def test_big_steps_between_ticks_never_sample_faster_than_the_rate() -> None:
    world = FakeWorld(control_dt=0.002)
    rec = Recorder(world, rate_hz=100.0)
    rec.start()
    sampled = run(world, rec, 1.0, ticks_per_call=7)  # 14 ms per call > 10 ms period
    t = rec.stop().obs["time"][:, 0]
    assert sampled == len(t) - 1
    assert np.all(np.diff(t) >= 0.01 - 1e-6)
    assert len(t) == 1 + int(np.ceil(1.0 / 0.014))  # every call had a due sample


def test_demo_content_round_trips_and_actions_map_back(tmp_path: Path) -> None:
    world = FakeWorld()
    rec = Recorder(world, rate_hz=50.0)
    rec.start(operator="alice", seed=3)
    run(world, rec, 0.3)
    world.mode = "space_mouse"
    run(world, rec, 0.6)
    demo = rec.stop()
    demo.validate()
    assert demo.attrs["mode"] == "scripted" and demo.attrs["operator"] == "alice"
    assert demo.attrs["mode_changes"] == [
        [0.0, "scripted"],
        [pytest.approx(0.32), "space_mouse"],
    ]  # seen at next sample
    assert demo.attrs["success"] is True and demo.attrs["inserted"] is True
    assert demo.attrs["seed"] == 3 and demo.attrs["rate_hz"] == 50.0
    assert demo.obs["joint_pos"].shape == (31, 12) and demo.obs["ref_pose"].shape == (31, 14)
    np.testing.assert_allclose(demo.obs["joint_pos"][:, 0], demo.obs["time"][:, 0], atol=1e-6)
    np.testing.assert_allclose(demo.obs["phase"][:, 0], demo.obs["time"][:, 0], atol=1e-6)
    deltas = actions_to_deltas(
        demo.actions, demo.attrs["action_scale"], demo.attrs["action_offset"]
    )
    ref = demo.obs["ref_pose"].astype(np.float64)
    np.testing.assert_allclose(ref[0] + np.cumsum(deltas, axis=0)[:-1], ref[1:], atol=1e-6)
    qpos = state_qpos(demo)
    assert qpos.shape == (31, 7)
    np.testing.assert_allclose(demo.states[:, 0], demo.obs["time"][:, 0], atol=1e-6)
    loaded = load_demos(save_demos(tmp_path / "rec.hdf5", [demo]))[0]
    np.testing.assert_array_equal(loaded.states, demo.states)
    assert loaded.attrs["mode_changes"] == demo.attrs["mode_changes"]


def test_world_reset_discards_the_recording_and_stop_says_why() -> None:
    world = FakeWorld()
    rec = Recorder(world)
    rec.start()
    run(world, rec, 0.1)
    world.reset("diverged: NaN in qacc at t=0.100 s")
    assert not rec.recording and rec.n_samples == 0
    assert rec.tick() is False
    with pytest.raises(
        RecorderStateError,
        match=r"without a recording in progress \(last one discarded: world reset: diverged: NaN",
    ):
        rec.stop()
    rec.start()  # usable again
    run(world, rec, 0.05)
    assert rec.stop().n_samples == 6


def test_state_errors_and_bad_rate() -> None:
    world = FakeWorld()
    with pytest.raises(ValueError, match=r"rate_hz must be a positive finite number \[Hz\], got 0"):
        Recorder(world, rate_hz=0)
    rec = Recorder(world)
    with pytest.raises(
        RecorderStateError, match=r"^stop\(\) called without a recording in progress$"
    ):
        rec.stop()
    assert rec.tick() is False and rec.discard() is False
    rec.start()
    with pytest.raises(RecorderStateError, match=r"start\(\) called while already recording"):
        rec.start()
    assert rec.discard() is True and rec.n_samples == 0 and rec.duration == 0.0
    rec.close()
    assert world.on_reset == []


def test_real_world_space_mouse_recording_and_reset() -> None:
    from sim.scene import SceneConfig
    from sim.world import World

    world = World(SceneConfig(scene="single"))
    reset_world(world, 0)
    world.set_mode("space_mouse")
    rec = Recorder(world)
    rec.start(operator="tester")
    world.command_twist(np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]))  # 2 cm/s along bracket x
    for _ in range(250):  # 0.5 s at 500 Hz
        world.step(1)
        rec.tick()
    demo = rec.stop()
    assert demo.n_samples == 51 and demo.attrs["mode"] == "space_mouse"
    assert demo.obs["joint_pos"].shape == (51, 6) and demo.obs["ref_pose"].shape == (51, 7)
    np.testing.assert_array_equal(demo.obs["twist_cmd"][1:, 0], np.float32(0.02))
    assert np.all(np.isnan(demo.obs["phase"]))  # no ground-truth phase for human demos
    ref_x = demo.obs["ref_pose"][:, 0].astype(np.float64)
    assert ref_x[-1] - ref_x[0] == pytest.approx(0.01, abs=1e-3)  # reference integrates twist
    assert demo.attrs["success"] is False and demo.attrs["nq"] == world.model.nq
    np.testing.assert_allclose(state_qpos(demo)[-1], world.data.qpos, atol=1e-12)
    rec.start()
    world.reset(1)
    assert not rec.recording
    assert rec.last_discard_reason == "world reset: reset (seed=1, pick_up=False)"


def test_demo_mode_is_the_dominant_teleop_mode_not_the_mode_at_start() -> None:
    """Issue 11 bug 1: a space-mouse demo started in idle was catalogued as "idle"."""
    world = FakeWorld()
    world.mode = "idle"
    rec = Recorder(world, rate_hz=50.0)
    rec.start()
    run(world, rec, 0.44)
    world.mode = "space_mouse"
    run(world, rec, 1.5)
    world.mode = "kinesthetic"  # a short kinesthetic touch does not win
    run(world, rec, 1.7)
    world.mode = "idle"  # idle, even the longest, is ignored while a teleop mode exists
    run(world, rec, 3.5)
    demo = rec.stop()
    assert demo.attrs["mode_changes"][:2] == [
        [0.0, "idle"],
        [pytest.approx(0.44, abs=0.03), "space_mouse"],
    ]
    assert demo.attrs["mode"] == "space_mouse"


def test_demo_mode_stays_idle_when_nothing_else_happened() -> None:
    world = FakeWorld()
    world.mode = "idle"
    rec = Recorder(world, rate_hz=50.0)
    rec.start()
    run(world, rec, 0.3)
    assert rec.stop().attrs["mode"] == "idle"
