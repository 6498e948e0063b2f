"""Divergence check after each control tick: NaN/inf in the physics or a velocity blow-up.

MuJoCo's own guard resets the data when qacc/qvel/qpos go non-finite (time then runs
backwards, and its warning counters tell which); a finite but runaway velocity is caught by
the ``MAX_QVEL`` bound.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

MAX_QVEL = 100.0
"""Any |qvel| above this [rad/s or m/s] counts as divergence."""


class DivergenceCheck:
    """Reads ``data``'s warning counters and velocities; ``rearm`` after every state reset."""

    def __init__(self, data: mujoco.MjData) -> None:
        self.data = data
        W = mujoco.mjtWarning
        self._warn = [
            data.warning[int(w)] for w in (W.mjWARN_BADQACC, W.mjWARN_BADQVEL, W.mjWARN_BADQPOS)
        ]
        self._qvel = data.qvel
        self._counts = [w.number for w in self._warn]

    def rearm(self) -> None:
        """Take the current warning counts as the baseline (call after ``mj_resetData``)."""
        self._counts = [w.number for w in self._warn]

    def reason(self, t_before: float) -> str | None:
        """Reason string if the physics diverged during the tick that began at ``t_before``
        [s], else None."""
        d = self.data
        if d.time < t_before:  # MuJoCo's own NaN/inf guard reset the data
            for w, n0, name in zip(self._warn, self._counts, ("qacc", "qvel", "qpos"), strict=True):
                if w.number != n0:
                    return f"diverged: NaN/inf in {name} at t={t_before:.3f} s"
            return f"diverged: simulator reset itself at t={t_before:.3f} s"
        qvel = self._qvel
        if mujoco.mju_norm(qvel) < MAX_QVEL:  # (false for NaN/inf) then every |qvel_i| is below
            return None
        if not (qvel.max() < MAX_QVEL and qvel.min() > -MAX_QVEL):
            vmax = float(np.abs(qvel).max())
            what = "NaN in qvel" if math.isnan(vmax) else f"|qvel| {vmax:.3g} > {MAX_QVEL:g}"
            return f"diverged: {what} at t={d.time:.3f} s"
        return None
