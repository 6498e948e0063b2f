"""EnBIP / EnKF maths: the paper's update, phase tracking, stalls, noise statistics, files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learning.enbip import EnBIP
from learning.enkf import PhaseEnKF, perturbed_observations
from learning.errors import ConfigError, DimensionNameError, ModelFileError, ShapeError
from learning.synthetic import SyntheticTask

OBS = ["y[0]", "y[1]"]


def test_step_equals_the_paper_update_with_explicit_gain(model: EnBIP) -> None:
    """Ensemble-space update == x_j + K (y + ε_j − h(x_j)), K = A (HA)ᵀ W⁻¹ / (E−1) (eqs. 2–7)."""
    f = model.filter(
        observed=["y[2]", "y[0]"], ensemble_size=30, seed=4, dt=0.01, update="perturbed"
    )
    enkf = f.enkf
    for _ in range(20):  # move away from the all-zero phase
        f.step(np.array([0.1, -0.2]))
    X0 = enkf.ensemble()  # model order, (E, S)
    eps_x, eps_y = (e.copy() for e in enkf._draw())
    enkf._k -= 1  # replay the same draw in the step below
    y = np.array([0.3, 0.5])
    f.step(y)
    y = y - model.offset[[2, 0]]  # the filter works on data minus the per-dimension offset
    # Reference: dense EnKF in model order.
    E, B = X0.shape[0], model.spec.n_basis
    Xp = X0.copy()
    Xp[:, 0] += 0.01 * Xp[:, 1]
    Xp[:, :2] += eps_x
    idx = np.array([2, 0])
    Phi = enkf.cached_basis(Xp[:, 0])  # (E, B): h uses the cached table
    W = Xp[:, 2:].reshape(E, -1, B)
    HX = np.einsum("emb,eb->em", W[:, idx], Phi)
    HA = HX - HX.mean(0)
    A = Xp - Xp.mean(0)
    Wcov = HA.T @ HA / (E - 1) + np.diag(model.R[idx])
    K = A.T @ HA @ np.linalg.inv(Wcov) / (E - 1)
    X_ref = Xp + (y + eps_y - HX) @ K.T
    X_ref[:, 0] = np.clip(X_ref[:, 0], 0, 1)
    np.testing.assert_allclose(enkf.ensemble(), X_ref, rtol=1e-3, atol=1e-4)


def test_deterministic_step_moves_the_mean_by_the_gain_and_anomalies_by_half_of_it(
    model: EnBIP,
) -> None:
    """DEnKF (Sakov & Oke 2008): x̄ ← x̄ + K (y − h̄), A ← A − ½ K HA, K from the same covariances."""
    f = model.filter(observed=["y[2]", "y[0]"], ensemble_size=30, seed=4, dt=0.01)
    assert f.enkf.update == "deterministic"  # the default
    enkf = f.enkf
    for _ in range(20):
        f.step(np.array([0.1, -0.2]))
    X0 = enkf.ensemble()
    eps_x = enkf._draw()[0].copy()
    enkf._k -= 1
    y = np.array([0.3, 0.5])
    f.step(y)
    y = y - model.offset[[2, 0]]
    E, B = X0.shape[0], model.spec.n_basis
    Xp = X0.copy()
    Xp[:, 0] += 0.01 * Xp[:, 1]
    Xp[:, :2] += eps_x
    idx = np.array([2, 0])
    HX = np.einsum("emb,eb->em", Xp[:, 2:].reshape(E, -1, B)[:, idx], enkf.cached_basis(Xp[:, 0]))
    HA, A = HX - HX.mean(0), Xp - Xp.mean(0)
    K = A.T @ HA @ np.linalg.inv(HA.T @ HA / (E - 1) + np.diag(model.R[idx])) / (E - 1)
    X_ref = Xp.mean(0) + K @ (y - HX.mean(0)) + A - 0.5 * HA @ K.T
    X_ref[:, 0] = np.clip(X_ref[:, 0], 0, 1)
    np.testing.assert_allclose(enkf.ensemble(), X_ref, rtol=1e-3, atol=1e-4)
    # No observation noise is drawn: with q = 0 and every demo a member (E = N, the seed only
    # orders them), two seeds give the same estimate.
    runs = [model.filter(observed=OBS, seed=s, phase_noise=0.0) for s in (1, 2)]
    for _ in range(30):
        a, b = (r.step(np.array([0.2, 0.1])) for r in runs)
        assert a.phase_mean == pytest.approx(b.phase_mean, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(a.weights, b.weights, rtol=1e-9, atol=1e-12)


def test_cached_basis_matches_exact_evaluation(model: EnBIP) -> None:
    f = model.filter(observed=OBS, seed=0)
    phi = np.random.default_rng(0).uniform(0, 1, 500)
    exact = model.spec.evaluate(phi)
    # nearest cell of width 1e-4: |ΔΦ| <= 0.5e-4 max|dΦ/dφ|, max|dΦ/dφ| = e^{-1/2} / σ
    bound = 0.5e-4 * np.exp(-0.5) / model.spec.scale
    assert np.max(np.abs(f.enkf.cached_basis(phi) - exact)) <= bound * 1.001


def test_perturbations_have_variance_R_not_std_R() -> None:
    R = np.array([4.0, 0.01])
    eps = perturbed_observations(np.zeros(2), R, 200_000, np.random.default_rng(0))
    np.testing.assert_allclose(eps.var(axis=0), R, rtol=0.02)
    np.testing.assert_allclose(eps.mean(axis=0), 0.0, atol=0.02)
    assert abs(np.corrcoef(eps.T)[0, 1]) < 0.01


def test_filter_draws_observation_noise_with_variance_R(model: EnBIP) -> None:
    f = model.filter(observed=OBS, ensemble_size=50, seed=1, update="perturbed")
    draws = np.concatenate([f.enkf._draw()[1] for _ in range(2000)])
    np.testing.assert_allclose(draws.var(axis=0), model.R[:2], rtol=0.03)


def test_phase_converges_on_held_out_demo(model: EnBIP, demos) -> None:
    Y, truth = demos[0][20], demos[1][20]
    f = model.filter(observed=OBS, ensemble_size=50, seed=0)
    est = [f.step(y) for y in Y[:, :2]]
    phase = np.array([e.phase_mean for e in est])
    assert np.mean(np.abs(phase - truth)) < 0.02
    assert phase[-1] > 0.97
    # Latent dimensions are inferred: prediction of y[2], y[3] at the current phase is close.
    i = len(Y) // 2
    pred = est[i].predict(est[i].phase_mean)[0]
    assert np.all(np.abs(pred[2:] - Y[i, 2:]) < 0.1)


def test_conditioning_shrinks_spread_of_observed_dims(model: EnBIP, demos) -> None:
    Y = demos[0][20]
    f = model.filter(observed=OBS, ensemble_size=40, seed=2)
    X = f.enkf.ensemble()
    B = model.spec.n_basis

    def spread_at(X: np.ndarray, phi: float) -> np.ndarray:
        W = X[:, 2:].reshape(X.shape[0], -1, B)
        vals = W @ model.spec.evaluate(phi)[0]  # (E, D)
        return vals.std(axis=0)

    prior = spread_at(X, 0.3)
    for y in Y[: int(0.3 * len(Y)), :2]:
        f.step(y)
    post = spread_at(f.enkf.ensemble(), 0.3)
    assert np.all(post[:2] < 0.5 * prior[:2])


def test_stalled_observation_holds_the_phase_then_recovers(model: EnBIP, demos) -> None:
    Y = demos[0][20]
    n = len(Y)
    stall_at = int(0.4 * n)
    f = model.filter(observed=OBS, ensemble_size=50, seed=3)
    for y in Y[:stall_at, :2]:
        est = f.step(y)
    phase_at_stall = est.phase_mean
    for _ in range(200):  # 2 s stuck; a clock would advance by ~0.3
        est = f.step(Y[stall_at - 1, :2])
    assert abs(est.phase_mean - phase_at_stall) < 0.05
    for y in Y[stall_at:, :2]:
        est = f.step(y)
    assert est.phase_mean > 0.95


def test_velocity_reversion_relaxes_phase_velocity_to_each_members_prior(model: EnBIP) -> None:
    """φ̇_j → v_j + (φ̇_j − v_j) e^(−t/τ) without observations or noise; None keeps φ̇."""
    v0 = np.array([0.1, 0.2, 0.4])
    X0 = np.zeros((3, 2 + 4 * model.spec.n_basis))
    X0[:, 1] = v0
    kw = dict(spec=model.spec, observed=np.array([], dtype=int), R=np.array([]), q=0.0, dt=0.01)
    rev = PhaseEnKF(X0, rng=np.random.default_rng(0), velocity_reversion_s=0.5, **kw)
    cv = PhaseEnKF(X0, rng=np.random.default_rng(0), **kw)
    for f in (rev, cv):
        f.X[:, 1] = 0.0  # e.g. a push left every member stalled
        for _ in range(51):  # 0.5 s = one time constant (the first step observes t = 0)
            f.step(np.array([]))
    np.testing.assert_allclose(rev.X[:, 1], v0 * (1 - np.exp(-1.0)), rtol=1e-12)
    np.testing.assert_array_equal(cv.X[:, 1], 0.0)
    with pytest.raises(ConfigError, match="velocity_reversion_s: expected a positive time"):
        PhaseEnKF(X0, rng=np.random.default_rng(0), velocity_reversion_s=0.0, **kw)


def test_learned_reversion_rate_follows_a_faster_demo(model: EnBIP, task: SyntheticTask) -> None:
    """With ``learned_rate`` the reversion target is corrected by the observations: filtering a
    demo faster than every training demo moves the targets' mean most of the way from the prior
    rate to the demo's, and the phase error drops; the fixed target stays at the prior rates."""
    lo = task.duration_range[0] / 1.6  # training demos last 4–8 s: this one ≈ 2.5 s
    fast = SyntheticTask(n_dims=4, dt=task.dt, duration_range=(lo, lo * 1.05), seed=task.seed)
    Ys, phases = fast.sample(1, np.random.default_rng(5))
    Y, truth = Ys[0], phases[0]
    true_rate = 1.0 / ((len(Y) - 1) * task.dt)  # [1/s]
    kw: dict[str, Any] = dict(observed=OBS, ensemble_size=40, seed=1, velocity_reversion_s=1.5)
    learned, fixed = model.filter(learned_rate=True, **kw), model.filter(**kw)
    prior = fixed.enkf.reversion_rates
    assert prior is not None and true_rate > 1.0 / task.duration_range[0]
    np.testing.assert_array_equal(learned.enkf.reversion_rates, prior)  # starts at the prior
    err: dict[str, list[float]] = {"learned": [], "fixed": []}
    for y, ph in zip(Y[:, :2], truth, strict=True):
        err["learned"].append(abs(learned.step(y).phase_mean - ph))
        err["fixed"].append(abs(fixed.step(y).phase_mean - ph))
    u = learned.enkf.reversion_rates
    assert u is not None
    assert abs(u.mean() - true_rate) < 0.5 * abs(prior.mean() - true_rate)
    np.testing.assert_array_equal(fixed.enkf.reversion_rates, prior)
    assert np.mean(err["learned"]) < np.mean(err["fixed"])
    assert model.filter(observed=OBS, learned_rate=True).enkf.reversion_rates is None  # no τ


