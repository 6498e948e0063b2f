"""Servo velocity feed-forward: the joint targets that cancel a position servo's ramp lag.

A position servo kp (q_t − q) − kv q̇ tracks a joint ramp q̇_d with lag (kv/kp) q̇_d; the
target q_t + (kv/kp) q̇_d removes it. With a moving reference, q̇_d = J⁺ ṗ_d.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.batched import index_view


class ServoLead:
    """Writes the arm servo targets of ``data.ctrl`` for ``act_ids`` (n_arms, 6)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, act_ids: np.ndarray) -> None:
        act = act_ids.ravel()
        n = len(act_ids)
        kp = np.maximum(model.actuator_gainprm[act, 0], 1e-9)
        self.lead = (-model.actuator_biasprm[act, 2] / kp).reshape(n, 6)
        """kv/kp per arm joint, shape (n, 6) [s]."""
        # Strided view of the servo targets (no fancy-index copy per tick).
        self._ctrl_arm = index_view(data.ctrl, act_ids)  # (n, 6) arm servo targets
        self._qd_ff = np.zeros((n, 6, 1))  # J⁺ ṗ_d per arm
        self._ff = np.zeros((n, 6))

    def hold(self, q_cmd: np.ndarray) -> None:
        """Servo targets = ``q_cmd`` (n, 6) [rad] (a resting reference)."""
        self._ctrl_arm[:] = q_cmd

    def track(self, q_cmd: np.ndarray, J_pinv: np.ndarray, ref_vel: np.ndarray) -> None:
        """Servo targets = ``q_cmd`` + (kv/kp) J⁺ ṗ_d for ``J_pinv`` (n, 6, 6) and ``ref_vel``
        ṗ_d (n, 6) [m/s, rad/s]."""
        np.matmul(J_pinv, ref_vel[..., None], out=self._qd_ff)
        np.multiply(self.lead, self._qd_ff[..., 0], out=self._ff)
        np.add(q_cmd, self._ff, out=self._ctrl_arm)
