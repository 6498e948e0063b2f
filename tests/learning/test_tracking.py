"""Disturbance-aware phase progression: tracking statistics, the hold factor, the held EnKF."""

from __future__ import annotations

import numpy as np
import pytest

from learning.basis import BasisSpec
from learning.enbip import EnBIP
from learning.enkf import PhaseEnKF
from learning.errors import ConfigError, ShapeError
from learning.policy import EnBIPPolicy
from learning.synthetic import SyntheticTask
from learning.tracking import DEADBAND_Z, SIGMA_FLOOR_M, TrackingModel, position_columns


def _poses(rng: np.random.Generator, T: int, lag_m: float, noise_m: float) -> tuple:
    """(tcp, ref) of one arm, shape (T, 7): tcp lags ref by lag_m along x while φ < 0.5."""
    ref = np.zeros((T, 7))
    ref[:, 0] = np.linspace(0.0, 0.3, T)
    ref[:, 3] = 1.0
    tcp = ref.copy()
    moving = np.linspace(0, 1, T) < 0.5
    tcp[moving, 0] -= lag_m
    tcp[:, :3] += rng.normal(0.0, noise_m, (T, 3))
    return tcp, ref


def test_fit_learns_the_lag_per_phase_and_floors_the_spread() -> None:
    rng = np.random.default_rng(0)
    pairs = [_poses(rng, 200 + 10 * i, 0.02, 1e-4) for i in range(6)]
    tm = TrackingModel.fit([a for a, _ in pairs], [b for _, b in pairs])
    assert tm.mu.shape == (25, 1, 3) and tm.sigma.shape == (25, 1)
    assert tm.mu[3, 0, 0] == pytest.approx(-0.02, abs=1e-3)  # lag while moving
    assert abs(tm.mu[20, 0, 0]) < 1e-3  # none at rest
    assert np.all(tm.sigma >= SIGMA_FLOOR_M)
    # the demos' own lag is not a disturbance; the same deviation where they had none is
    lag = np.array([[-0.02, 0.0, 0.0]])
    assert tm.hold(0.2, lag) == 1.0
    assert tm.hold(0.9, lag) < 0.01
    assert tm.hold(0.2, np.zeros((1, 3))) == 1.0  # tracking better than the demos is no push
    assert tm.hold(0.2, np.array([[-0.02, 0.02, 0.0]])) < 0.2  # pushed sideways while lagging


def test_hold_is_one_inside_the_deadband_and_falls_monotonically_outside() -> None:
    tm = TrackingModel(mu=np.zeros((25, 2, 3)), sigma=np.full((25, 2), 0.002))
    d = np.zeros((2, 3))
    assert tm.hold(0.5, d) == 1.0
    d[1, 1] = DEADBAND_Z * 0.002 * 0.99  # the worse arm counts
    assert tm.hold(0.5, d) == 1.0
    values = []
    for mm in (8, 10, 20, 40):
        d[1, 1] = mm * 1e-3
        values.append(tm.hold(0.5, d))
    assert values == sorted(values, reverse=True) and values[0] < 1.0
    assert values[-1] == pytest.approx(1.0 / (1.0 + (20.0 - DEADBAND_Z) ** 2))


def test_fit_and_construction_reject_bad_shapes() -> None:
    with pytest.raises(ShapeError, match="expected tcp and ref of one shape"):
        TrackingModel.fit([np.zeros((10, 7))], [np.zeros((10, 14))])
    with pytest.raises(ShapeError, match="expected finite mu and positive sigma"):
        TrackingModel(mu=np.zeros((25, 1, 3)), sigma=np.zeros((25, 1)))
    assert position_columns(2).tolist() == [0, 1, 2, 7, 8, 9]


def _enkf(observed: list[int], q: float = 0.0) -> PhaseEnKF:
    spec = BasisSpec(kind="gaussian", n_basis=5)
    rng = np.random.default_rng(1)
    X0 = np.zeros((8, 2 + 2 * 5))
    X0[:, 1] = np.linspace(0.1, 0.2, 8)
    X0[:, 2:] = rng.normal(0, 1, (8, 10))
    R = np.full(len(observed), 1e-2)
    return PhaseEnKF(X0, spec=spec, observed=np.array(observed), R=R, q=q, dt=0.01, rng=rng)


