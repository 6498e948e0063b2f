"""Differential IK: Jacobian vs finite differences, convergence, pose maths."""

from __future__ import annotations

import numpy as np
import pytest

from sim.ik import (
    DifferentialIK,
    IKError,
    pose_error,
    pose_inv,
    pose_mul,
    quat_exp,
    quat_log,
    quat_mul,
    quat_to_mat,
)
from sim.scene import SceneConfig, build_scene

Q_HOME = np.array([0.2, -1.7, 2.1, -2.0, -1.57, 1.7])


@pytest.fixture(scope="module")
def ik() -> DifferentialIK:
    s = build_scene(SceneConfig(scene="bimanual"))
    return DifferentialIK(s.model, s.tcp_site, s.qpos_adr, s.dof_adr)


def test_quaternion_exp_log_roundtrip() -> None:
    rng = np.random.default_rng(0)
    w = rng.uniform(-1.5, 1.5, size=(20, 3))
    np.testing.assert_allclose(quat_log(quat_exp(w)), w, atol=1e-12)
    R = quat_to_mat(quat_exp(w))
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (20, 1, 1)), atol=1e-12)


def test_pose_inverse_and_error() -> None:
    rng = np.random.default_rng(1)
    T = np.concatenate((rng.normal(size=(5, 3)), quat_exp(rng.normal(size=(5, 3)))), axis=1)
    I = pose_mul(T, pose_inv(T))
    np.testing.assert_allclose(I[:, :3], 0, atol=1e-12)
    np.testing.assert_allclose(np.abs(I[:, 3]), 1, atol=1e-12)
    np.testing.assert_allclose(pose_error(T, T), 0, atol=1e-12)
    dq = quat_exp(np.array([0.0, 0.0, 0.1]))
    T2 = T.copy()
    T2[:, 3:] = quat_mul(dq, T[:, 3:])  # rotate 0.1 rad about world z
    np.testing.assert_allclose(pose_error(T2, T)[:, 3:], np.tile([0, 0, 0.1], (5, 1)), atol=1e-12)


def test_jacobian_matches_finite_differences(ik: DifferentialIK) -> None:
    q = np.stack((Q_HOME, Q_HOME + 0.1))
    J = ik.jacobian(q)
    T0 = ik.forward(q)
    h = 1e-6
    for j in range(6):
        dq = np.zeros_like(q)
        dq[:, j] = h
        fd = pose_error(ik.forward(q + dq), T0) / h  # [dp, dθ] per unit joint motion
        np.testing.assert_allclose(J[:, :, j], fd, atol=2e-5)


def test_reaches_a_reachable_pose(ik: DifferentialIK) -> None:
    rng = np.random.default_rng(2)
    q_goal = np.stack((Q_HOME, Q_HOME)) + rng.uniform(-0.3, 0.3, size=(2, 6))
    T_goal = ik.forward(q_goal)
    q, err = ik.solve(np.stack((Q_HOME, Q_HOME)), T_goal, iterations=300, tol=1e-8)
    assert err < 1e-8
    np.testing.assert_allclose(pose_error(T_goal, ik.forward(q)), 0, atol=1e-7)


def test_step_is_bounded_and_moves_toward_target(ik: DifferentialIK) -> None:
    q0 = np.stack((Q_HOME, Q_HOME))
    T = ik.forward(q0)
    T[:, 0] += 0.2
    q1 = ik.step(q0, T)
    assert np.all(np.abs(q1 - q0) <= ik.params.max_step_rad + 1e-12)
    e0 = np.linalg.norm(pose_error(T, ik.forward(q0)), axis=1)
    e1 = np.linalg.norm(pose_error(T, ik.forward(q1)), axis=1)
    assert np.all(e1 < e0)


def test_bad_inputs_raise(ik: DifferentialIK) -> None:
    with pytest.raises(IKError, match=r"expected joint positions of shape \(2, 6\), got \(6,\)"):
        ik.forward(Q_HOME)
    T = ik.forward(np.stack((Q_HOME, Q_HOME)))
    T[0, 0] = np.nan
    with pytest.raises(IKError, match=r"expected finite target poses of shape \(2, 7\)"):
        ik.step(np.stack((Q_HOME, Q_HOME)), T)


def test_rate_step_follows_a_twist_to_first_order(ik: DifferentialIK) -> None:
    q0 = np.stack((Q_HOME, Q_HOME + 0.1))
    T0 = ik.forward(q0)
    ik.step(q0, T0)  # refreshes the pseudo-inverse at q0 (zero error: no motion)
    # J⁺J = I up to the DLS damping bias λ²/(σ² + λ²).
    np.testing.assert_allclose(
        ik.J_pinv @ ik.jacobian(q0), np.tile(np.eye(6), (2, 1, 1)), atol=1e-2
    )
    twist = np.array([[0.05, -0.02, 0.03, 0.1, -0.2, 0.05]] * 2)  # [m/s, rad/s]
    dt = 0.002
    q1 = ik.rate_step(q0, twist, dt)
    moved = pose_error(ik.forward(q1), T0)
    np.testing.assert_allclose(moved, twist * dt, atol=2e-6)  # O(dt²) residual


def test_ik_refuses_a_site_not_moved_by_its_arms_dofs() -> None:
    """The stacked-Jacobian solve needs each TCP to move only with its own arm's dofs."""
    s = build_scene(SceneConfig(scene="bimanual"))
    wrong = s.dof_adr.copy()
    wrong[0] = s.dof_adr[0] + 1  # each arm one dof off its own (still evenly spaced)
    wrong[1] = s.dof_adr[1] + 1
    with pytest.raises(IKError, match="moved by its arm's dofs"):
        DifferentialIK(s.model, s.tcp_site, s.qpos_adr, wrong)


def test_ik_step_matches_the_dls_formula_per_arm(ik: DifferentialIK) -> None:
    """The block-diagonal solve gives each arm its own Jᵀ (J Jᵀ + λ² I)⁻¹, the other arm's zero."""
    q0 = np.tile(Q_HOME, (2, 1))
    T = ik.forward(q0)
    T[:, 0] += 0.01
    ik.step(q0, T)
    J = ik.jacobian(q0)
    lam2 = ik.params.damping**2
    for i in range(2):
        expected = J[i].T @ np.linalg.inv(J[i] @ J[i].T + lam2 * np.eye(6))
        np.testing.assert_allclose(ik.J_pinv[i], expected, rtol=1e-9, atol=1e-12)
    off = ik.J_pinv_blk.copy()
    off[:6, :6] = off[6:, 6:] = 0.0
    np.testing.assert_array_equal(off, 0.0)


def test_cached_nominal_pregrasp_is_the_solve_and_a_copy() -> None:
    """The per-config cache of the nominal pre-grasp solve returns the solve's numbers, copied."""
    from sim.pregrasp import nominal_pregrasp_joints

    cfg = SceneConfig(scene="single", tolerance_mm=3.0)
    s = build_scene(cfg)
    ik = DifferentialIK(s.model, s.tcp_site, s.qpos_adr, s.dof_adr)
    solved = nominal_pregrasp_joints(ik, s.layout)
    first = nominal_pregrasp_joints(ik, s.layout, cache_key=cfg)
    first += 1.0  # the caller's copy
    np.testing.assert_array_equal(nominal_pregrasp_joints(ik, s.layout, cache_key=cfg), solved)
