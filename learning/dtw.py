"""Phase by dynamic time warping (Ewerton et al. 2015 style) for the ProMP + DTW baseline.

The observed prefix (the observed dimensions seen so far, z-scored per dimension) is aligned by
open-end DTW (``dtaidistance``, C implementation) against the ProMP mean trajectory of the same
dimensions sampled at ``n_ref`` phases: the prefix must be consumed entirely, the reference may end
anywhere (``psi`` relaxation on its end), and the phase is the reference index where the cheapest
full-prefix alignment ends, divided by n_ref − 1.
"""

from __future__ import annotations

import numpy as np
from dtaidistance import dtw_ndim

from learning.errors import ConfigError, ShapeError


def open_end_dtw_phase(
    prefix: np.ndarray, reference: np.ndarray, *, tie_rtol: float = 0.0
) -> float:
    """Phase ∈ [0, 1] reached by ``prefix`` (shape (n, m)) along ``reference`` (shape (K, m)).

    Accumulated cost C[i, j] of the best warping of prefix[:i] onto reference[:j] (both starting at
    their first samples); returns j* / (K − 1) with j* the *last* j whose C[n, j] is within
    ``tie_rtol`` (relative) of the minimum — on a stationary stretch of the reference all its
    indices fit about equally well, and taking the first one deadlocks a closed loop there.
    """
    prefix = np.ascontiguousarray(prefix, dtype=np.double)
    reference = np.ascontiguousarray(reference, dtype=np.double)
    if prefix.ndim != 2 or reference.ndim != 2 or prefix.shape[1] != reference.shape[1]:
        raise ShapeError(
            f"DTW: expected prefix (n, m) and reference (K, m), got {prefix.shape}, "
            f"{reference.shape}"
        )
    K = reference.shape[0]
    if prefix.shape[0] < 1 or K < 2:
        raise ShapeError(f"DTW: expected n >= 1 and K >= 2 samples, got {prefix.shape[0]}, {K}")
    _, C = dtw_ndim.warping_paths(prefix, reference, psi=(0, 0, 0, K), psi_neg=False, use_c=True)
    last = np.asarray(C[-1, 1:], dtype=float)
    best = float(np.min(last))
    j = int(np.flatnonzero(last <= best * (1.0 + tie_rtol) + 1e-12)[-1])
    return j / float(K - 1)


class DTWClock:
    """Phase clock for ProMP: re-runs open-end DTW on the observed prefix every ``every`` ticks.

    The prefix is sampled at the reference's own time density (one sample every T̄ / (K − 1)
    seconds, T̄ the mean demonstration duration [s]): a prefix much denser than the reference
    biased the alignment (the phase dropped each time the history was thinned, measured in
    closed loop). Beyond ``max_len`` samples the prefix is thinned by 2 and the interval
    doubled. Between DTW runs the phase advances at 1 / T̄.
    """

    def __init__(
        self,
        reference: np.ndarray,
        *,
        scale: np.ndarray,
        offset: np.ndarray,
        mean_duration: float,
        every: int = 5,
        max_len: int = 600,
        tie_rtol: float = 0.02,
    ) -> None:
        reference = np.asarray(reference, dtype=float)
        if reference.ndim != 2 or reference.shape[0] < 2:
            raise ShapeError(f"DTW reference: expected shape (K >= 2, m), got {reference.shape}")
        if every < 1 or max_len < 10:
            raise ConfigError(f"DTW: expected every >= 1 and max_len >= 10, got {every}, {max_len}")
        self._scale = np.where(np.asarray(scale) > 0, scale, 1.0)
        self._offset = np.asarray(offset, dtype=float)
        self.reference = (reference - self._offset) / self._scale
        self.mean_duration = float(mean_duration)
        self._interval0 = self.mean_duration / (reference.shape[0] - 1)  # [s] per sample
        self.every, self.max_len, self.tie_rtol = every, max_len, tie_rtol
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self._hist: list[np.ndarray] = []
        self._interval = self._interval0
        self._t = 0.0
        self._next = 0.0
        self._n = 0
        self.phase = 0.0

    def update(self, y: np.ndarray, dt: float) -> float:
        if self._t + 1e-9 >= self._next:
            self._hist.append((np.asarray(y, dtype=float) - self._offset) / self._scale)
            self._next += self._interval
            if len(self._hist) > self.max_len:
                self._hist = self._hist[::2]
                self._interval *= 2.0
        self._t += dt
        self._n += 1
        if self._n % self.every == 0 or len(self._hist) <= 2:
            self.phase = open_end_dtw_phase(
                np.array(self._hist), self.reference, tie_rtol=self.tie_rtol
            )
        else:
            self.phase = min(self.phase + dt / self.mean_duration, 1.0)
        return self.phase
