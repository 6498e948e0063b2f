"""World API: pick-up, input modes, sensing, disturbances, divergence recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.admittance import SINGLE_ARM_PARAMS
from sim.bracket import FIXTURE_HEIGHT_M
from sim.ik import quat_to_mat
from sim.planner import APPROACH_LIFT_M, reset_world
from sim.scene import SceneConfig
from sim.world import Observation, World, WorldError


@pytest.fixture(scope="module")
def world() -> World:
    return World(SceneConfig(scene="bimanual"))


@pytest.fixture(scope="module")
def single() -> World:
    return World(SceneConfig(scene="single", tolerance_mm=1.0))


def test_reset_picks_up_the_bracket_quickly(world: World) -> None:
    reset_world(world, seed=3)
    assert world.grasped and world.mode == "idle"
    assert world.time <= 2.0  # pick-up is short in sim time
    b = world.bracket_pose()
    assert b[2] == pytest.approx(0.004 + APPROACH_LIFT_M, abs=0.01)
    assert abs(b[3]) > 0.999  # level
    assert "reset (seed=3" in (world.last_reset_reason or "")


def test_the_caller_drives_the_pick_up(single: World) -> None:
    calls: list[tuple[float, bool]] = []
    heard: list[tuple[str, int]] = []
    single.on_reset.append(lambda reason: heard.append((reason, len(calls))))
    try:
        single.reset(seed=1)  # the world alone plans nothing: bracket on the table, released
        assert not single.grasped and single.bracket_pose()[2] < 0.01
        single.reset(seed=1, pick_up=lambda w: calls.append((w.time, w.grasped)))
        assert calls == [(0.0, False)]  # after the state reset, before the listeners
        assert heard == [("reset (seed=1, pick_up=False)", 0), ("reset (seed=1, pick_up=True)", 1)]
        with pytest.raises(WorldError, match=r"reset_world\(world, seed, pick_up=True\)"):
            single.reset(seed=1, pick_up=True)  # type: ignore[arg-type]  # the old flag
    finally:
        single.on_reset.pop()


def test_start_pose_is_randomised_within_margin_and_seeded() -> None:
    w = World(SceneConfig(scene="single", start_margin_m=0.03))
    starts = []
    for seed in range(6):
        w.reset(seed=seed)
        starts.append(w.bracket_pose()[:2] - np.asarray(w.scene.layout.start_xy))
    starts = np.array(starts)
    assert np.all(np.abs(starts) <= 0.03) and np.std(starts[:, 0]) > 0.005
    w.reset(seed=2)
    np.testing.assert_array_equal(w.bracket_pose()[:2] - w.scene.layout.start_xy, starts[2])


def test_observation_shapes(world: World) -> None:
    reset_world(world, seed=0)
    o = world.observe()
    assert isinstance(o, Observation)
    n = len(world.arms)
    assert o.q.shape == o.dq.shape == o.wrench.shape == o.wrench_w.shape == (n, 6)
    assert o.tcp.shape == o.ref.shape == (n, 7) and o.bracket.shape == (7,)
    assert o.twist_cmd.shape == o.user_wrench.shape == (6,)
    assert math.isnan(o.phase_gt) and o.grasped


def test_held_bracket_reads_small_compensated_wrench(world: World) -> None:
    reset_world(world, seed=0)
    world.step(100)
    w = world.observe().wrench_w
    assert np.all(np.abs(w[:, 2]) < 1.5)  # payload (gripper + half bracket) removed [N]


def test_sensor_wrench_equals_push_rotated_into_sensor_frame(single: World) -> None:
    """A free gripper pushed by a known world force: the sensor sees it, in its own frame."""
    single.reset(seed=0)
    f_w = np.array([3.0, -2.0, 4.0])
    single.add_push("ur5_gripper", f_w, single.time, single.time + 5.0)
    T0 = single.tcp_poses()
    single.step(1000)
    o = single.observe()
    np.testing.assert_allclose(o.wrench_w[0, :3], f_w, atol=0.15)
    R_ws = quat_to_mat(o.tcp[0, 3:])  # sensor and TCP share an orientation
    np.testing.assert_allclose(o.wrench[0, :3], R_ws.T @ f_w, atol=0.15)
    # ...and the arm complies by about K⁻¹ f (admittance steady state).
    K = single.admittance.params[0].K[:3, :3]
    np.testing.assert_allclose(o.tcp[0, :3] - T0[0, :3], np.linalg.solve(K, f_w), atol=1.5e-3)


def test_space_mouse_twist_moves_bracket_in_its_frame(world: World) -> None:
    reset_world(world, seed=0)
    world.set_mode("space_mouse")
    b0 = world.bracket_pose()
    world.command_twist(np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]))
    world.step(500)  # 1 s at 5 cm/s
    world.command_twist(np.zeros(6))
    world.step(250)
    d = world.bracket_pose()[:3] - b0[:3]
    assert d[1] == pytest.approx(0.05, abs=0.008) and abs(d[0]) < 0.005 and abs(d[2]) < 0.005
    np.testing.assert_allclose(world.observe().twist_cmd, 0.0)


def test_kinesthetic_user_wrench_drags_the_bracket(world: World) -> None:
    reset_world(world, seed=0)
    world.set_mode("kinesthetic")
    b0 = world.bracket_pose()
    world.apply_user_wrench(np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]))
    world.step(300)
    o = world.observe()
    assert o.bracket[2] - b0[2] > 0.01
    assert o.wrench_w[:, 2].sum() > 3.0  # the human force shows up in the wrist sensors
    np.testing.assert_allclose(o.user_wrench[2], 10.0)


def test_kinesthetic_without_user_force_holds_still(world: World) -> None:
    reset_world(world, seed=0)
    world.set_mode("kinesthetic")
    world.step(100)
    b0 = world.bracket_pose()
    world.step(500)
    assert np.abs(world.bracket_pose()[:3] - b0[:3]).max() < 1e-3  # < 1 mm in 1 s
    o = world.observe()
    np.testing.assert_allclose(o.ref[:, :3], o.tcp[:, :3], atol=1e-3)  # references ≈ sensed


def _tilt_deg(q_now: np.ndarray, q_start: np.ndarray) -> float:
    """Angle between two bracket orientations [deg]."""
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(np.dot(q_now, q_start))))))


@pytest.mark.parametrize("scene", ["bimanual", "single"])
def test_untouched_kinesthetic_bracket_does_not_roll_or_creep(
    scene: str, world: World, single: World
) -> None:
    """Issue 11 bug 5: untouched, the bracket rolled ≈0.1°/s (3.2° in 30 s) and crept 2 mm in
    y; the tilt stayed after switching back to idle. 30 s of sim time, no user wrench."""
    w = world if scene == "bimanual" else single
    reset_world(w, seed=0)
    w.set_mode("kinesthetic")
    w.step(250)
    b0 = w.bracket_pose()
    w.step(round(30.0 / w.control_dt))
    b = w.bracket_pose()
    assert _tilt_deg(b[3:], b0[3:]) < 0.1
    assert np.abs(b[:3] - b0[:3]).max() < 0.3e-3
    w.set_mode("idle")
    w.step(round(2.0 / w.control_dt))
    assert _tilt_deg(w.bracket_pose()[3:], b0[3:]) < 0.1


def test_kinesthetic_small_user_torque_still_rotates(world: World) -> None:
    """The wrench deadband that stops the drift leaves a deliberate twist working."""
    reset_world(world, seed=0)
    world.set_mode("kinesthetic")
    q0 = world.bracket_pose()[3:]
    world.apply_user_wrench(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3]))
    world.step(500)
    assert _tilt_deg(world.bracket_pose()[3:], q0) > 0.5  # 0.74° before the deadband


def test_set_references_moves_tcps(world: World) -> None:
    reset_world(world, seed=0)
    world.set_mode("policy")
    ref = world.observe().ref
    ref[:, 2] += 0.03
    world.set_references(ref)
    world.step(750)
    np.testing.assert_allclose(world.observe().tcp[:, :3], ref[:, :3], atol=2e-3)


def test_bad_commands_raise_clear_errors(world: World) -> None:
    with pytest.raises(WorldError, match=r"expected reference poses of shape \(2, 7\), got \(7,\)"):
        world.set_references(np.zeros(7))
    with pytest.raises(WorldError, match="expected finite twist"):
        world.command_twist(np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(WorldError, match="expected mode in"):
        world.set_mode("teleport")  # type: ignore[arg-type]
    with pytest.raises(WorldError, match="expected push target in"):
        world.add_push("elbow", np.zeros(3), 0.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(WorldError, match="expected non-zero quaternions"):
        world.set_bracket_reference(np.zeros(7))


def test_push_displaces_then_recovers(world: World) -> None:
    reset_world(world, seed=0)
    world.set_mode("policy")
    b0 = world.bracket_pose()
    world.add_push("bracket", np.array([0.0, 4.0, 0.0]), world.time + 0.1, world.time + 1.1)
    world.step(500)
    assert world.bracket_pose()[1] - b0[1] > 0.001
    world.step(1000)
    assert abs(world.bracket_pose()[1] - b0[1]) < 0.001


def test_nan_divergence_resets_with_reason_and_callbacks(world: World) -> None:
    reset_world(world, seed=0)
    seen: list[str] = []
    world.on_reset.append(seen.append)
    try:
        world.data.qvel[3] = np.nan
        world.step(5)
    finally:
        world.on_reset.remove(seen.append)
    assert world.last_reset_reason is not None and world.last_reset_reason.startswith("diverged")
    assert seen == [world.last_reset_reason]
    assert np.all(np.isfinite(world.data.qpos)) and not world.grasped


def test_velocity_blowup_and_internal_errors_never_escape(world: World) -> None:
    reset_world(world, seed=0)
    world.data.qvel[0] = 1e4
    world.step(1)
    assert "|qvel|" in (world.last_reset_reason or "")
    reset_world(world, seed=0)

    def broken(*_: object, **__: object) -> None:
        raise RuntimeError("boom")

    world.ik.step_unchecked = broken  # type: ignore[method-assign]
    try:
        world.step(3)
    finally:
        del world.ik.step_unchecked
    assert world.last_reset_reason is not None
    assert world.last_reset_reason.startswith("error: RuntimeError: boom")


def test_release_drops_the_weld(world: World) -> None:
    reset_world(world, seed=0)
    world.release()
    world.step(400)
    assert not world.grasped and world.grippers.is_open()
    assert world.bracket_pose()[2] < 0.02  # fell back to the table
    assert not world.success()  # released, but not on the pegs


def test_same_seed_same_trajectory_regardless_of_history(world: World) -> None:
    reset_world(world, seed=1)
    reset_world(world, seed=4)
    world.step(50)
    other = World(SceneConfig(scene="bimanual"))
    reset_world(other, seed=4)
    other.step(50)
    np.testing.assert_array_equal(world.data.qpos, other.data.qpos)


def test_joint_targets_track_the_commanded_pose_while_moving(world: World) -> None:
    """Resolved-rate ticks between full DLS steps keep FK(q_cmd) on the admittance pose."""
    from sim.ik import DifferentialIK, pose_error

    reset_world(world, seed=0)
    s = world.scene
    fk = DifferentialIK(world.model, s.tcp_site, s.qpos_adr, s.dof_adr)
    world.set_mode("space_mouse")
    world.command_twist(np.array([0.08, -0.05, 0.04, 0.2, 0.1, -0.3]))
    worst = 0.0
    for _ in range(25):
        world.step(7)  # lands on ticks between refreshes, too
        e = pose_error(world.admittance.pose, fk.forward(world.joint_targets()))
        worst = max(worst, float(np.abs(e).max()))
    assert worst < 1e-4  # [m] / [rad]


TWIST_LAG_BUDGET_S = 0.010
"""Sim time allowed from a twist step to 0.1 mm of bracket motion. At 0.1 m/s the reference
itself needs 1 ms for 0.1 mm, the tick order adds one 2 ms control period; 10 ms leaves the
~16 ms server share inside the 30 ms end-to-end p95 target (it was 64 ms with ṗ_d = 0)."""


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_twist_step_moves_bracket_within_budget(world: World, axis: int) -> None:
    reset_world(world, seed=0)
    world.set_mode("space_mouse")
    world.step(100)
    b0 = world.bracket_pose()
    twist = np.zeros(6)
    twist[axis] = -0.1  # [m/s], bracket frame
    direction = quat_to_mat(b0[3:]) @ twist[:3] / 0.1
    world.command_twist(twist)
    ticks = round(TWIST_LAG_BUDGET_S / world.control_dt)
    world.step(ticks)
    d = world.bracket_pose()[:3] - b0[:3]
    assert d @ direction >= 1e-4  # [m] along the command
    assert np.linalg.norm(d - (d @ direction) * direction) < 0.5 * (d @ direction)
    world.command_twist(np.zeros(6))
    world.step(250)  # and it stops: no runaway after the feed-forward ends
    moved = world.bracket_pose()[:3] - b0[:3]
    world.step(100)
    assert np.linalg.norm(world.bracket_pose()[:3] - b0[:3] - moved) < 2e-4


def test_reset_is_history_free_in_full_state() -> None:
    """reset(3) → (use) → reset(7) → (use) → reset(3) equals a fresh world's reset(3)."""
    import mujoco

    def state(w: World) -> np.ndarray:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        s = np.empty(mujoco.mj_stateSize(w.model, spec))
        mujoco.mj_getState(w.model, w.data, s, spec)
        return s

    used = World(SceneConfig(scene="single"))
    reset_world(used, 3)
    used.set_mode("space_mouse")
    used.command_twist(np.array([0.05, -0.02, 0.01, 0.1, 0.0, 0.3]))
    used.step(200)
    used.add_push("ur5_gripper", np.array([2.0, 1.0, 0.0]), used.time, used.time + 0.2)
    used.set_mode("kinesthetic")
    used.step(150)
    reset_world(used, 7)
    used.set_mode("policy")
    used.step(100)
    reset_world(used, 3)
    fresh = World(SceneConfig(scene="single"))
    reset_world(fresh, 3)
    np.testing.assert_array_equal(state(used), state(fresh))
    for w in (used, fresh):
        w.set_mode("policy")
        w.step(200)
    np.testing.assert_array_equal(state(used), state(fresh))
    np.testing.assert_array_equal(used.joint_targets(), fresh.joint_targets())


