"""Our EnBIP filter against the textbook EnKF of learning/reference_enkf.py (open-loop MAE)."""

from __future__ import annotations

import numpy as np
import pytest

from learning.enbip import EnBIP
from learning.enkf import PhaseEnKF
from learning.reference_enkf import TextbookEnKF, textbook_initial_ensemble
from learning.synthetic import SyntheticTask

OBS = ["y[0]", "y[1]"]


def _phase_maes(speed: float) -> tuple[float, float]:
    """(ours, textbook) open-loop phase MAE on the standard synthetic task of bench/phase_filter.py:
    4 dims (2 observed), 20 training demos of 1–2 s, noise std 0.02, 10 Gaussian bases, E = N;
    15 held-out demos at ``speed`` × the training pace, 3 filter seeds each."""
    task = SyntheticTask(n_dims=4, duration_range=(1.0, 2.0), noise_std=0.02, seed=0)
    train, _ = task.sample(20, np.random.default_rng(1))
    test_task = SyntheticTask(
        n_dims=4, duration_range=(1.0 / speed, 2.0 / speed), noise_std=0.02, seed=0
    )
    tests, truths = test_task.sample(15, np.random.default_rng(1000))
    model = EnBIP.fit(train, dim_names=task.dim_names(), n_basis=10, dt=task.dt)
    idx = model.index(OBS)
    ours, text = [], []
    for r in range(3):
        for j, (Y, truth) in enumerate(zip(tests, truths, strict=True)):
            seed = 100 * r + j
            f = model.filter(observed=OBS, seed=seed)
            ph = [f.step(y).phase_mean for y in Y[:, idx]]
            ours.append(np.mean(np.abs(np.array(ph) - truth)))
            rng = np.random.default_rng(seed)
            X0 = textbook_initial_ensemble(model.weights, model.durations, model.n_demos, rng)
            tb = TextbookEnKF(X0, spec=model.spec, observed=idx, R=model.R[idx],
                              q=model.phase_noise, dt=model.dt, rng=rng)  # fmt: skip
            ph = [tb.step(y) for y in Y[:, idx] - model.offset[idx]]
            text.append(np.mean(np.abs(np.array(ph) - truth)))
    return float(np.mean(ours)), float(np.mean(text))


@pytest.mark.parametrize("speed", [1.0, 1.5], ids=["same-pace", "1.5x-faster"])
def test_open_loop_phase_mae_is_no_worse_than_the_textbook_enkf(speed: float) -> None:
    """Regression guard: ours ≤ 1.05 × the textbook EnKF's MAE with the same E, basis, R and q.

    Measured at this size: ratio ≈ 0.9–0.99 (same pace), ≈ 0.67–0.77 (1.5× faster, where the
    textbook's predict-before-first-update convention costs it). The 0.6× case (≈ 0.99–1.03 at
    this size, too close to 1.05 to be a stable test) is in bench/phase_filter.py.
    """
    ours, text = _phase_maes(speed)
    assert ours < 0.01  # both track: the noise floor of this task is ≈ 0.003
    assert ours <= 1.05 * text, f"ours {ours:.5f} vs textbook {text:.5f}"


def test_first_step_corrects_the_initial_ensemble_without_predicting(model: EnBIP) -> None:
    """X0 is the state at the first observation: step 1 does not move φ, step 2 adds Δt φ̇."""
    X0 = model.initial_ensemble(None, np.random.default_rng(0))
    f = PhaseEnKF(X0, spec=model.spec, observed=np.array([], dtype=int), R=np.array([]), q=0.0,
                  dt=0.01, rng=np.random.default_rng(0))  # fmt: skip
    f.step(np.array([]))
    np.testing.assert_array_equal(f.ensemble(), X0)
    f.step(np.array([]), dt=0.02)
    np.testing.assert_allclose(f.ensemble()[:, 0], 0.02 * X0[:, 1], rtol=1e-12)
