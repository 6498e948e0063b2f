"""Building blocks of the synthetic operator's hand: minimum-jerk sub-movements, physiological
tremor and delayed visual feedback.

- A sub-movement is a minimum-jerk displacement d s(τ), s = 10τ³ − 15τ⁴ + 6τ⁵ (Flash & Hogan
  1985); aimed movements are a primary sub-movement plus corrective ones (Meyer et al. 1988).
- Correction durations follow Fitts' law in the Shannon form T = a + b log2(1 + D/W)
  (MacKenzie 1992).
- Tremor is band-limited noise: a random-phase multisine with K components in f₀ ± 2 Hz, the
  8–12 Hz physiological tremor band (Elble & Koller 1990).
- Perception returns the bracket pose of ``delay_s`` ago (visual reaction time 0.15–0.3 s).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim.planner import _min_jerk1


@dataclass(frozen=True)
class SubMovement:
    """A minimum-jerk displacement ``d`` (3,) [m] from time ``t0`` [s] over ``T`` [s]."""

    t0: float
    """Start [s]."""
    T: float
    """Duration [s]."""
    d: np.ndarray
    """Displacement (3,) [m], world frame."""

    def at(self, t: float) -> np.ndarray:
        """Displacement reached at time ``t`` [s] (0 before, ``d`` after), shape (3,)."""
        return self.d * _min_jerk1((t - self.t0) / self.T)

    def done(self, t: float) -> bool:
        """Whether the sub-movement has ended at ``t`` [s]."""
        return t >= self.t0 + self.T


def fitts_time(distance_m: float, width_m: float, a_s: float, b_s: float) -> float:
    """Movement time T = a + b log2(1 + D/W) [s] for distance D and target width W [m]."""
    return a_s + b_s * math.log2(1.0 + distance_m / width_m)


class Tremor:
    """Band-limited noise of RMS ``rms`` per axis: K sinusoids at f₀ ± 2 Hz, random phases."""

    def __init__(
        self, rng: np.random.Generator, f0_hz: float, rms: float, dims: int = 3, k: int = 4
    ) -> None:
        self.omega = 2 * np.pi * rng.uniform(f0_hz - 2.0, f0_hz + 2.0, (k, dims))
        self.phase = rng.uniform(0.0, 2 * np.pi, (k, dims))
        self.amp = rms * math.sqrt(2.0 / k)  # RMS of K unit sinusoids is sqrt(K / 2)

    def __call__(self, t: float) -> np.ndarray:
        """Tremor at time ``t`` [s], shape (dims,)."""
        tremor: np.ndarray = self.amp * np.sin(self.omega * t + self.phase).sum(axis=0)
        return tremor


class DelayedView:
    """What the operator sees: bracket poses, returned ``delay_s`` late."""

    def __init__(self, delay_s: float, history_s: float = 0.2) -> None:
        self.delay_s = float(delay_s)
        self.history_s = float(history_s)
        self._seen: deque[tuple[float, np.ndarray]] = deque()

    def add(self, t: float, pose: np.ndarray) -> None:
        """The bracket pose (7,) at time ``t`` [s]."""
        self._seen.append((float(t), pose))

    def _index(self, t: float) -> int:
        """Index of the newest pose at least ``delay_s`` old at ``t`` (0 early on)."""
        s, t_seen = self._seen, t - self.delay_s
        while len(s) > 2 and s[1][0] <= t_seen - self.history_s:
            s.popleft()
        i = 0
        while i + 1 < len(s) and s[i + 1][0] <= t_seen:
            i += 1
        return i

    def pose(self, t: float) -> np.ndarray:
        """The bracket pose seen at ``t`` [s], (7,)."""
        return self._seen[self._index(t)][1]

    def speed(self, t: float) -> float:
        """Seen bracket speed [m/s] over the ``history_s`` up to the seen instant (0 early on)."""
        i = self._index(t)
        (t0, p0), (t1, p1) = self._seen[0], self._seen[i]
        return float(np.linalg.norm(p1[:3] - p0[:3])) / (t1 - t0) if t1 > t0 else 0.0
