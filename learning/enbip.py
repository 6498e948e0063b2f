"""Ensemble Bayesian Interaction Primitives (paper, "Bayesian Interaction Primitives").

``EnBIP.fit`` decomposes every demonstration (shape (T_i, D)) into basis weights w_i (shape (D, B)),
records its duration [s] (the phase-velocity prior φ̇_i = 1 / duration_i) and estimates the
per-dimension observation noise R from the fit residuals. ``model.filter(observed=...)`` starts an
EnKF (:mod:`learning.enkf`) whose ensemble is formed from the demonstrations, s = [φ, φ̇, w].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from learning.basis import BasisKind, BasisSpec, Criterion, fit_weights, select_basis
from learning.enkf import PhaseEnKF, Update
from learning.errors import ConfigError, DimensionNameError, ShapeError, check_finite
from learning.modelio import load_model_file, require, save_model_file

ExtraMembers = Literal["gaussian"]


def _check_demos(demos: Sequence[np.ndarray], dim_names: Sequence[str]) -> list[np.ndarray]:
    if len(demos) < 2:
        raise ShapeError(f"demos: expected at least 2 demonstrations, got {len(demos)}")
    D = len(dim_names)
    if len(set(dim_names)) != D:
        raise DimensionNameError(f"dim_names: expected distinct names, got {list(dim_names)}")
    out = []
    for i, Y in enumerate(demos):
        Y = np.asarray(Y, dtype=float)
        if Y.ndim != 2 or Y.shape[1] != D or Y.shape[0] < 2:
            raise ShapeError(f"demo {i}: expected shape (T >= 2, {D}), got {Y.shape}")
        check_finite(f"demo {i}", Y)
        out.append(Y)
    return out


class PhaseEstimate:
    """One EnKF step's output: phase moments and the posterior-mean trajectory.

    Attributes: ``phase_mean`` (ensemble mean of φ ∈ [0, 1]), ``phase_var`` (its variance),
    ``phase_velocity`` (mean φ̇ [1/s]). A light ``__slots__`` class: one is built per filter step.
    """

    __slots__ = ("_filter", "_mean", "phase_mean", "phase_var", "phase_velocity")

    def __init__(self, phase_mean: float, phase_var: float, mean: np.ndarray, filt: EnBIPFilter):
        self.phase_mean = phase_mean
        self.phase_var = phase_var
        self.phase_velocity = float(mean[1])
        self._mean = mean
        self._filter = filt

    def __repr__(self) -> str:
        return (
            f"PhaseEstimate(phase_mean={self.phase_mean:.4f}, phase_var={self.phase_var:.3g}, "
            f"phase_velocity={self.phase_velocity:.4f})"
        )

    @property
    def weights(self) -> np.ndarray:
        """Posterior mean weights in model dimension order, shape (D, B)."""
        return self._filter.enkf.model_order_weights(self._mean)

    def predict(self, phases: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """Posterior-mean trajectory Φ(φ)ᵀ w at the phases (clipped to [0, 1]), shape (P, D)."""
        phi = np.clip(np.atleast_1d(np.asarray(phases, dtype=float)), 0.0, 1.0)
        m = self._filter.model
        trajectory: np.ndarray = m.spec.evaluate(phi) @ self.weights.T + m.offset
        return trajectory

    def trajectory(self, n: int = 50) -> tuple[np.ndarray, np.ndarray]:
        """Prediction from the current phase to 1: (phases shape (n,), values shape (n, D))."""
        phases = np.linspace(min(max(self.phase_mean, 0.0), 1.0), 1.0, n)
        return phases, self.predict(phases)

    def control(self, *, lookahead: float = 0.0) -> np.ndarray:
        """Prediction at φ + lookahead·φ̇ (lookahead [s], ≥ 0) for every dimension, shape (D,)."""
        if lookahead < 0:
            raise ConfigError(f"lookahead: expected >= 0 s, got {lookahead}")
        control: np.ndarray = self.predict(
            self.phase_mean + lookahead * max(self.phase_velocity, 0.0)
        )[0]
        return control


class EnBIPFilter:
    """A running EnBIP phase/weight filter over a fixed set of observed dimensions."""

    def __init__(self, model: EnBIP, enkf: PhaseEnKF, observed: tuple[str, ...]) -> None:
        self.model, self.enkf, self.observed = model, enkf, observed
        self._m = len(observed)
        self._offset = model.offset[model.index(observed)]

    def step(self, y: np.ndarray, dt: float | None = None, *, hold: float = 1.0) -> PhaseEstimate:
        """Filter one observation y (shape (len(observed),)); dt [s] overrides the default step;
        ``hold`` ∈ (0, 1] slows the phase and discounts y (see :meth:`PhaseEnKF.step`)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self._m,):
            raise ShapeError(f"observation: expected shape ({self._m},), got {y.shape}")
        if not np.isfinite(y).all():
            raise ShapeError(f"observation: expected finite values, got {y}")
        mu, var, mean = self.enkf.step(y - self._offset, dt, hold=hold)
        return PhaseEstimate(mu, var, mean, self)


