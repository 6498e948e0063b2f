"""``BracketReference``: the arms' admittance references p_d while they rigidly share the bracket.

Space-mouse and scripted inputs move one bracket pose T_wb; each arm's reference follows
through its fixed grasp transform T_bt (paper: "through a fixed transformation from the
bracket's pose").
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.ik import pose_inv, pose_mul, quat_exp, quat_mul, quat_to_mat


class BracketReference:
    """References p_d of arms rigidly sharing the bracket (space-mouse / scripted inputs).

    Holds the bracket reference T_wb (7,) and each arm's fixed grasp transform T_bt, shape
    (n, 7); each arm's reference is T_wt = T_wb · T_bt (paper: "through a fixed transformation
    from the bracket's pose"), written into ``ref`` (n, 7), the admittance reference array.
    """

    def __init__(self, ref: np.ndarray) -> None:
        n = ref.shape[0]
        self.ref = ref
        self.T_bt = np.zeros((n, 7))
        self.T_bt[:, 3] = 1.0
        self.T_wb = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        # Views created once (all arrays are updated in place).
        self._rows = [
            (ref[i, :3], ref[i, 3:], self.T_bt[i, :3], self.T_bt[i, 3:]) for i in range(n)
        ]
        self._wb = (self.T_wb[:3], self.T_wb[3:])
        # While q_wb stays the same (a scripted path moves the level bracket), T_wb · T_bt is
        # [p_wb + R_wb p_bt, q_wb q_bt] with the bracketed parts unchanged: they are kept from the
        # last full write (``mju_mulPose`` forms p the same way, so the result is bit-identical).
        self._q_key: list[float] | None = None  # q_wb of the cache, None: no cache
        self._Rp: np.ndarray | None = None  # R_wb p_bt per arm (n, 3), made on the first reuse
        self._q_ref = np.zeros((n, 4))  # q_wb q_bt per arm

    def set_grasp(self, T_wb: np.ndarray, T_wt: np.ndarray) -> None:
        """Fix the grasp transforms from a bracket pose (7,) and TCP poses (n, 7)."""
        self.T_bt[:] = pose_mul(pose_inv(np.broadcast_to(T_wb, T_wt.shape)), T_wt)
        self.T_wb[:] = T_wb
        self._q_key = None

    def set(self, T_wb: np.ndarray) -> None:
        """New bracket reference (7,) (unit quaternion); writes the arm references."""
        self.T_wb[:] = T_wb
        self.write()

    def write(self) -> None:
        """Write the arm references T_wb · T_bt into ``ref`` in place."""
        p_wb, q_wb = self._wb
        key = q_wb.tolist()
        if key == self._q_key:
            if self._Rp is None:
                self._Rp = np.zeros((len(self._rows), 3))
                for Rp, (_, _, p_bt, _) in zip(self._Rp, self._rows, strict=True):
                    mujoco.mju_rotVecQuat(Rp, p_bt, q_wb)
            self.ref[:, 3:] = self._q_ref
            np.add(self._Rp, p_wb, out=self.ref[:, :3])
            return
        for p, q, p_bt, q_bt in self._rows:
            mujoco.mju_mulPose(p, q, p_wb, q_wb, p_bt, q_bt)
        self._q_key, self._Rp = key, None
        self._q_ref[:] = self.ref[:, 3:]

    def path(self, p_wb: np.ndarray) -> np.ndarray:
        """The arm references (N, n, 7) ``set`` writes for bracket positions p_wb (N, 3) [m] at
        the current bracket orientation, all at once (same operations, same values)."""
        q_wb = self._wb[1]
        T_bt = np.zeros(self.ref.shape)  # [R_wb p_bt, q_wb q_bt] per arm (as ``mju_mulPose``)
        for T_i, (_, _, p_bt, q_bt) in zip(T_bt, self._rows, strict=True):
            mujoco.mju_rotVecQuat(T_i[:3], p_bt, q_wb)
            mujoco.mju_mulQuat(T_i[3:], q_wb, q_bt)
        T = np.repeat(T_bt[None], len(p_wb), axis=0)
        T[:, :, :3] += p_wb[:, None, :]
        return T

    def implied_by_ref(self) -> np.ndarray:
        """Bracket pose implied by the first arm's current reference, shape (7,)."""
        return pose_mul(self.ref[0], pose_inv(self.T_bt[0]))

    def arm_twists(self, twist_b: np.ndarray, out: np.ndarray) -> np.ndarray:
        """World-frame twists (n, 6) [m/s, rad/s] of the arm references for a bracket twist.

        ``twist_b`` (6,) is in the bracket frame as in ``integrate_twist`` (the bracket origin
        moves at R v, rotates at ω_w = R ω); arm i's reference point at r_i moves at
        R v + ω_w × (r_i − p_wb). Written into ``out`` and returned.
        """
        R = quat_to_mat(self.T_wb[3:])
        v_w = R @ twist_b[:3]
        w_w = R @ twist_b[3:]
        out[:, :3] = v_w + np.cross(w_w, self.ref[:, :3] - self.T_wb[:3])
        out[:, 3:] = w_w
        return out

    def integrate_twist(self, twist_b: np.ndarray, dt: float) -> None:
        """T_wb ← T_wb · exp(dt [v, ω]) for a bracket-frame twist (6,) [m/s, rad/s]; writes."""
        T = self.T_wb
        T[:3] += dt * (quat_to_mat(T[3:]) @ twist_b[:3])
        q = quat_mul(T[3:], quat_exp(dt * twist_b[3:]))
        T[3:] = q / np.linalg.norm(q)
        self.write()
