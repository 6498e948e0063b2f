"""Invariants of the admittance controller (paper eq. 8–9) and the wrench helpers."""

from __future__ import annotations

import numpy as np
import pytest

from sim.admittance import (
    DEFAULT_PARAMS,
    AdmittanceController,
    AdmittanceError,
    AdmittanceParams,
    payload_wrench_s,
    shift_wrench,
    wrench_to_world,
)
from sim.ik import quat_exp, quat_log, quat_mul, quat_to_mat

DT = 0.002
IDENTITY_POSE = np.array([[0.4, -0.1, 0.3, 1.0, 0.0, 0.0, 0.0]])


def _controller(params: AdmittanceParams) -> AdmittanceController:
    c = AdmittanceController([params], DT)
    c.reset(IDENTITY_POSE)
    return c


def _run(c: AdmittanceController, f: np.ndarray, seconds: float) -> np.ndarray:
    errors = []
    for _ in range(round(seconds / DT)):
        c.update(f[None])
        errors.append(c.error()[0].copy())
    return np.array(errors)


def test_constant_force_settles_at_K_inverse_f() -> None:
    params = DEFAULT_PARAMS["ur5"]
    c = _controller(params)
    f = np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.15])
    err = _run(c, f, 3.0)
    expected = np.linalg.solve(params.K, f)
    # Translation is exact; the rotation vector equals K⁻¹τ to first order in the angle.
    np.testing.assert_allclose(err[-1, :3], expected[:3], atol=1e-6)
    np.testing.assert_allclose(err[-1, 3:], expected[3:], rtol=1e-3, atol=1e-5)