def test_more_members_than_demos_come_from_the_gaussian_prior(model: EnBIP) -> None:
    X = model.initial_ensemble(120, np.random.default_rng(0))
    assert X.shape == (120, 2 + 4 * model.spec.n_basis)
    prior = model.prior_states()
    np.testing.assert_array_equal(X[:20], prior)
    assert np.all(X[:, 0] == 0) and np.all(X[:, 1] > 0)
    extra = X[20:, 2:]
    np.testing.assert_allclose(extra.mean(0), prior[:, 2:].mean(0), atol=0.3 * prior[:, 2:].std())
    assert model.initial_ensemble(None, np.random.default_rng(0)).shape[0] == 20


def test_prediction_and_control_shapes(model: EnBIP) -> None:
    f = model.filter(observed=OBS, seed=0)
    est = f.step(np.zeros(2))
    assert est.predict([0.1, 0.5, 0.9]).shape == (3, 4)
    phases, traj = est.trajectory(25)
    assert phases.shape == (25,) and traj.shape == (25, 4) and phases[-1] == 1.0
    assert est.control(lookahead=0.1).shape == (4,)
    assert est.weights.shape == (4, model.spec.n_basis)
    assert 0.0 <= est.phase_mean <= 1.0 and est.phase_var >= 0.0


