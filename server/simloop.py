"""Pieces of the real-time sim loop that need no world: the wall-clock pacer; the drag spring
(``drag_wrench``) lives in ``sim.teleop``, shared with the synthetic operators."""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from sim.ik import quat_to_mat
from sim.teleop import drag_wrench
from sim.wrench import wrench_to_world as rotate_wrench

__all__ = ["RealTimeClock", "drag_wrench", "wrench_to_world"]


class RealTimeClock:
    """Tracks how many control ticks are due so sim time follows wall time.

    If the sim falls more than ``max_lag_s`` behind (slow machine, long reset) the backlog is
    dropped instead of being replayed in a burst; ``rtf`` then shows the shortfall.
    """

    def __init__(self, *, control_hz: float, max_lag_s: float = 0.1, window_s: float = 1.0) -> None:
        self.dt = 1.0 / control_hz
        self.max_lag_s = max_lag_s
        self.window_s = window_s
        self.ticks = 0  # ticks stepped since restart
        self.dropped_s = 0.0  # backlog dropped since construction [s]
        self._anchor = time.monotonic()
        self._samples: deque[tuple[float, float]] = deque()
        self._sim_time = 0.0

    def restart(self, sim_time: float) -> None:
        """Re-anchor at the current wall time (after a reset or a scene change)."""
        self._anchor = time.monotonic()
        self.ticks = 0
        self._sim_time = sim_time
        self._samples.clear()
        self._samples.append((self._anchor, 0.0))

    def due_ticks(self, now: float) -> int:
        """Ticks to step now to catch up with wall time."""
        behind = (now - self._anchor) - self.ticks * self.dt
        if behind > self.max_lag_s:
            self.dropped_s += behind - self.dt
            self._anchor += behind - self.dt
            behind = self.dt
        return max(0, int(behind / self.dt + 1e-9))

    def next_tick_wall(self) -> float:
        """Wall time at which the next tick becomes due."""
        return self._anchor + (self.ticks + 1) * self.dt

    def advance(self, n: int) -> None:
        """Record that ``n`` ticks were stepped."""
        self.ticks += n
        now = time.monotonic()
        self._samples.append((now, self.ticks * self.dt))
        while len(self._samples) > 2 and now - self._samples[1][0] > self.window_s:
            self._samples.popleft()

    @property
    def rtf(self) -> float:
        """Sim seconds per wall second over the last ``window_s`` (0 before any step)."""
        if len(self._samples) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        wall = max(w1, time.monotonic()) - w0
        return float((s1 - s0) / wall) if wall > 1e-6 else 0.0


def wrench_to_world(wrench_s: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(n, 6) sensor-frame wrenches rotated to the world by the (n, 7) poses of their frames."""
    q = np.asarray(frames, dtype=float)[:, 3:]
    R_ws = quat_to_mat(q / np.linalg.norm(q, axis=1, keepdims=True))  # (n, 3, 3)
    return rotate_wrench(np.asarray(wrench_s, dtype=float), R_ws)