def test_held_prediction_advances_the_phase_by_s_dt_phi_dot_and_keeps_phi_dot() -> None:
    f, g = _enkf([]), _enkf([])
    v = f.X[:, 1].copy()
    for _ in range(10):
        f.step(np.zeros(0), 0.01, hold=0.25)
        g.step(np.zeros(0), 0.01)
    np.testing.assert_allclose(f.X[:, 0], 0.25 * 9 * 0.01 * v, rtol=1e-12)  # 1st step: no predict
    np.testing.assert_allclose(g.X[:, 0], 9 * 0.01 * v, rtol=1e-12)
    np.testing.assert_array_equal(f.X[:, 1], v)


def test_hold_one_is_the_papers_filter_and_a_small_hold_ignores_the_observation() -> None:
    a, b = _enkf([0], q=1e-3), _enkf([0], q=1e-3)
    for _ in range(5):
        ra, rb = a.step(np.array([3.0])), b.step(np.array([3.0]), hold=1.0)
        np.testing.assert_array_equal(ra[2], rb[2])
    free, held = _enkf([0]), _enkf([0])
    before = held.X.copy()
    free.step(np.array([5.0]))
    held.step(np.array([5.0]), hold=1e-6)
    moved_free = np.abs(free.X[:, 2:] - before[:, 2:]).max()
    moved_held = np.abs(held.X[:, 2:] - before[:, 2:]).max()
    assert moved_held < 1e-2 * moved_free  # the gain falls as s, the perturbation as √s
    with pytest.raises(ConfigError, match=r"hold: expected a factor in \(0, 1\], got 0.0"):
        held.step(np.array([5.0]), hold=0.0)


def test_policy_reads_tool_and_reference_positions_after_its_observations() -> None:
    task = SyntheticTask(n_dims=4, seed=0)
    demos, _ = task.sample(6, np.random.default_rng(2))
    names = ["y[0]", "y[1]", *[f"ref_pose[{i}]" for i in range(2)]]
    model = EnBIP.fit(demos, dim_names=names, n_basis=8, dt=task.dt)
    tm = TrackingModel(mu=np.zeros((25, 1, 3)), sigma=np.full((25, 1), 0.002))
    pol = EnBIPPolicy(
        model, observed=["y[0]", "y[1]"], controls=["ref_pose[0]", "ref_pose[1]"], tracking=tm
    )
    assert pol.inputs == (
        "y[0]", "y[1]", "tcp_pose[0]", "tcp_pose[1]", "tcp_pose[2]",
        "ref_pose[0]", "ref_pose[1]", "ref_pose[2]",
    )  # fmt: skip
    y = demos[0][0, :2]
    pol.act(np.concatenate([y, [0.1, 0.2, 0.3], [0.1, 0.2, 0.3]]), 0.01)
    assert pol.last_hold == 1.0
    pol.act(np.concatenate([y, [0.15, 0.2, 0.3], [0.1, 0.2, 0.3]]), 0.01)  # 5 cm off
    assert pol.last_hold < 0.01
    with pytest.raises(ShapeError, match=r"expected an observation of shape \(8,\)"):
        pol.act(y, 0.01)


def test_trained_enbip_keeps_its_tracking_statistics_through_save_and_load(tmp_path) -> None:
    from learning.fake_demos import fake_demos
    from learning.registry import load_model, train

    demos, _ = fake_demos(4, n_arms=2, seed=3)
    for d in demos:  # a tool lagging its reference by 5 mm in x
        tcp = d.obs["ref_pose"].copy()
        tcp[:, [0, 7]] -= 0.005
        d.obs["tcp_pose"] = tcp
    tm = train("enbip", demos, observe=["joints"])
    assert tm.tracking is not None and tm.tracking.mu.shape == (25, 2, 3)
    np.testing.assert_allclose(tm.tracking.mu[:, :, 0], -0.005, atol=1e-12)
    back = load_model(tm.save(tmp_path / "m.npz"))
    assert back.tracking is not None
    np.testing.assert_array_equal(back.tracking.sigma, tm.tracking.sigma)
    pol = back.make_policy(seed=0)
    assert pol.inputs[-12:-6] == tuple(f"tcp_pose[{i}]" for i in (0, 1, 2, 7, 8, 9))
    assert back.make_policy(seed=0, tracking_hold=False).inputs == back.observed
    without = train("enbip", fake_demos(3, seed=4)[0], observe=["joints"])  # no tcp_pose
    assert without.tracking is None
    assert load_model(without.save(tmp_path / "w.npz")).tracking is None
