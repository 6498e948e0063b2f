"""A synthetic multi-dimensional task with known phase, for tests and benchmarks.

Every dimension is a smooth function of phase whose amplitude and offset vary per demonstration
through a shared latent "style" vector, so observed dimensions carry information about latent ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class SyntheticTask:
    """Generator of demonstrations y(φ) with per-demo style and duration."""

    n_dims: int = 4
    """Number of dimensions D."""
    dt: float = 0.01
    """Sample interval [s]."""
    duration_range: tuple[float, float] = (4.0, 8.0)
    """Uniform range of the demonstration durations [s]."""
    noise_std: float = 0.01
    """Standard deviation of the additive measurement noise."""
    style_std: float = 0.15
    """Standard deviation of the per-demo style variables."""
    seed: int = 0
    """Seed of the task's fixed shape parameters."""

    def _shape(self) -> tuple[np.ndarray, ...]:
        rng = np.random.default_rng(self.seed)
        D = self.n_dims
        return (
            rng.uniform(0.5, 1.5, D),  # amplitude
            rng.uniform(0.5, 1.5, D),  # frequency [cycles per task]
            rng.uniform(0, 2 * np.pi, D),  # phase offset
            rng.uniform(-1, 1, D),  # linear trend
            rng.normal(0, 1, (D, 2)),  # style loadings
        )

    def values(self, phases: np.ndarray, style: np.ndarray) -> np.ndarray:
        """Noise-free trajectory at the phases for a style (shape (2,)), shape (P, D)."""
        a, f, p, b, L = self._shape()
        phi = np.asarray(phases, dtype=float)[:, None]
        gain = 1.0 + L @ style  # (D,)
        y: np.ndarray = gain * a * np.sin(2 * np.pi * f * phi + p) + b * phi + 0.5 * (L @ style)
        return y

    def sample(self, n: int, rng: np.random.Generator) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """n demonstrations (each shape (T_i, D)) and their true phases (each shape (T_i,))."""
        demos, phases = [], []
        for _ in range(n):
            T = round(rng.uniform(*self.duration_range) / self.dt) + 1
            phi = np.linspace(0.0, 1.0, T)
            style = rng.normal(0.0, self.style_std, 2)
            Y = self.values(phi, style) + rng.normal(0.0, self.noise_std, (T, self.n_dims))
            demos.append(Y)
            phases.append(phi)
        return demos, phases

    def dim_names(self) -> list[str]:
        """Standard names ``"y[i]"`` of the dimensions."""
        return [f"y[{i}]" for i in range(self.n_dims)]
