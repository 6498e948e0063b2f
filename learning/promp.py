"""Probabilistic Movement Primitives (Paraschos et al. 2013) with a fixed phase clock.

The weight distribution p(w) = N(μ_w, Σ_w) over all dimensions (w shape (D·B,), dimension-major)
is fitted to the demonstrations' basis weights. Given an observation y of the observed dimensions
at phase φ, y = H w + v with H = blockdiag(Φ(φ)ᵀ) on the observed blocks and v ~ N(0, R), the
Gaussian conditioning is

    μ⁺ = μ + Σ Hᵀ (R + H Σ Hᵀ)⁻¹ (y − H μ),   Σ⁺ = Σ − Σ Hᵀ (R + H Σ Hᵀ)⁻¹ H Σ.

The baseline of paper Table II conditions the prior on the *current* observation at the clock
phase; the clock runs at a constant speed whose duration is drawn uniformly across the training
demonstrations' durations ("fixed phase progression").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import scipy.linalg

from learning.basis import BasisKind, BasisSpec
from learning.enbip import EnBIP
from learning.errors import ConfigError, ModelFileError, ShapeError
from learning.modelio import load_model_file, save_model_file
from learning.policy import PolicyOutput, check_step


@dataclass(frozen=True, kw_only=True)
class ProMP:
    """Gaussian weight distribution over all dimensions plus the demos' durations."""

    base: EnBIP
    """The basis decomposition (weights per demo, durations, R) shared with EnBIP."""
    mean_w: np.ndarray
    """μ_w, shape (D·B,)."""
    cov_w: np.ndarray
    """Σ_w (sample covariance + ridge), shape (D·B, D·B)."""

    @classmethod
    def fit(
        cls,
        demos: Sequence[np.ndarray],
        *,
        dim_names: Sequence[str],
        basis: BasisKind = "gaussian",
        n_basis: int = 10,
        dt: float = 0.01,
        durations: Sequence[float] | None = None,
        cov_ridge: float = 1e-6,
    ) -> ProMP:
        """Fit on demonstrations (each shape (T_i, D)); ``cov_ridge`` is added relative to tr Σ."""
        base = EnBIP.fit(
            demos, dim_names=dim_names, basis=basis, n_basis=n_basis, dt=dt, durations=durations
        )
        return cls.from_base(base, cov_ridge=cov_ridge)

    @classmethod
    def from_base(cls, base: EnBIP, *, cov_ridge: float = 1e-6) -> ProMP:
        """Build from an existing basis decomposition."""
        Wf = base.weights.reshape(base.n_demos, -1)
        mu = Wf.mean(axis=0)
        cov = np.cov(Wf, rowvar=False, ddof=1) if base.n_demos > 1 else np.zeros((mu.size,) * 2)
        cov = np.atleast_2d(cov)
        cov.flat[:: cov.shape[0] + 1] += cov_ridge * max(float(np.trace(cov)) / mu.size, 1e-12)
        return cls(base=base, mean_w=mu, cov_w=cov)

    @property
    def spec(self) -> BasisSpec:
        return self.base.spec

    @property
    def dim_names(self) -> tuple[str, ...]:
        return self.base.dim_names

    def condition(
        self, phase: float, observed: np.ndarray, y: np.ndarray, *, noise_scale: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior (μ⁺ shape (D·B,), Σ⁺ shape (D·B, D·B)) given y (shape (m,)) at ``phase``.

        Weights model the data minus ``base.offset``: value_d(φ) = Φ(φ)ᵀ w^d + offset_d.
        """
        D, B = len(self.dim_names), self.spec.n_basis
        obs = np.asarray(observed, dtype=int)
        y = np.asarray(y, dtype=float)
        if y.shape != obs.shape:
            raise ShapeError(f"y: expected shape {obs.shape}, got {y.shape}")
        y = y - self.base.offset[obs]
        Phi = self.spec.evaluate(min(max(phase, 0.0), 1.0))[0]  # (B,)
        cols = (obs[:, None] * B + np.arange(B)).ravel()
        H = np.zeros((obs.size, D * B))
        H[np.repeat(np.arange(obs.size), B), cols] = np.tile(Phi, obs.size)
        HS = H @ self.cov_w  # (m, D·B)
        S = HS @ H.T
        S.flat[:: obs.size + 1] += self.base.R[obs] * noise_scale
        cf = scipy.linalg.cho_factor(S)
        mu = self.mean_w + HS.T @ scipy.linalg.cho_solve(cf, y - H @ self.mean_w)
        cov = self.cov_w - HS.T @ scipy.linalg.cho_solve(cf, HS)
        return mu, cov

    def save(self, path: str | Path) -> Path:
        """npz + JSON; the covariance is recomputed from the stored per-demo weights on load."""
        return save_model_file(
            path, kind="promp", meta=_base_meta(self.base),
            arrays={"weights": self.base.weights, "durations": self.base.durations,
                    "R": self.base.R, "offset": self.base.offset, "cov_w": self.cov_w},
        )  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> ProMP:
        """Read a file written by :meth:`save`; bad files raise ModelFileError naming the file."""
        header, arrays = load_model_file(path, kind="promp")
        return cls.from_file_contents(path, header, arrays)

    @classmethod
    def from_file_contents(
        cls, path: str | Path, header: dict[str, Any], arrays: dict[str, np.ndarray]
    ) -> ProMP:
        base = EnBIP.from_file_contents(path, header, arrays)
        n = base.weights.shape[1] * base.weights.shape[2]
        cov = arrays.get("cov_w")
        if cov is None or cov.shape != (n, n) or not np.all(np.isfinite(cov)):
            got = None if cov is None else cov.shape
            raise ModelFileError(f"{path}: expected array 'cov_w' of shape ({n}, {n}), got {got}")
        Wf = base.weights.reshape(base.n_demos, -1)
        return cls(base=base, mean_w=Wf.mean(axis=0), cov_w=cov.astype(float))


def _base_meta(base: EnBIP) -> dict[str, Any]:
    return {
        "dim_names": list(base.dim_names),
        "basis": {"kind": base.spec.kind, "n_basis": base.spec.n_basis, "width": base.spec.width},
        "phase_noise": base.phase_noise,
        "dt": base.dt,
    }


class PhaseClock(Protocol):
    """Source of the phase for a ProMP policy."""

    def reset(self, rng: np.random.Generator) -> None: ...

    def update(self, y: np.ndarray, dt: float) -> float: ...


class FixedClock:
    """Constant-speed phase: φ = t / T with T ~ U(min duration, max duration) drawn per run."""

    def __init__(self, durations: np.ndarray) -> None:
        self.lo, self.hi = float(np.min(durations)), float(np.max(durations))
        self.duration = 0.5 * (self.lo + self.hi)
        self.t = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        self.duration = float(rng.uniform(self.lo, self.hi))
        self.t = 0.0

    def update(self, y: np.ndarray, dt: float) -> float:
        self.t += dt
        return min(self.t / self.duration, 1.0)


class ProMPPolicy:
    """ProMP conditioned each tick on the current observation at the phase of ``clock``.

    The control is the conditioned mean of the control dimensions at φ + lookahead / T̄ (lookahead
    [s], T̄ the mean demo duration).
    """

    def __init__(
        self,
        model: ProMP,
        *,
        observed: Sequence[str],
        controls: Sequence[str],
        clock: PhaseClock | None = None,
        name: str = "promp",
        lookahead: float = 0.0,
        noise_scale: float = 1.0,
        seed: int = 0,
        on_phase: Callable[[float], None] | None = None,
    ) -> None:
        if lookahead < 0:
            raise ConfigError(f"lookahead: expected >= 0 s, got {lookahead}")
        self.model, self.name = model, name
        self.observed, self.controls = tuple(observed), tuple(controls)
        self.inputs = self.observed
        self._obs = model.base.index(self.observed)
        self._ctrl = model.base.index(self.controls)
        self.clock: PhaseClock = clock if clock is not None else FixedClock(model.base.durations)
        self._dphi = lookahead / float(np.mean(model.base.durations))
        self.noise_scale = noise_scale
        self.on_phase = on_phase
        B = model.spec.n_basis
        cols = (self._obs[:, None] * B + np.arange(B)).ravel()
        ccols = (self._ctrl[:, None] * B + np.arange(B)).ravel()
        m = self._obs.size
        # Precomputed blocks: Σ[obs blocks, obs blocks] (m, B, m, B), Σ[ctrl, obs] (c, B, m, B).
        self._S_oo = model.cov_w[np.ix_(cols, cols)].reshape(m, B, m, B)
        self._S_co = model.cov_w[np.ix_(ccols, cols)].reshape(self._ctrl.size, B, m, B)
        self._mu_o = model.mean_w[cols].reshape(m, B)
        self._mu_c = model.mean_w[ccols].reshape(self._ctrl.size, B)
        self._R = model.base.R[self._obs] * noise_scale
        self._off_o = model.base.offset[self._obs]
        self._off_c = model.base.offset[self._ctrl]
        self.reset(seed=seed)

    def reset(self, *, seed: int) -> None:
        self.clock.reset(np.random.default_rng(seed))

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        y = check_step(self.name, y, len(self.observed), dt)
        phi = self.clock.update(y, dt)
        if self.on_phase is not None:
            self.on_phase(phi)
        spec = self.model.spec
        Phi = spec.evaluate(phi)[0]
        Phi_next = spec.evaluate(min(phi + self._dphi, 1.0))[0]
        # H Σ Hᵀ + R over the observed blocks, and Σ_ctrl,obs Hᵀ, with H = blockdiag(Φ(φ)ᵀ).
        S = np.einsum("b,ibjc,c->ij", Phi, self._S_oo, Phi)
        S.flat[:: S.shape[0] + 1] += self._R
        SCH = np.einsum("kbjc,c->kbj", self._S_co, Phi)  # (c, B, m)
        innov = y - self._off_o - self._mu_o @ Phi
        a = scipy.linalg.cho_solve(scipy.linalg.cho_factor(S), innov)  # (R + HΣHᵀ)⁻¹ (y − Hμ)
        mu_c = self._mu_c + SCH @ a  # conditioned control weights, (c, B)
        return PolicyOutput(
            control=mu_c @ Phi_next + self._off_c, phase_mean=phi, phase_var=float("nan")
        )
