"""Ensemble Kalman filter over the BIP state s = [φ, φ̇, w] (paper eqs. 1–7, Roth et al. 2017).

The ensemble X has shape (E, S) with S = 2 + D·B: column 0 is the phase φ, column 1 the phase
velocity φ̇ [1/s], then the basis weights. Internally the weight blocks are ordered observed
dimensions first so that h(X) reads a contiguous view; :class:`PhaseEnKF` keeps the permutation.
Everything is vectorised over the ensemble; the step costs a handful of small dense products and
one Cholesky solve (LAPACK ``dpotrf``, then two BLAS ``dtrsm`` from the right), no inverse, no
loop per member and no allocation of an ensemble-sized array: every product and every noise block
writes into a buffer made once, the update into X itself.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.linalg.blas import dgemm, dtrsm
from scipy.linalg.lapack import dpotrf

from learning.basis import BasisSpec
from learning.errors import ConfigError, LearningError, ShapeError


class FilterDivergedError(LearningError, RuntimeError):
    """The innovation covariance stopped being positive definite (non-finite ensemble)."""


def constant_velocity_noise(q: float, dt: float) -> np.ndarray:
    """Cholesky factor L (2, 2) of the white-acceleration process noise Q on [φ, φ̇].

    Q = q [[dt³/3, dt²/2], [dt²/2, dt]] for spectral density q [1/s³] and step dt [s].
    """
    if not dt > 0:
        raise ConfigError(f"dt: expected a positive step in seconds, got {dt!r}")
    if q < 0:
        raise ConfigError(f"phase process noise: expected >= 0, got {q!r}")
    Q = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    if q == 0:
        return np.zeros((2, 2))
    return np.linalg.cholesky(Q)


Update = Literal["deterministic", "perturbed"]
"""The analysis step: ``"perturbed"`` (the paper's stochastic EnKF: every member is corrected
towards its own perturbed observation y + ε_j) or ``"deterministic"`` (Sakov & Oke 2008's DEnKF:
the mean with the full Kalman gain, the anomalies with half of it, no observation noise drawn)."""


def perturbed_observations(
    y: np.ndarray, R: np.ndarray, n_members: int, rng: np.random.Generator
) -> np.ndarray:
    """Perturbed observations y + ε_j with ε_j ~ N(0, diag(R)), shape (E, m).

    R holds *variances* (shape (m,)), so the perturbation standard deviation is √R. (The public
    intprim code scales the noise by R itself, i.e. treats the variance as a standard deviation.)
    """
    y = np.asarray(y, dtype=float)
    Y: np.ndarray = y + rng.standard_normal((n_members, y.shape[0])) * np.sqrt(R)
    return Y


class PhaseEnKF:
    """The EnKF of a BIP: predict with g + ε_x, correct with h(x_j) = Φ(φ_j)ᵀ w_j on observed dims.

    Parameters
    ----------
    X0: initial ensemble in *model* dimension order, shape (E, 2 + D·B).
    spec: the basis Φ.
    observed: indices of the observed dimensions, shape (m,), in the order of y.
    R: observation noise variances of the observed dimensions, shape (m,).
    q: phase process-noise spectral density [1/s³].
    dt: default step [s].
    rng: source of the process noise and observation perturbations.
    clip_phase: keep every member's φ in [0, 1].
    velocity_bounds: optional [lo, hi] clip of every member's φ̇ [1/s] after each update (keeps
        a closed loop from running away; None = unbounded).
    resolution: Φ is cached on a phase grid of this many cells per unit phase (nearest cell, so
        h sees φ to within 0.5 / resolution).
    velocity_reversion_s: optional time constant τ [s] of a mean-reverting phase velocity
        (extension, not in the paper): φ̇_j ← v_j + (φ̇_j − v_j)·exp(−Δt/τ), with v_j the
        member's initial φ̇ (its demonstration's rate). None = the paper's constant velocity.
        Where the demonstrations are stationary the observations carry no phase information;
        constant velocity then keeps whatever φ̇ the last update left (zero after a tracking
        lag or a push), reversion lets the prior rate take over again within ≈τ.
    learned_rate: with reversion, revert each member's φ̇ to a rate u_j that is itself a state
        of the filter (extension): u_j starts at the member's prior rate and the EnKF update
        corrects it like every other state (an extra ensemble column), so the target follows
        the rate the observations show and reversion stops pulling towards a wrong prior rate
        (an Ornstein–Uhlenbeck phase velocity with a learned mean). False: the fixed prior.
    update: the analysis step (:data:`Update`). ``"deterministic"`` (default; extension of the
        paper's stochastic EnKF, Sakov & Oke 2008, Tellus A 60, eqs. 9–10): x̄ ← x̄ + K (y − h̄),
        A ← A − ½ K HA. It removes the sampling noise of the perturbed observations from the
        estimate (the ensemble mean moves by K·mean ε_j in the stochastic filter) and keeps the
        posterior spread at (I − KH) P + ¼ K HPHᵀ Kᵀ, a little above the exact one, so the
        ensemble does not collapse faster than the stochastic one. Same cost per step.
    """

    _PAD = 0.01  # phase margin of the cached basis table beyond [0, 1]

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
        clip_phase: bool = True,
        resolution: int = 10_000,
        velocity_bounds: tuple[float, float] | None = None,
        velocity_reversion_s: float | None = None,
        learned_rate: bool = False,
        update: Update = "deterministic",
    ) -> None:
        X0 = np.asarray(X0, dtype=float)
        B = spec.n_basis
        if X0.ndim != 2 or (X0.shape[1] - 2) % B or X0.shape[1] < 2 + B:
            raise ShapeError(f"ensemble: expected shape (E, 2 + D·{B}), got {X0.shape}")
        E, S = X0.shape
        D = (S - 2) // B
        if E < 2:
            raise ConfigError(f"ensemble size: expected at least 2 members, got {E}")
        observed = np.asarray(observed, dtype=int).reshape(-1)
        if len(set(observed.tolist())) != observed.size or np.any((observed < 0) | (observed >= D)):
            raise ShapeError(f"observed: expected distinct indices in [0, {D}), got {observed}")
        R = np.asarray(R, dtype=float)
        if R.shape != observed.shape or np.any(~(R > 0)):
            raise ShapeError(f"R: expected {observed.size} positive variances, got {R}")
        if not isinstance(resolution, int) or resolution < 100:
            raise ConfigError(f"resolution: expected an integer >= 100, got {resolution!r}")
        latent = np.setdiff1d(np.arange(D), observed)
        self.dim_order = np.concatenate([observed, latent])  # internal block k = model dim order[k]
        cols = (2 + self.dim_order[:, None] * B + np.arange(B)).ravel()
        self.E, self.S, self.D, self.B, self.m = E, S, D, B, observed.size
        # The ensemble, updated in place; h(X) reads the observed weights as a view (E, m, B).
        # With a learned reversion rate, u rides as one more column after the weights.
        self._learned = learned_rate and velocity_reversion_s is not None
        self._Xu = np.empty((E, S + 1 if self._learned else S))
        self._X = self._Xu[:, :S]
        self._X[:, :2] = X0[:, :2]
        self._X[:, 2:] = X0[:, cols]
        if self._learned:
            self._Xu[:, S] = X0[:, 1]
        self._W_obs = self._X[:, 2 : 2 + self.m * B].reshape(E, self.m, B)
        self.R = R.copy()
        self._c = 1.0 / (E - 1)
        self._R_over_c = R / self._c
        self._sqrtR = np.sqrt(R)
        self._q, self._dt = float(q), float(dt)
        self._L = constant_velocity_noise(q, dt)
        self._rng = rng
        self.clip_phase = clip_phase
        if velocity_bounds is not None and not velocity_bounds[0] < velocity_bounds[1]:
            raise ConfigError(f"velocity_bounds: expected lo < hi, got {velocity_bounds}")
        self.velocity_bounds = velocity_bounds
        if velocity_reversion_s is not None and not velocity_reversion_s > 0:
            raise ConfigError(
                f"velocity_reversion_s: expected a positive time constant [s] or None, "
                f"got {velocity_reversion_s!r}"
            )
        self.velocity_reversion_s = velocity_reversion_s
        if update not in ("deterministic", "perturbed"):
            raise ConfigError(f"update: expected 'deterministic' or 'perturbed', got {update!r}")
        self.update = update
        self._perturbed = update == "perturbed"
        self._v0 = X0[:, 1].copy()  # each member's prior phase velocity [1/s]
        self._reversion_maps: dict[float, tuple[float, np.ndarray]] = {}
        m_y = self.m if self._perturbed else 0  # observation noise is drawn only when used
        self._block = block = max(8, 20_000 // (E * (2 + m_y)))  # steps per refill
        self._z32 = np.empty((block, E, 2 + m_y), dtype=np.float32)  # standard normals
        self._noise_x = np.empty((block, E, 2))  # pre-drawn ε_x per step
        self._noise_y = np.empty((block, E, m_y))  # pre-drawn ε_y per step
        self._k = block  # (the first step draws the first block)
        self._first = True  # the first step corrects X0 without predicting (see step)
        # Cached basis table at phases k / resolution − PAD (nearest-cell lookup).
        self._res = float(resolution)
        grid = (np.arange(int((1 + 2 * self._PAD) * resolution) + 1) + 0.5) / resolution
        self._table = spec.evaluate(grid - self._PAD)
        self._noise_maps: dict[float, np.ndarray] = {}
        self._Rc = np.diag(self._R_over_c)
        self._tmp = np.empty(E)
        self._cell = np.empty(E, dtype=np.intp)
        self._Phi = np.empty((E, B, 1))
        self._HX = np.empty((E, self.m, 1))
        self._HAt = np.empty((self.m, E))  # (HA)ᵀ, C order: HA is its Fortran view for dtrsm
        self._Wp = np.empty((self.m, self.m))
        self._Dy = np.empty((E, self.m))
        self._GX = np.empty((self.m, self._Xu.shape[1]))
        self._C = np.eye(E) - 1.0 / E  # centring: C @ M subtracts the ensemble mean of M
        self._mean_w = np.full(E, 1.0 / E)

    @property
    def X(self) -> np.ndarray:
        """The current ensemble in internal order, shape (E, S) (a live buffer, do not keep)."""
        return self._X

    @property
    def reversion_rates(self) -> np.ndarray | None:
        """Copy of each member's reversion target u_j [1/s], shape (E,): the learned rates
        (``learned_rate``), the prior rates (fixed reversion) or None (constant velocity)."""
        if self._learned:
            return self._Xu[:, -1].copy()
        return None if self.velocity_reversion_s is None else self._v0.copy()

    def cached_basis(self, phases: np.ndarray) -> np.ndarray:
        """Φ from the cached table (what h uses) at the phases (shape (P,)), shape (P, B)."""
        t = (np.asarray(phases, dtype=float) + self._PAD) * self._res
        return np.take(self._table, t.astype(np.intp), axis=0, mode="clip")

    def _draw(self) -> tuple[np.ndarray, np.ndarray]:
        """Next step's pre-drawn noise: ε_x ~ N(0, Q) shape (E, 2), ε_y ~ N(0, R) shape (E, m).

        Drawn for a block of steps at once, as one (block, E, 2 + m) array of float32 standard
        normals z, scaled into two contiguous float64 buffers: ε_x = L z[:2] (L lower
        triangular, written out: a stacked (2, 2) matmul costs ten times more), ε_y = √R z[2:]."""
        if self._k >= self._block:
            z32 = self._rng.standard_normal(dtype=np.float32, out=self._z32)
            (l00, _), (l10, l11) = self._L
            ex, z0, z1 = self._noise_x, z32[..., 0], z32[..., 1]
            np.multiply(z0, l00, out=ex[..., 0])
            np.multiply(z0, l10, out=ex[..., 1])
            ex[..., 1] += z1 * l11
            if self._perturbed:
                np.multiply(z32[..., 2:], self._sqrtR, out=self._noise_y)  # float64 (√R is)
            self._k = 0
        k = self._k
        self._k = k + 1
        return self._noise_x[k], self._noise_y[k]

    def _phase_noise_map(self, dt: float) -> np.ndarray:
        """Matrix M (2, 2) turning default-step phase noise into noise for step dt [s]."""
        M = self._noise_maps.get(dt)
        if M is None:
            if self._q == 0:
                M = np.zeros((2, 2))
            else:  # ε' = L' L⁻¹ ε has covariance Q(dt) when ε ~ N(0, Q(default dt))
                L1 = constant_velocity_noise(self._q, dt)
                M = np.linalg.solve(self._L.T, L1.T).T
            self._noise_maps[dt] = M
        return M

    def _reversion(self, dt: float) -> tuple[float, np.ndarray]:
        """Decay e^(−Δt/τ) and φ̇ offset (1 − e^(−Δt/τ))·v, shape (E,), of the mean-reverting
        velocity for step dt [s]."""
        cached = self._reversion_maps.get(dt)
        if cached is None:
            assert self.velocity_reversion_s is not None
            decay = float(np.exp(-dt / self.velocity_reversion_s))
            cached = decay, (1.0 - decay) * self._v0
            self._reversion_maps[dt] = cached
        return cached

    def step(
        self, y: np.ndarray, dt: float | None = None, *, hold: float = 1.0
    ) -> tuple[float, float, np.ndarray]:
        """One predict + correct cycle with observation y, shape (m,); dt [s] overrides the default.

        ``hold`` s ∈ (0, 1] (extension, :mod:`learning.tracking`): the phase advances s·Δt·φ̇
        (φ̇ itself is kept), the phase noise is scaled by √s and R by 1/s², so a disturbed robot's
        own observations neither move the phase nor its weights. 1 is the paper's filter.

        X0 is the state at the *first* observation (φ = 0 is where a demonstration's first sample
        lies), so the first call only corrects; every later call first predicts over dt (the time
        since the previous observation). Predicting before the first correction compared the
        sample at φ = 0 with members one step ahead (Δt φ̇ ≈ 1 % of the task for 1–2 s demos)
        and raised the open-loop phase MAE of 1.5× faster test demos by ≈ 20 % (measured,
        bench/phase_filter_diagnose.py).

        Returns (phase mean, phase variance, mean state in internal order shape (S,)).
        """
        X, m = self._Xu, self.m
        eps_x, eps_y = self._draw()
        h = self._dt
        if dt is not None and dt != h:
            h = float(dt)
            if not h > 0:
                raise ConfigError(f"dt: expected a positive step in seconds, got {dt!r}")
        held = hold != 1.0
        if held and not 0.0 < hold <= 1.0:
            raise ConfigError(f"hold: expected a factor in (0, 1], got {hold!r}")
        if self._first:
            self._first = False
        else:
            self._predict(X, eps_x, h, hold)
        if m:
            # Paper eq. 3: H X = [h(x_1) … h(x_E)], h(x_j) = Φ(φ_j)ᵀ w_j with each member's own φ_j
            # (Φ read from the cached table, cell k holds Φ((k + ½) / resolution − PAD)).
            t = np.add(X[:, 0], self._PAD, out=self._tmp)
            t *= self._res
            np.copyto(self._cell, t, casting="unsafe")  # truncation, as astype(np.intp)
            np.take(self._table, self._cell, axis=0, out=self._Phi[:, :, 0], mode="clip")
            # (E, m, B) @ (E, B, 1): one small product per member, batched.
            HX = np.matmul(self._W_obs, self._Phi, out=self._HX)[:, :, 0]
            # Paper eq. 4: deviations from the mean of h, HA = C HX, kept transposed (C = Cᵀ).
            HAt = np.matmul(HX.T, self._C, out=self._HAt)
            # Paper eq. 5, W = 1/(E−1) HA (HA)ᵀ + R, kept as W' = (E−1) W = HAᵀHA + (E−1) R.
            Wp = np.matmul(HAt, HAt.T, out=self._Wp)
            Wp += self._Rc / (hold * hold) if held else self._Rc  # R / s² while held
            if self._perturbed:
                # Innovation against perturbed observations y + ε_j, ε_j ~ N(0, R) (std √R;
                # held: std √R / s).
                Dy = np.subtract(y, HX, out=self._Dy)
                Dy += eps_y / hold if held else eps_y
            else:
                # DEnKF: y − h̄ − ½ (h_j − h̄) = y − ½ h_j − ½ h̄ per member; through the same
                # update below, the mean moves by K (y − h̄) and each anomaly by −½ K (h_j − h̄).
                h_bar = self._mean_w @ HX
                Dy = np.multiply(HX, -0.5, out=self._Dy)
                Dy += y - 0.5 * h_bar
            # Paper eqs. 6–7, K = 1/(E−1) A (HA)ᵀ W⁻¹, applied in ensemble space: the update
            # X ← X + Dy Kᵀ equals X ← X + T A with T = Dy G, G = W'⁻¹ HAᵀ (one Cholesky
            # solve). The rows of T sum to zero (HA is centred), so T A = T X = Dy (G X): A and
            # the (E, E) matrix T are never formed, O(E·m·S) instead of O(E²·S). W' and HA are
            # not needed afterwards: LAPACK factors W' = L Lᵀ in place (symmetric: W'ᵀ is its
            # Fortran view), then Gᵀ = HA L⁻ᵀ L⁻¹ overwrites HA, two triangular solves from the
            # right (OpenBLAS solves these 2.4× faster than dposv's from the left, measured).
            L, info = dpotrf(Wp.T, lower=1, overwrite_a=1, clean=0)
            if info != 0:
                raise FilterDivergedError(
                    f"innovation covariance: expected positive definite, got LAPACK info={info}"
                )
            Gt = dtrsm(1.0, L, HAt.T, side=1, lower=1, trans_a=1, overwrite_b=1)
            G = dtrsm(1.0, L, Gt, side=1, lower=1, trans_a=0, overwrite_b=1).T
            GX = np.matmul(G, X, out=self._GX)
            # Xᵀ ← Xᵀ + (G X)ᵀ Dyᵀ in place (BLAS dgemm, β = 1, on X's Fortran view).
            dgemm(1.0, GX.T, Dy.T, beta=1.0, c=X.T, overwrite_c=1)
        p = X[:, 0]
        if self.clip_phase:
            np.maximum(p, 0.0, out=p)
            np.minimum(p, 1.0, out=p)
        if self.velocity_bounds is not None:  # (np.clip costs 3× two ufuncs at this size)
            v = X[:, 1]
            np.maximum(v, self.velocity_bounds[0], out=v)
            np.minimum(v, self.velocity_bounds[1], out=v)
        mean = self._mean_w @ self._X
        mu = float(mean[0])
        var = max(float(p @ p) - self.E * mu * mu, 0.0) * self._c
        return mu, var, mean

    def _predict(self, X: np.ndarray, eps_x: np.ndarray, h: float, hold: float = 1.0) -> None:
        """Paper eq. 2 in place on X[:, :2]: x_j ← g(x_j) + ε_x over h [s] (noise on [φ, φ̇]);
        a hold s < 1 advances φ by s·h·φ̇ with noise scaled by √s."""
        if h != self._dt:
            eps_x = eps_x @ self._phase_noise_map(h).T
        if hold != 1.0:
            eps_x = eps_x * np.sqrt(hold)
        p, v = X[:, 0], X[:, 1]
        p += np.multiply(v, hold * h, out=self._tmp)  # constant velocity φ ← φ + s·Δt·φ̇
        if self._learned:  # φ̇ ← u + (φ̇ − u)·e^(−Δt/τ), u the learned rate (extension)
            decay, _ = self._reversion(h)
            u = X[:, -1]
            v -= u
            v *= decay
            v += u
        elif self.velocity_reversion_s is not None:  # φ̇ ← v + (φ̇ − v)·e^(−Δt/τ) (extension)
            decay, bias = self._reversion(h)
            v *= decay
            v += bias
        X[:, :2] += eps_x

    def model_order_weights(self, mean_state: np.ndarray) -> np.ndarray:
        """Mean weights back in model dimension order, shape (D, B)."""
        W = np.empty((self.D, self.B))
        W[self.dim_order] = mean_state[2:].reshape(self.D, self.B)
        return W

    def ensemble(self) -> np.ndarray:
        """Copy of the ensemble in model dimension order, shape (E, 2 + D·B)."""
        X = self.X
        out = np.empty_like(X)
        out[:, :2] = X[:, :2]
        w = out[:, 2:].reshape(self.E, self.D, self.B)
        w[:, self.dim_order] = X[:, 2:].reshape(self.E, self.D, self.B)
        return out
