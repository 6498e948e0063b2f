"""Quality statistics of one demonstration, computed from arrays of the bracket path.

- Smoothness: log dimensionless jerk (LDLJ, Balasubramanian et al. 2015) of the bracket velocity,
  ``-ln( T³ / v_peak² · ∫ |d²v/dt²|² dt )``; closer to zero is smoother.
- Spread before insertion: root of the total variance (trace of the covariance) of the bracket
  position over the ``window_s`` seconds before the insertion starts [m].
- Duration: last minus first time stamp [s].

The insertion start is the first sample where the bracket is at most ``above_m`` above and
``radius_m`` beside its final (seated) position, unless an index is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


class DemoStatsError(ValueError):
    """The arrays given for a demonstration are unusable."""


@dataclass(frozen=True, kw_only=True)
class StatsConfig:
    """Parameters of the demonstration statistics."""

    window_s: float = 5.0
    """Length of the window before the insertion start used for the spread [s]."""
    above_m: float = 0.03
    """Insertion starts once the bracket is at most this far above its seated height [m]."""
    radius_m: float = 0.02
    """... and at most this far horizontally from its seated position [m]."""


@dataclass(frozen=True, kw_only=True)
class DemoStats:
    """Statistics of one demonstration."""

    ldlj: float
    """Log dimensionless jerk of the bracket velocity (negative; higher = smoother)."""
    pre_insertion_spread_m: float
    """Root of the total positional variance in the window before insertion [m]."""
    duration_s: float
    """Demonstration length [s]."""
    insertion_index: int
    """Index of the insertion-start sample."""
    n_samples: int
    """Number of samples N."""


def _check(position: np.ndarray, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(position, dtype=float)
    t = np.asarray(time, dtype=float).reshape(-1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise DemoStatsError(f"bracket position must have shape (N, 3), got {p.shape}")
    if t.shape[0] != p.shape[0]:
        raise DemoStatsError(
            f"time must have one entry per position sample ({p.shape[0]}), got {t.shape[0]}"
        )
    if p.shape[0] < 5:
        raise DemoStatsError(f"need at least 5 samples, got {p.shape[0]}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
        raise DemoStatsError("bracket position and time must be finite")
    if np.any(np.diff(t) <= 0):
        raise DemoStatsError("time must be strictly increasing")
    return p, t


def log_dimensionless_jerk(position: np.ndarray, time: np.ndarray) -> float:
    """LDLJ of a path ``position`` shape (N, 3) [m] sampled at ``time`` shape (N,) [s]."""
    p, t = _check(position, time)
    v = np.gradient(p, t, axis=0, edge_order=2)
    a = np.gradient(v, t, axis=0, edge_order=2)
    j = np.gradient(a, t, axis=0, edge_order=2)
    speed_peak = float(np.max(np.linalg.norm(v, axis=1)))
    if speed_peak <= 0.0:
        raise DemoStatsError("the bracket never moves: smoothness is undefined")
    duration = float(t[-1] - t[0])
    integral = float(np.trapezoid(np.sum(j * j, axis=1), t))
    dlj = duration**3 / speed_peak**2 * integral
    return float(-np.log(max(dlj, np.finfo(float).tiny)))


def find_insertion_start(
    position: np.ndarray,
    *,
    target: np.ndarray | None = None,
    config: StatsConfig = StatsConfig(),
) -> int:
    """First index where the bracket is within the insertion zone above ``target`` (3,) [m].

    ``target`` defaults to the final bracket position (a demo ends with the bracket seated).
    """
    p = np.asarray(position, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise DemoStatsError(f"bracket position must have shape (N, 3), got {p.shape}")
    goal = p[-1] if target is None else np.asarray(target, dtype=float).reshape(3)
    height = p[:, 2] - goal[2]
    lateral = np.linalg.norm(p[:, :2] - goal[:2], axis=1)
    inside = np.flatnonzero((height <= config.above_m) & (lateral <= config.radius_m))
    if inside.size == 0:
        raise DemoStatsError(
            f"the bracket never comes within {config.above_m} m above and {config.radius_m} m "
            "beside the pegs"
        )
    return int(inside[0])


def pre_insertion_spread(
    position: np.ndarray, time: np.ndarray, insertion_index: int, *, window_s: float
) -> float:
    """sqrt(trace(cov)) of positions with time in [t_ins − window_s, t_ins] [m]."""
    p, t = _check(position, time)
    if not 0 <= insertion_index < p.shape[0]:
        raise DemoStatsError(
            f"insertion index must be in [0, {p.shape[0] - 1}], got {insertion_index}"
        )
    t_ins = t[insertion_index]
    sel = (t >= t_ins - window_s) & (t <= t_ins)
    window = p[sel]
    centred = window - window.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(centred * centred, axis=1))))


def demo_stats(
    position: np.ndarray,
    time: np.ndarray,
    *,
    insertion_index: int | None = None,
    target: np.ndarray | None = None,
    config: StatsConfig = StatsConfig(),
) -> DemoStats:
    """All statistics of one demo: ``position`` shape (N, 3) [m], ``time`` shape (N,) [s]."""
    p, t = _check(position, time)
    idx = (
        find_insertion_start(p, target=target, config=config)
        if insertion_index is None
        else int(insertion_index)
    )
    return DemoStats(
        ldlj=log_dimensionless_jerk(p, t),
        pre_insertion_spread_m=pre_insertion_spread(p, t, idx, window_s=config.window_s),
        duration_s=float(t[-1] - t[0]),
        insertion_index=idx,
        n_samples=int(p.shape[0]),
    )


def load_bracket_path(path: Path, *, index: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Bracket position (N, 3) [m] and time (N,) [s] of demo ``index`` in a robomimic HDF5 file.

    Read with ``sim.dataset.load_demos`` (``DemoFileError`` for a bad file).
    """
    from sim.dataset import load_demos

    demos = load_demos(path).demos
    if not 0 <= index < len(demos):
        raise DemoStatsError(f"{path}: demo index {index} out of range ({len(demos)} demos)")
    demo = demos[index]
    pose, t = demo.obs["bracket_pose"], demo.obs["time"]
    return np.asarray(pose, dtype=float)[:, :3], np.asarray(t, dtype=float).reshape(-1)
