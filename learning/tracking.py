"""Disturbance-aware phase progression: the demos' tracking deviation and a phase-stopping factor.

A policy observing its own robot cannot tell from joint angles alone whether the robot is behind
because it is slow, because it is held, or because the demonstrations dwelt there. What it can
tell is whether the robot is *where it was told to be*: the deviation e = p_tcp − p_ref between
the measured tool position and the admittance reference. In the demonstrations e follows a
pattern (tracking lag while moving, contact during insertion); a push, an obstruction or a jam
drives it outside that pattern. :class:`TrackingModel` learns the pattern per phase from the
demos' ``tcp_pose`` and ``ref_pose`` columns, and :meth:`TrackingModel.hold` turns the excess
deviation into a factor s ∈ (0, 1] that scales the phase advance and the weight of the robot's
own observations (extension of the paper's model, after the "phase stopping" of dynamic movement
primitives, Ijspeert et al. 2013, eq. 2.21: τ ẋ = −α x / (1 + α_e ‖ỹ − y‖²)).

    e_a(φ) ≈ μ_a(φ) ± σ_a(φ) per arm a (3-vectors [m]), z = max_a (‖e_a‖ − ‖μ_a(φ)‖) / σ_a(φ),
    s = 1 / (1 + max(0, z − z₀)²).

Only a tool *further* from its reference than the demos' counts: a robot that tracks better than
the demonstrations did (its references' velocity fed forward where the demos had static targets)
is not disturbed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from learning.errors import ConfigError, ShapeError

SIGMA_FLOOR_M = 1e-3
"""Smallest per-phase deviation spread [m]: below the task tolerance and above the controller's
numerical noise, so perfectly repeatable scripted demos do not make the hold hair-triggered."""
DEADBAND_Z = 3.0
"""Normalised deviation z₀ below which the phase runs freely (3σ of the demos' own spread)."""
N_BINS = 25
"""Phase bins of the deviation statistics over [0, 1]."""
MIN_HOLD = 1e-3
"""Smallest factor :meth:`TrackingModel.hold` returns: R / s² stays finite (R × 10⁶ at most)."""


def position_columns(n_arms: int) -> np.ndarray:
    """Indices of the x, y, z columns of each arm in a stacked (n_arms·7) pose row, shape (3·n,)."""
    return (7 * np.arange(n_arms)[:, None] + np.arange(3)).ravel()


@dataclass(frozen=True, kw_only=True)
class TrackingModel:
    """Per-phase statistics of the demos' tracking deviation p_tcp − p_ref."""

    mu: np.ndarray
    """Mean deviation per phase bin and arm, shape (N_BINS, n_arms, 3) [m]."""
    sigma: np.ndarray
    """Deviation spread per phase bin and arm (RMS about mu, floored, widened over neighbouring
    bins), shape (N_BINS, n_arms) [m]."""
    deadband_z: float = DEADBAND_Z
    """Normalised deviation below which the phase is not held [-]."""

    def __post_init__(self) -> None:
        if self.mu.ndim != 3 or self.mu.shape[2] != 3 or self.sigma.shape != self.mu.shape[:2]:
            raise ShapeError(
                f"tracking model: expected mu (bins, arms, 3) and sigma (bins, arms), got "
                f"{self.mu.shape} and {self.sigma.shape}"
            )
        if not np.all(self.sigma > 0) or not np.all(np.isfinite(self.mu)):
            raise ShapeError("tracking model: expected finite mu and positive sigma")
        if not self.deadband_z >= 0:
            raise ConfigError(f"deadband_z: expected >= 0, got {self.deadband_z!r}")

    @property
    def n_arms(self) -> int:
        return int(self.mu.shape[1])

    @classmethod
    def fit(
        cls, tcp: Sequence[np.ndarray], ref: Sequence[np.ndarray], *, n_bins: int = N_BINS
    ) -> TrackingModel:
        """Fit from demos: ``tcp[i]`` and ``ref[i]`` of shape (T_i, n_arms·7), phase = t / T_i."""
        if len(tcp) != len(ref) or not tcp:
            raise ShapeError(
                f"tracking fit: expected matching demo lists, got {len(tcp)} and {len(ref)}"
            )
        E, P = [], []
        n_arms = None
        for i, (a, b) in enumerate(zip(tcp, ref, strict=True)):
            a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
            if a.shape != b.shape or a.ndim != 2 or a.shape[1] % 7 or a.shape[0] < 2:
                raise ShapeError(
                    f"demo {i}: expected tcp and ref of one shape (T, n_arms·7), got "
                    f"{a.shape}, {b.shape}"
                )
            n = a.shape[1] // 7
            if n_arms is not None and n != n_arms:
                raise ShapeError(f"demo {i}: expected {n_arms} arms, got {n}")
            n_arms = n
            cols = position_columns(n)
            E.append((a[:, cols] - b[:, cols]).reshape(-1, n, 3))
            P.append(np.linspace(0.0, 1.0, a.shape[0]))
        assert n_arms is not None
        e, p = np.concatenate(E), np.concatenate(P)
        k = np.minimum((p * n_bins).astype(int), n_bins - 1)
        mu = np.zeros((n_bins, n_arms, 3))
        sig = np.full((n_bins, n_arms), SIGMA_FLOOR_M)
        for j in range(n_bins):
            ej = e[k == j]
            if len(ej):
                mu[j] = ej.mean(axis=0)
                sig[j] = np.sqrt(np.mean(np.sum((ej - mu[j]) ** 2, axis=2), axis=0))
        # The phase estimate is uncertain by about a bin: take the wider neighbour.
        wide = sig.copy()
        wide[1:] = np.maximum(wide[1:], sig[:-1])
        wide[:-1] = np.maximum(wide[:-1], sig[1:])
        return cls(mu=mu, sigma=np.maximum(wide, SIGMA_FLOOR_M))

    def z(self, phase: float, deviation: np.ndarray) -> float:
        """Normalised excess distance of ``deviation`` (shape (n_arms, 3) [m]) at ``phase`` [-]."""
        n_bins = self.mu.shape[0]
        j = min(max(int(phase * n_bins), 0), n_bins - 1)
        far = np.linalg.norm(deviation, axis=1) - np.linalg.norm(self.mu[j], axis=1)
        return float((far / self.sigma[j]).max())

    def hold(self, phase: float, deviation: np.ndarray) -> float:
        """Phase-stopping factor s = 1 / (1 + max(0, z − z₀)²) ∈ [MIN_HOLD, 1]."""
        x = max(0.0, self.z(phase, deviation) - self.deadband_z)
        return max(1.0 / (1.0 + x * x), MIN_HOLD)
