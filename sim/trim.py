"""Trim the idle lead-in and tail of a recorded demo (the operator reaching for the controls,
the pause before pressing Stop).

A sample is *active* when the bracket or the arms' reference moves faster than
``TrimConfig.still_mps`` or the grasp changes; the demo keeps ``keep_s`` of stillness around
its first and last active samples. A demo with no active sample is kept whole.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from sim.dataset import Demo
from sim.errors import SimError


class TrimConfigError(SimError, ValueError):
    """A trim setting out of range."""


@dataclass(frozen=True, kw_only=True)
class TrimConfig:
    """How recordings are trimmed when they are stopped."""

    enabled: bool = True
    """Trim at all (off: every recorded sample is kept)."""
    still_mps: float = 0.003
    """Bracket and reference speeds at or below this count as idle [m/s]."""
    keep_s: float = 0.3
    """Idle time kept before the first and after the last active sample [s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.still_mps) and 0.0 < self.still_mps <= 0.05):
            raise TrimConfigError(f"still_mps must be in (0, 0.05] m/s, got {self.still_mps}")
        if not (math.isfinite(self.keep_s) and 0.0 <= self.keep_s <= 10.0):
            raise TrimConfigError(f"keep_s must be in [0, 10] s, got {self.keep_s}")


def active_samples(demo: Demo, still_mps: float) -> np.ndarray:
    """Boolean mask shape (N,): the bracket or a reference position moves, or the grasp changes."""
    t = np.asarray(demo.obs["time"], dtype=float).ravel()
    dt = np.maximum(np.diff(t), 1e-9)
    moving = np.zeros(t.shape[0], dtype=bool)
    for key in ("bracket_pose", "ref_pose"):
        pose = np.asarray(demo.obs[key], dtype=float)
        pos = pose.reshape(pose.shape[0], -1, 7)[:, :, :3]  # every body's position (N, k, 3)
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=2).max(axis=1) / dt
        moving[1:] |= speed > still_mps
    if "grasped" in demo.obs:
        moving[1:] |= np.diff(np.asarray(demo.obs["grasped"], dtype=float).ravel()) != 0
    return moving


def trim_idle(demo: Demo, config: TrimConfig) -> Demo:
    """``demo`` without its idle lead-in and tail (times rebased to 0; attrs ``trimmed_s`` =
    [lead, tail] removed [s]); the same object when nothing is trimmed."""
    n = demo.n_samples
    if not config.enabled or n < 3:
        return demo
    active = np.flatnonzero(active_samples(demo, config.still_mps))
    if active.size == 0:
        return demo
    t = np.asarray(demo.obs["time"], dtype=float).ravel()
    rate_hz = demo.attrs.get("rate_hz")
    rate = (
        float(rate_hz)
        if isinstance(rate_hz, (int, float)) and rate_hz > 0
        else (1.0 / max(float(np.median(np.diff(t))), 1e-9))
    )
    keep = round(config.keep_s * rate)
    first = max(int(active[0]) - 1 - keep, 0)  # the step into the first active sample starts here
    last = min(int(active[-1]) + keep, n - 1)
    if last - first < 1 or (first == 0 and last == n - 1):
        return demo
    cut = slice(first, last + 1)
    t0 = float(t[first])
    obs = {k: np.array(v[cut]) for k, v in demo.obs.items()}
    obs["time"] = (obs["time"] - t0).astype(demo.obs["time"].dtype)
    actions = np.array(demo.actions[cut])
    actions[-1] = 0.0  # no step after the last sample (the demo file's convention)
    attrs = dict(demo.attrs)
    t_start = attrs.get("t_start", 0.0)
    attrs["t_start"] = (float(t_start) if isinstance(t_start, (int, float)) else 0.0) + t0
    attrs["trimmed_s"] = [round(t0, 6), round(float(t[-1] - t[last]), 6)]
    changes = attrs.get("mode_changes")
    if isinstance(changes, list):
        attrs["mode_changes"] = [[max(float(c) - t0, 0.0), m] for c, m in changes]
    return dataclasses.replace(
        demo, obs=obs, actions=actions, states=np.array(demo.states[cut]), attrs=attrs
    )