@dataclass(frozen=True, kw_only=True)
class EnBIP:
    """A fitted EnBIP: per-demo weights, durations and noise, ready to filter."""

    spec: BasisSpec
    """The basis Φ shared by all dimensions."""
    dim_names: tuple[str, ...]
    """Names of the D model dimensions, e.g. ``"joint_pos[3]"``."""
    weights: np.ndarray
    """Per-demonstration weights, shape (N, D, B)."""
    durations: np.ndarray
    """Demonstration durations [s], shape (N,)."""
    R: np.ndarray
    """Observation noise variance per dimension (mean squared fit residual), shape (D,)."""
    offset: np.ndarray
    """Per-dimension offset removed before the basis fit (mean over all samples), shape (D,):
    Y^d ≈ Φᵀ w^d + offset_d. Gaussian bumps cannot hold a constant at the ends of [0, 1]
    (a −2.27 rad joint was off by 80 mrad at φ = 1 without it, 0.4 mrad with it)."""
    phase_noise: float
    """Process-noise spectral density q on [φ, φ̇] [1/s³]."""
    dt: float
    """Default filter step [s] (the demonstrations' sample interval)."""

    @classmethod
    def fit(
        cls,
        demos: Sequence[np.ndarray],
        *,
        dim_names: Sequence[str],
        basis: BasisKind = "gaussian",
        n_basis: int = 10,
        width: float | None = None,
        ridge: float = 1e-6,
        dt: float = 0.01,
        durations: Sequence[float] | None = None,
        noise_scale: float = 1.0,
        phase_noise: float | None = None,
        criterion: Criterion | None = None,
        candidates: Sequence[BasisSpec] | None = None,
    ) -> EnBIP:
        """Fit on demonstrations (each shape (T_i, D), sampled every dt [s]).

        ``durations`` [s] override (T_i − 1)·dt. ``criterion`` ("aic"/"bic") selects the basis among
        ``candidates`` (default: the three kinds × B ∈ {5, 10, 15}). ``phase_noise`` None → q =
        max(Var φ̇, (0.1 mean φ̇)²) / mean duration: the phase velocity may wander by about its
        prior spread over one task.
        """
        Ys = _check_demos(demos, dim_names)
        if not dt > 0:
            raise ConfigError(f"dt: expected a positive sample interval [s], got {dt!r}")
        if not noise_scale > 0:
            raise ConfigError(f"noise_scale: expected > 0, got {noise_scale!r}")
        spec = BasisSpec(kind=basis, n_basis=n_basis, width=width)
        if criterion is not None:
            cands = candidates or [
                BasisSpec(kind=k, n_basis=b)
                for k in ("gaussian", "sigmoidal", "polynomial")
                for b in (5, 10, 15)
            ]
            spec, _ = select_basis(Ys, cands, criterion=criterion, ridge=ridge)
        offset = np.concatenate(Ys).mean(axis=0)
        Ys = [Y - offset for Y in Ys]
        fits = [fit_weights(Y, spec, ridge=ridge) for Y in Ys]
        W = np.stack([f.W for f in fits])  # (N, D, B)
        if durations is None:
            dur = np.array([(Y.shape[0] - 1) * dt for Y in Ys])
        else:
            dur = np.asarray(durations, dtype=float)
            if dur.shape != (len(Ys),) or np.any(dur <= 0):
                raise ShapeError(f"durations: expected {len(Ys)} positive values, got {dur}")
        n = float(sum(f.n_samples for f in fits))
        R = np.sum([f.rss for f in fits], axis=0) / n
        spread = np.var(np.concatenate(Ys), axis=0)
        R = noise_scale * np.maximum(R, 1e-6 * spread + 1e-12)
        if phase_noise is None:
            v = 1.0 / dur
            phase_noise = float(max(np.var(v), (0.1 * v.mean()) ** 2) / dur.mean())
        return cls(
            spec=spec, dim_names=tuple(dim_names), weights=W, durations=dur, R=R, offset=offset,
            phase_noise=float(phase_noise), dt=float(dt),
        )  # fmt: skip

    @property
    def n_demos(self) -> int:
        """Number of training demonstrations N."""
        return int(self.weights.shape[0])

    def index(self, names: Sequence[str]) -> np.ndarray:
        """Model dimension indices of ``names``, shape (len(names),)."""
        lookup = {n: i for i, n in enumerate(self.dim_names)}
        missing = [n for n in names if n not in lookup]
        if missing:
            raise DimensionNameError(
                f"dimension names: expected names of this model (e.g. {self.dim_names[:3]}), "
                f"got unknown {missing}"
            )
        if len(set(names)) != len(names):
            raise DimensionNameError(f"dimension names: expected distinct names, got {list(names)}")
        return np.array([lookup[n] for n in names], dtype=int)

    def prior_states(self) -> np.ndarray:
        """The demonstrations as states [φ=0, φ̇_i, w_i], shape (N, 2 + D·B)."""
        N = self.n_demos
        return np.concatenate(
            [np.zeros((N, 1)), (1.0 / self.durations)[:, None], self.weights.reshape(N, -1)], axis=1
        )

    def initial_ensemble(
        self, ensemble_size: int | None, rng: np.random.Generator,
        extra: ExtraMembers = "gaussian",
    ) -> np.ndarray:  # fmt: skip
        """Initial ensemble X_0, shape (E, 2 + D·B), E = N by default.

        E ≤ N: E distinct demonstrations drawn at random. E > N: all N demonstrations plus E − N
        members drawn from the Gaussian fitted to [φ̇, w] (mean and sample covariance, sampled as
        mean + z·A/√(N−1) with z ~ N(0, I_N) so the low-rank covariance is reproduced exactly).
        """
        X = self.prior_states()
        N = self.n_demos
        E = N if ensemble_size is None else int(ensemble_size)
        if E < 2:
            raise ConfigError(f"ensemble_size: expected at least 2, got {ensemble_size}")
        if extra != "gaussian":
            raise ConfigError(f"extra members: expected 'gaussian', got {extra!r}")
        if E <= N:
            return X[rng.choice(N, size=E, replace=False)].copy()
        mu = X.mean(axis=0)
        A = X - mu
        Z = rng.standard_normal((E - N, N)) / np.sqrt(N - 1)
        extra_X = mu + Z @ A
        extra_X[:, 0] = 0.0
        extra_X[:, 1] = np.maximum(extra_X[:, 1], 0.2 * mu[1])  # phase must move forward
        return np.concatenate([X, extra_X])

    def filter(
        self,
        *,
        observed: Sequence[str],
        ensemble_size: int | None = None,
        seed: int = 0,
        dt: float | None = None,
        noise_scale: float = 1.0,
        phase_noise: float | None = None,
        clip_phase: bool = True,
        velocity_bounds: tuple[float, float] | None = None,
        velocity_reversion_s: float | None = None,
        learned_rate: bool = False,
        update: Update = "deterministic",
    ) -> EnBIPFilter:
        """Start a filter observing the named dimensions (the rest are latent).

        ``dt`` [s] default step (None → the training sample interval); ``noise_scale`` multiplies R
        of the observed dimensions; ``phase_noise`` overrides q [1/s³]; ``velocity_bounds``
        [1/s] clips the members' phase velocity (None: unbounded); ``velocity_reversion_s`` [s]
        makes φ̇ revert to each member's prior rate (None: the paper's constant velocity), or with
        ``learned_rate`` to a rate the filter estimates; ``update`` the analysis step,
        deterministic (DEnKF) or the paper's perturbed observations
        (:class:`learning.enkf.PhaseEnKF`).
        """
        observed = tuple(observed)
        idx = self.index(observed)
        rng = np.random.default_rng(seed)
        enkf = PhaseEnKF(
            self.initial_ensemble(ensemble_size, rng),
            spec=self.spec,
            observed=idx,
            R=self.R[idx] * noise_scale,
            q=self.phase_noise if phase_noise is None else phase_noise,
            dt=self.dt if dt is None else dt,
            rng=rng,
            clip_phase=clip_phase,
            velocity_bounds=velocity_bounds,
            velocity_reversion_s=velocity_reversion_s,
            learned_rate=learned_rate,
            update=update,
        )
        return EnBIPFilter(self, enkf, observed)

    def mean_trajectory(self, phases: np.ndarray) -> np.ndarray:
        """Prior mean trajectory at the phases, shape (P, D)."""
        trajectory: np.ndarray = (
            self.spec.evaluate(phases) @ self.weights.mean(axis=0).T + self.offset
        )
        return trajectory

    # --- persistence -----------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write npz + JSON header (see :mod:`learning.modelio`); returns the path written."""
        return save_model_file(
            path,
            kind="enbip",
            meta={
                "dim_names": list(self.dim_names),
                "basis": {
                    "kind": self.spec.kind,
                    "n_basis": self.spec.n_basis,
                    "width": self.spec.width,
                },
                "phase_noise": self.phase_noise,
                "dt": self.dt,
            },
            arrays={
                "weights": self.weights,
                "durations": self.durations,
                "R": self.R,
                "offset": self.offset,
            },
        )

    @classmethod
    def load(cls, path: str | Path) -> EnBIP:
        """Read a file written by :meth:`save`; a bad file raises ModelFileError naming it."""
        header, arrays = load_model_file(path, kind="enbip")
        return cls.from_file_contents(path, header, arrays)

    @classmethod
    def from_file_contents(
        cls, path: str | Path, header: dict[str, Any], arrays: dict[str, np.ndarray]
    ) -> EnBIP:
        """Validate and build from a loaded header and arrays (used by the registry)."""
        from learning.errors import ModelFileError

        require(
            path, header, arrays,
            meta={"dim_names": list, "basis": dict, "phase_noise": (int, float),
                  "dt": (int, float)},
            shapes={"weights": (None, None, None), "durations": (None,), "R": (None,),
                    "offset": (None,)},
        )  # fmt: skip
        b = header["basis"]
        try:
            spec = BasisSpec(kind=b["kind"], n_basis=int(b["n_basis"]), width=b.get("width"))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(
                f"{path}: expected a valid basis header, got {b!r} ({exc})"
            ) from exc
        W = arrays["weights"].astype(float)
        N, D, B = W.shape
        names = header["dim_names"]
        if (
            len(names) != D or spec.n_basis != B or arrays["durations"].shape != (N,)
            or arrays["R"].shape != (D,) or arrays["offset"].shape != (D,)
            or not all(isinstance(n, str) for n in names)
        ):  # fmt: skip
            raise ModelFileError(
                f"{path}: expected weights (N, {len(names)}, {spec.n_basis}), durations (N,), R "
                f"({len(names)},); got {W.shape}, {arrays['durations'].shape}, {arrays['R'].shape}"
            )
        return cls(
            spec=spec, dim_names=tuple(names), weights=W,
            durations=arrays["durations"].astype(float), R=arrays["R"].astype(float),
            offset=arrays["offset"].astype(float),
            phase_noise=float(header["phase_noise"]), dt=float(header["dt"]),
        )  # fmt: skip
