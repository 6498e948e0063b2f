"""Basis decomposition: weight recovery, model selection, input errors."""

from __future__ import annotations

import numpy as np
import pytest

from learning.basis import BasisSpec, fit_weights, phase_grid, select_basis
from learning.errors import ConfigError, ShapeError


@pytest.mark.parametrize("kind", ["gaussian", "sigmoidal", "polynomial"])
def test_fit_recovers_known_weights(kind: str) -> None:
    spec = BasisSpec(kind=kind, n_basis=7)
    rng = np.random.default_rng(0)
    W_true = rng.normal(size=(3, 7))  # (D, B)
    Y = spec.evaluate(phase_grid(400)) @ W_true.T
    fit = fit_weights(Y, spec, ridge=1e-12)
    np.testing.assert_allclose(fit.W, W_true, atol=1e-5)
    assert np.all(fit.rss < 1e-12)


def test_basis_values_match_their_definitions() -> None:
    phi = np.array([0.0, 0.3, 1.0])
    g = BasisSpec(kind="gaussian", n_basis=5, width=0.2).evaluate(phi)
    c = np.linspace(0, 1, 5)
    np.testing.assert_allclose(g, np.exp(-((phi[:, None] - c) ** 2) / (2 * 0.2**2)))
    s = BasisSpec(kind="sigmoidal", n_basis=5, width=0.1).evaluate(phi)
    np.testing.assert_allclose(s, 1 / (1 + np.exp(-(phi[:, None] - c) / 0.1)))
    p = BasisSpec(kind="polynomial", n_basis=4).evaluate(phi)
    x = 2 * phi - 1
    np.testing.assert_allclose(
        p, np.stack([x**0, x, (3 * x**2 - 1) / 2, (5 * x**3 - 3 * x) / 2], 1)
    )


def test_bic_selects_the_generating_basis_size() -> None:
    rng = np.random.default_rng(1)
    true = BasisSpec(kind="gaussian", n_basis=6)
    demos = []
    for _ in range(5):
        T = int(rng.integers(300, 500))
        Y = true.evaluate(phase_grid(T)) @ rng.normal(size=(2, 6)).T
        demos.append(Y + rng.normal(0, 0.01, Y.shape))
    cands = [BasisSpec(kind="gaussian", n_basis=b) for b in (3, 6, 20)]
    best, scores = select_basis(demos, cands, criterion="bic")
    assert best.n_basis == 6
    assert len(scores) == 3 and scores[0].bic > scores[1].bic


def test_bad_options_and_inputs_raise_named_errors() -> None:
    with pytest.raises(ConfigError, match="n_basis: expected an integer >= 2, got 1"):
        BasisSpec(n_basis=1)
    with pytest.raises(ConfigError, match="basis kind: expected one of"):
        BasisSpec(kind="fourier")  # type: ignore[arg-type]
    Y = np.zeros((10, 2))
    Y[3, 1] = np.nan
    with pytest.raises(ShapeError, match="demonstration: expected finite values, got 1 NaN/inf"):
        fit_weights(Y, BasisSpec())
    with pytest.raises(ShapeError, match=r"expected shape \(T, D\), got \(10,\)"):
        fit_weights(np.zeros(10), BasisSpec())
    with pytest.raises(ConfigError, match="criterion: expected 'aic' or 'bic', got 'mdl'"):
        select_basis([np.zeros((10, 1))], [BasisSpec()], criterion="mdl")  # type: ignore[arg-type]
