"""Basis-function decomposition of trajectories over phase φ ∈ [0, 1].

Each dimension d of a demonstration is approximated as Y^d_t = Φ(φ(t))ᵀ w^d + ε_y (paper,
"Bayesian Interaction Primitives", the decomposition before eq. 1), with the phase mapped linearly
over the demonstration (φ = 0 at the first sample, 1 at the last). Weights are fitted per dimension
by ridge least squares; the fit residuals give the per-dimension observation noise R.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from learning.errors import ConfigError, ShapeError, check_finite

BasisKind = Literal["gaussian", "sigmoidal", "polynomial"]
BASIS_KINDS: tuple[BasisKind, ...] = ("gaussian", "sigmoidal", "polynomial")
Criterion = Literal["aic", "bic"]


@dataclass(frozen=True, kw_only=True)
class BasisSpec:
    """A family of B scalar basis functions of phase, Φ(φ) ∈ R^B."""

    kind: BasisKind = "gaussian"
    """Gaussian bumps, logistic sigmoids, or Legendre polynomials of 2φ − 1."""
    n_basis: int = 10
    """Number of basis functions B per dimension."""
    width: float | None = None
    """Gaussian standard deviation / sigmoid scale in phase units; None → the centre spacing."""

    def __post_init__(self) -> None:
        if self.kind not in BASIS_KINDS:
            raise ConfigError(f"basis kind: expected one of {BASIS_KINDS}, got {self.kind!r}")
        if not isinstance(self.n_basis, int | np.integer) or self.n_basis < 2:
            raise ConfigError(f"n_basis: expected an integer >= 2, got {self.n_basis!r}")
        if self.width is not None and not self.width > 0:
            raise ConfigError(f"basis width: expected > 0, got {self.width!r}")

    @property
    def centres(self) -> np.ndarray:
        """Centres of the Gaussian/sigmoid functions, shape (B,), evenly over [0, 1]."""
        return np.linspace(0.0, 1.0, self.n_basis)

    @property
    def scale(self) -> float:
        """Width in phase units (σ for Gaussians, logistic scale for sigmoids)."""
        return float(self.width) if self.width is not None else 1.0 / (self.n_basis - 1)

    def evaluate(self, phases: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """Basis matrix at the given phases, shape (P, B) (P = 1 for a scalar)."""
        phi = np.atleast_1d(np.asarray(phases, dtype=float))
        if phi.ndim != 1:
            raise ShapeError(f"phases: expected shape (P,), got {phi.shape}")
        out = np.empty((phi.shape[0], self.n_basis))
        BasisEvaluator(self, phi.shape[0])(phi, out)
        return out


class BasisEvaluator:
    """Allocation-free evaluation of Φ at a fixed number of phases (the EnKF's hot path).

    ``ev(phi, out)`` writes Φ(φ_j)ᵀ as row j of ``out``; phi shape (E,), out shape (E, B).
    """

    def __init__(self, spec: BasisSpec, n: int) -> None:
        self.spec = spec
        self._tmp = np.empty(n)
        c = spec.centres
        if spec.kind == "gaussian":
            a = np.sqrt(0.5) / spec.scale  # exp(-(φ-c)²/(2σ²)) = exp(-(aφ - ac)²)
            self._a, self._ac = a, a * c
        elif spec.kind == "sigmoidal":
            a = 1.0 / spec.scale  # 1 / (1 + exp(-(φ-c)/s))
            self._a, self._ac = a, a * c
        else:
            self._a, self._ac = 2.0, np.ones(spec.n_basis)

    def __call__(self, phi: np.ndarray, out: np.ndarray) -> np.ndarray:
        kind = self.spec.kind
        if kind == "polynomial":
            x = np.multiply(phi, 2.0, out=self._tmp[: phi.shape[0]])
            x -= 1.0
            out[:, 0] = 1.0
            out[:, 1] = x
            for k in range(2, self.spec.n_basis):  # Bonnet's recursion for Legendre P_k
                out[:, k] = ((2 * k - 1) * x * out[:, k - 1] - (k - 1) * out[:, k - 2]) / k
            return out
        s = np.multiply(phi, self._a, out=self._tmp[: phi.shape[0]])
        np.subtract.outer(s, self._ac, out=out)
        if kind == "gaussian":
            np.square(out, out=out)
            np.negative(out, out=out)
            np.exp(out, out=out)
        else:
            np.negative(out, out=out)
            np.exp(out, out=out)
            out += 1.0
            np.reciprocal(out, out=out)
        return out


def phase_grid(n_samples: int) -> np.ndarray:
    """Linear phase of a demonstration with ``n_samples`` samples, shape (T,), from 0 to 1."""
    if n_samples < 2:
        raise ShapeError(f"demonstration: expected at least 2 samples, got {n_samples}")
    return np.linspace(0.0, 1.0, n_samples)


@dataclass(frozen=True)
class BasisFit:
    """Ridge fit of one demonstration."""

    W: np.ndarray
    """Weights, shape (D, B): row d is w^d."""
    rss: np.ndarray
    """Residual sum of squares per dimension, shape (D,)."""
    n_samples: int
    """Number of samples T of the demonstration."""


def fit_weights(Y: np.ndarray, spec: BasisSpec, *, ridge: float = 1e-6) -> BasisFit:
    """Fit w^d = argmin ‖Y^d − Φ w^d‖² + λ‖w^d‖² for every dimension d at once.

    Y shape (T, D); Φ shape (T, B) evaluated on :func:`phase_grid`. Solved through the normal
    equations (ΦᵀΦ + λI) W = ΦᵀY with a Cholesky factorisation.
    """
    Y = np.asarray(Y, dtype=float)
    if Y.ndim != 2:
        raise ShapeError(f"demonstration: expected shape (T, D), got {Y.shape}")
    check_finite("demonstration", Y)
    if ridge < 0:
        raise ConfigError(f"ridge: expected >= 0, got {ridge}")
    Phi = spec.evaluate(phase_grid(Y.shape[0]))
    G = Phi.T @ Phi
    G.flat[:: G.shape[0] + 1] += ridge * max(1.0, float(np.trace(G)) / G.shape[0])
    W = scipy.linalg.cho_solve(scipy.linalg.cho_factor(G), Phi.T @ Y)  # (B, D)
    resid = Y - Phi @ W
    return BasisFit(W=W.T.copy(), rss=np.einsum("td,td->d", resid, resid), n_samples=Y.shape[0])


@dataclass(frozen=True)
class BasisScore:
    """Information criterion of one candidate basis over a set of demonstrations."""

    spec: BasisSpec
    aic: float
    bic: float


def score_basis(demos: Sequence[np.ndarray], spec: BasisSpec, *, ridge: float = 1e-6) -> BasisScore:
    """AIC and BIC of ``spec``, summed over dimensions (each an independent Gaussian regression).

    Per dimension with n samples, k = B·N parameters and residual sum of squares RSS:
    AIC = n ln(RSS/n) + 2k, BIC = n ln(RSS/n) + k ln n.
    """
    fits = [fit_weights(Y, spec, ridge=ridge) for Y in demos]
    n = float(sum(f.n_samples for f in fits))
    rss = np.maximum(np.sum([f.rss for f in fits], axis=0), 1e-300)  # (D,)
    k = float(spec.n_basis * len(fits))
    ll = n * np.log(rss / n)
    return BasisScore(
        spec=spec, aic=float(np.sum(ll + 2 * k)), bic=float(np.sum(ll + k * np.log(n)))
    )


def select_basis(
    demos: Sequence[np.ndarray],
    candidates: Sequence[BasisSpec],
    *,
    criterion: Criterion = "bic",
    ridge: float = 1e-6,
) -> tuple[BasisSpec, list[BasisScore]]:
    """Pick the candidate with the lowest AIC or BIC; returns it and all scores."""
    if criterion not in ("aic", "bic"):
        raise ConfigError(f"criterion: expected 'aic' or 'bic', got {criterion!r}")
    if not candidates:
        raise ConfigError("candidates: expected at least one basis, got none")
    scores = [score_basis(demos, c, ridge=ridge) for c in candidates]
    best = min(scores, key=lambda s: getattr(s, criterion))
    return best.spec, scores