def test_single_arm_is_laterally_compliant_and_vertically_stiff(single: World) -> None:
    """The paper's push (1.75 N) on the gripper moves it centimetres sideways, not down."""
    K = SINGLE_ARM_PARAMS["ur5"].K.diagonal()
    assert K[0] == K[1] < 0.1 * K[2]
    assert np.allclose(single.admittance.params[0].K, SINGLE_ARM_PARAMS["ur5"].K)
    reset_world(single, seed=0)
    single.set_mode("policy")
    b0 = single.bracket_pose()
    f = np.array([0.0, 1.75, -1.75])  # [N]
    single.add_push("ur5_gripper", f, single.time, single.time + 3.0)
    single.step(1000)
    d = single.bracket_pose()[:3] - b0[:3]
    assert d[1] > 0.015  # centimetres: ≈ K_xy⁻¹ f = 1.75 N / 80 N/m ≈ 2.2 cm
    assert d[1] == pytest.approx(f[1] / K[1], rel=0.25)
    assert abs(d[2]) < 0.003  # vertical stiffness ≈ 1200 N/m
    single.step(1500)
    assert np.linalg.norm(single.bracket_pose()[:3] - b0[:3]) < 2e-3


def test_disabled_obstruction_is_parked_out_of_sight(world: World) -> None:
    mocap = world.scene.obstruction_mocap
    world.set_obstruction(True)
    assert world.data.mocap_pos[mocap][2] > FIXTURE_HEIGHT_M - 1e-9
    world.set_obstruction(False)
    world.reset(seed=0)
    assert world.data.mocap_pos[mocap][2] < -10.0  # [m], far below the floor