def test_bad_inputs_raise_named_errors(model: EnBIP, task: SyntheticTask) -> None:
    f = model.filter(observed=OBS, seed=0)
    with pytest.raises(ShapeError, match=r"observation: expected shape \(2,\), got \(3,\)"):
        f.step(np.zeros(3))
    with pytest.raises(ShapeError, match="observation: expected finite values"):
        f.step(np.array([0.0, np.inf]))
    with pytest.raises(DimensionNameError, match=r"got unknown \['z\[0\]'\]"):
        model.filter(observed=["z[0]"])
    with pytest.raises(ConfigError, match="ensemble_size: expected at least 2, got 1"):
        model.filter(observed=OBS, ensemble_size=1)
    with pytest.raises(ShapeError, match=r"demo 1: expected shape \(T >= 2, 4\), got \(5, 3\)"):
        EnBIP.fit([np.zeros((5, 4)), np.zeros((5, 3))], dim_names=task.dim_names())
    with pytest.raises(ShapeError, match="R: expected 1 positive variances"):
        PhaseEnKF(np.zeros((3, 12)), spec=model.spec, observed=np.array([0]), R=np.array([0.0]),
                  q=0.0, dt=0.01, rng=np.random.default_rng(0))  # fmt: skip


def test_save_load_round_trip_is_exact(model: EnBIP, tmp_path: Path) -> None:
    path = model.save(tmp_path / "m")
    assert path.suffix == ".npz"
    back = EnBIP.load(path)
    np.testing.assert_array_equal(back.weights, model.weights)
    np.testing.assert_array_equal(back.durations, model.durations)
    np.testing.assert_array_equal(back.R, model.R)
    np.testing.assert_array_equal(back.offset, model.offset)
    assert back.spec == model.spec and back.dim_names == model.dim_names
    assert (back.phase_noise, back.dt) == (model.phase_noise, model.dt)
    y = np.array([0.2, -0.1])
    a = model.filter(observed=OBS, seed=5).step(y)
    b = back.filter(observed=OBS, seed=5).step(y)
    assert (a.phase_mean, a.phase_var) == (b.phase_mean, b.phase_var)


def test_bad_files_raise_model_file_error_naming_the_file(model: EnBIP, tmp_path: Path) -> None:
    missing = tmp_path / "missing.npz"
    with pytest.raises(ModelFileError, match=f"{missing}: expected a model file, got no such file"):
        EnBIP.load(missing)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(ModelFileError, match=f"{junk}: expected an .npz model file"):
        EnBIP.load(junk)
    plain = tmp_path / "plain.npz"
    np.savez(plain, weights=np.zeros(3))
    with pytest.raises(ModelFileError, match="expected a '__meta__' JSON header"):
        EnBIP.load(plain)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, __meta__=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ModelFileError, match=f"{pickled}: expected an .npz model file"):
        EnBIP.load(pickled)
    good = model.save(tmp_path / "good.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:300])
    with pytest.raises(ModelFileError, match=str(truncated)):
        EnBIP.load(truncated)
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["R"] = arrays["R"][:2]
    wrong = tmp_path / "wrong_shape.npz"
    np.savez(wrong, **arrays)
    with pytest.raises(ModelFileError, match=rf"{wrong}: expected weights \(N, 4, 10\)"):
        EnBIP.load(wrong)