def test_full_matrix_steady_state() -> None:
    K = np.diag([800.0, 1000.0, 1200.0, 20.0, 20.0, 20.0])
    K[0, 1] = K[1, 0] = 150.0
    M = np.diag([3.0] * 3 + [0.05] * 3)
    D = 2 * np.sqrt(K.diagonal() * M.diagonal()) * np.eye(6)
    c = _controller(AdmittanceParams(M=M, D=D, K=K))
    f = np.array([4.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    err = _run(c, f, 3.0)
    np.testing.assert_allclose(err[-1, :3], np.linalg.solve(K, f)[:3], atol=1e-6)


def test_zero_force_converges_to_reference() -> None:
    c = _controller(DEFAULT_PARAMS["ur10"])
    ref = IDENTITY_POSE.copy()
    ref[0, :3] += [0.03, -0.02, 0.01]
    ref[0, 3:] = quat_exp(np.array([0.1, -0.05, 0.2]))
    c.ref[:] = ref
    _run(c, np.zeros(6), 3.0)
    np.testing.assert_allclose(c.pose[0, :3], ref[0, :3], atol=1e-6)
    q_err = quat_log(quat_mul(c.pose[0, 3:], ref[0, 3:] * [1, -1, -1, -1]))
    assert np.linalg.norm(q_err) < 1e-5


@pytest.mark.parametrize("axis", [0, 2, 4])
def test_critical_damping_has_no_overshoot(axis: int) -> None:
    params = AdmittanceParams.critically_damped(mass=2.0, inertia=0.05, k_lin=900.0, k_rot=30.0)
    c = _controller(params)
    f = np.zeros(6)
    f[axis] = 4.0 if axis < 3 else 0.3
    err = _run(c, f, 2.0)[:, axis]
    target = f[axis] / params.K[axis, axis]
    assert err.max() <= target * (1 + 1e-9)
    assert np.all(np.diff(err) >= -1e-12)  # monotone rise, never overshooting
    # Release: decays back to zero from above, never crossing it.
    back = _run(c, np.zeros(6), 2.0)[:, axis]
    assert back.min() >= -1e-12


def test_underdamped_does_overshoot() -> None:
    """Control for the test above: with ζ = 0.2 the same step overshoots."""
    base = AdmittanceParams.critically_damped(mass=2.0, inertia=0.05, k_lin=900.0, k_rot=30.0)
    c = _controller(AdmittanceParams(M=base.M, D=0.2 * base.D, K=base.K))
    f = np.array([4.0, 0, 0, 0, 0, 0])
    err = _run(c, f, 2.0)[:, 0]
    assert err.max() > 1.2 * 4.0 / 900.0


def test_wrench_to_world_rotates_force_and_torque() -> None:
    R = quat_to_mat(quat_exp(np.array([0.0, 0.0, np.pi / 2])))[None]  # 90° about z
    w_s = np.array([[1.0, 0.0, 0.0, 0.0, 2.0, 0.0]])
    np.testing.assert_allclose(wrench_to_world(w_s, R), [[0, 1, 0, -2, 0, 0]], atol=1e-12)


def test_shift_wrench_moves_torque_reference_point() -> None:
    w = np.array([[0.0, 0.0, -10.0, 0.0, 0.0, 0.0]])
    # Force applied at p_from; about a point 0.1 m to −x the lever is +x × −z = +y·10·0.1.
    out = shift_wrench(w, np.array([[0.1, 0, 0]]), np.array([[0.0, 0, 0]]))
    np.testing.assert_allclose(out, [[0, 0, -10, 0, 1.0, 0]], atol=1e-12)


def test_payload_reading_matches_gravity() -> None:
    R = quat_to_mat(quat_exp(np.array([np.pi, 0.0, 0.0])))[None]  # sensor z points down
    w = payload_wrench_s(np.array([2.0]), np.array([[0.0, 0.0, 0.05]]), R)
    # The flange holds the payload up: +19.62 N world z, i.e. −z in the flipped sensor frame.
    np.testing.assert_allclose(w[0, :3], [0, 0, -19.62], atol=1e-9)
    np.testing.assert_allclose(w[0, 3:], [0, 0, 0], atol=1e-9)  # CoM on the force line


def test_params_validation_messages() -> None:
    with pytest.raises(
        AdmittanceError, match=r"expected K to be a finite 6x6 matrix, got shape \(3, 3\)"
    ):
        AdmittanceParams(K=np.eye(3))
    with pytest.raises(AdmittanceError, match="expected M positive definite"):
        AdmittanceParams(M=-np.eye(6))
    with pytest.raises(AdmittanceError, match="expected a positive control period dt, got 0"):
        AdmittanceController([DEFAULT_PARAMS["ur5"]], 0)
    c = AdmittanceController([DEFAULT_PARAMS["ur5"]], DT)
    with pytest.raises(AdmittanceError, match=r"expected poses of shape \(1, 7\), got \(7,\)"):
        c.reset(np.zeros(7))


def test_arms_have_different_defaults() -> None:
    assert not np.allclose(DEFAULT_PARAMS["ur5"].K, DEFAULT_PARAMS["ur10"].K)
    for p in DEFAULT_PARAMS.values():
        np.testing.assert_allclose(p.D, 2 * np.sqrt(p.K * p.M))


def test_target_velocity_removes_the_ramp_lag_and_zero_is_the_papers_form() -> None:
    """ṗ_d known (space mouse): a reference ramp is tracked without lag; ṗ_d = 0 lags ≈ D/K v."""
    params = DEFAULT_PARAMS["ur5"]
    v = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.3])  # [m/s, rad/s]
    lags = {}
    for feed_forward in (False, True):
        c = _controller(params)
        for _ in range(round(1.0 / DT)):
            c.ref[0, :3] += v[:3] * DT
            c.ref[0, 3:] = quat_mul(quat_exp(v[3:] * DT), c.ref[0, 3:])
            c.set_target_velocity(v[None] if feed_forward else None)
            c.update(np.zeros((1, 6)))
        lags[feed_forward] = c.error()[0]
    ramp_lag = -np.linalg.solve(params.K, params.D @ v)  # steady state of eq. 8 with ṗ_d = 0
    np.testing.assert_allclose(lags[False], ramp_lag, rtol=0.05, atol=1e-5)
    assert np.abs(lags[True]).max() < 0.02 * np.abs(ramp_lag).max()
    # External forces still act through M, D, K with a moving target.
    c = _controller(params)
    f = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(round(2.0 / DT)):
        c.ref[0, :3] += v[:3] * DT
        c.set_target_velocity(np.r_[v[:3], 0.0, 0.0, 0.0][None])
        c.update(f[None])
    assert c.error()[0, 0] == pytest.approx(5.0 / params.K[0, 0], rel=0.05)


@pytest.mark.parametrize("moving", [False, True])
def test_readout_integrates_dt_W_times_the_new_velocity(moving: bool) -> None:
    """Each update adds dt W ṗ to the read-out, with and without a target velocity, from the
    value it was set to."""
    params = [DEFAULT_PARAMS["ur5"], DEFAULT_PARAMS["ur10"]]
    c = AdmittanceController(params, DT, readout_rows=12)
    second = IDENTITY_POSE.copy()
    second[0, 0] += 0.2
    c.reset(np.vstack([IDENTITY_POSE, second]))
    W = np.random.default_rng(0).standard_normal((12, 12))
    c.set_readout(W)
    y = np.linspace(-1.0, 1.0, 12)
    c.set_readout_value(y)
    f = np.array([[3.0, -2.0, 5.0, 0.2, -0.1, 0.15], [0.0, 1.0, -4.0, 0.0, 0.3, 0.0]])
    for k in range(7):  # both column orders of the alternating product
        if moving:
            c.set_target_velocity(np.full((2, 6), 0.01 * (k % 3)))
        before = c.readout.copy()
        c.update(f)
        np.testing.assert_array_equal(c.readout_before, before)
        y = y + DT * W @ c.vel.reshape(-1)
        np.testing.assert_allclose(c.readout, y, rtol=0, atol=1e-14)
    c.reset(np.vstack([IDENTITY_POSE, second]))
    np.testing.assert_array_equal(c.readout, np.zeros(12))
    with pytest.raises(AdmittanceError, match="read-out of shape"):
        c.set_readout(np.zeros((6, 12)))
