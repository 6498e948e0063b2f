"""A plain textbook EnKF over s = [φ, φ̇, w]: the reference that bench and tests compare against.

Nothing here is used by the policy; it exists so that :mod:`learning.enkf` (the optimised filter)
can be checked against the straightforward algorithm (Evensen 2003; Roth et al. 2017, "The
ensemble Kalman filter: a signal processing perspective", EURASIP J. Adv. Signal Process.):

* initial ensemble: one member per training demonstration, φ = 0, φ̇ = 1 / duration, w = its
  weights; beyond N members, extra ones drawn from the Gaussian fitted to the demonstrations;
* predict (before every update, the first one included: the usual x₁|₀ = g(x₀) convention):
  constant velocity φ ← φ + Δt φ̇ plus white-acceleration noise
  Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] on [φ, φ̇];
* update: perturbed observations y + ε_j, ε_j ~ N(0, R) (standard deviation √R), the Kalman gain
  K = P_xh (P_hh + R)⁻¹ from the ensemble covariances, h(x_j) = Φ(φ_j)ᵀ w_j evaluated exactly.

No phase clipping, no cached basis, no velocity bounds: every step is written the long way, in
float64, with explicit covariance matrices. Deliberately slow and simple.
"""

from __future__ import annotations

import numpy as np

from learning.basis import BasisSpec


def textbook_initial_ensemble(
    weights: np.ndarray, durations: np.ndarray, n_members: int, rng: np.random.Generator
) -> np.ndarray:
    """Initial ensemble (E, 2 + D·B) from demo weights (N, D, B) and durations [s] (N,).

    E ≤ N: the first E demonstrations; E > N: all N plus E − N draws from N(mean, sample cov) of
    [φ̇, w] (φ = 0 for every member).
    """
    N = weights.shape[0]
    X = np.concatenate([np.zeros((N, 1)), 1.0 / durations[:, None], weights.reshape(N, -1)], 1)
    if n_members <= N:
        return X[:n_members].copy()
    mean = X[:, 1:].mean(axis=0)
    cov = np.cov(X[:, 1:], rowvar=False)
    extra = rng.multivariate_normal(mean, cov, size=n_members - N, method="eigh")
    return np.concatenate([X, np.concatenate([np.zeros((n_members - N, 1)), extra], 1)])


class TextbookEnKF:
    """Textbook perturbed-observation EnKF for a BIP (reference implementation, see module doc).

    Parameters: X0 initial ensemble (E, 2 + D·B) in model dimension order; spec the basis;
    observed indices (m,) of the observed dimensions; R their noise variances (m,); q the phase
    process-noise spectral density [1/s³]; dt the step [s]; rng the noise source.
    """

    def __init__(
        self,
        X0: np.ndarray,
        *,
        spec: BasisSpec,
        observed: np.ndarray,
        R: np.ndarray,
        q: float,
        dt: float,
        rng: np.random.Generator,
    ) -> None:
        self.X = np.array(X0, dtype=float)
        self.spec, self.B = spec, spec.n_basis
        self.observed = np.asarray(observed, dtype=int)
        self.R = np.diag(np.asarray(R, dtype=float))
        self.dt = float(dt)
        self.Q = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        self._L = np.linalg.cholesky(self.Q) if q > 0 else np.zeros((2, 2))  # ε_x = L z
        self.rng = rng

    def h(self, X: np.ndarray) -> np.ndarray:
        """Observation operator: row j = Φ(φ_j)ᵀ w_j on the observed dimensions, shape (E, m)."""
        E = X.shape[0]
        W = X[:, 2:].reshape(E, -1, self.B)[:, self.observed]  # (E, m, B)
        Phi = self.spec.evaluate(X[:, 0])  # (E, B)
        y: np.ndarray = np.einsum("emb,eb->em", W, Phi)
        return y

    def step(self, y: np.ndarray) -> float:
        """One predict + update with observation y (m,); returns the ensemble-mean phase."""
        X, E = self.X, self.X.shape[0]
        # Predict: x_j ← F x_j + ε_x, ε_x ~ N(0, Q) on [φ, φ̇].
        X[:, 0] += self.dt * X[:, 1]
        X[:, :2] += self.rng.standard_normal((E, 2)) @ self._L.T
        # Update with the ensemble covariances.
        HX = self.h(X)
        A = X - X.mean(axis=0)
        HA = HX - HX.mean(axis=0)
        P_xh = A.T @ HA / (E - 1)
        P_hh = HA.T @ HA / (E - 1)
        K = np.linalg.solve(P_hh + self.R, P_xh.T).T  # K = P_xh (P_hh + R)⁻¹ (symmetric S)
        Yp = y + self.rng.standard_normal((E, len(y))) * np.sqrt(np.diag(self.R))  # std √R
        self.X = X + (Yp - HX) @ K.T
        return float(self.X[:, 0].mean())
