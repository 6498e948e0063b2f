"""Reference-velocity feed-forward for externally set admittance references (scripted, policy).

The space-mouse mode knows its reference velocity (the commanded twist) and feeds it forward as
the admittance target velocity ṗ_d (extension of eq. 8, ``sim/admittance.py``): the arm then
tracks with ≈0.6 mm lag at 0.1 m/s. References that arrive as poses (a scripted path every
control tick, a policy every policy tick) had ṗ_d = 0 and lagged ≈8 mm at 0.06 m/s. A policy
taught with the space-mouse then saw its robot lag more than in its demos, and its phase
estimate read that as slower progress. :class:`ReferenceFeedForward` estimates ṗ_d from
successive reference poses and, between two poses, extrapolates the reference along it
(first-order hold), as the admittance expects of a moving target.
"""

from __future__ import annotations

import numpy as np

from sim.ik import pose_error, quat_exp, quat_mul


class ReferenceFeedForward:
    """ṗ_d of pose references set from outside, and their extrapolation between updates.

    Parameters
    ----------
    n_arms: number of stacked references.
    max_gap_s: a new reference more than this after the previous one [s] restarts the estimate
        (ṗ_d = 0) instead of differencing across a pause; without a new one for this long the
        extrapolation stops.
    """

    def __init__(self, n_arms: int, *, max_gap_s: float = 0.05) -> None:
        self.max_gap_s = float(max_gap_s)
        self.vel = np.zeros((n_arms, 6))
        """Current estimate of ṗ_d, world frame [m/s, rad/s], shape (n, 6)."""
        self._set = np.zeros((n_arms, 7))  # last reference set from outside
        self._seen = np.zeros((n_arms, 7))  # the reference as this object left it
        self._t_set: float | None = None

    def reset(self) -> None:
        """Forget the history (mode change, world reset): ṗ_d = 0 until two references arrive."""
        self.vel[:] = 0.0
        self._t_set = None

    def tick(self, ref: np.ndarray, t: float, dt: float) -> np.ndarray:
        """Update from the references ``ref`` (n, 7) at time ``t`` [s]; returns ṗ_d (n, 6).

        A changed ``ref`` is a new setpoint: ṗ_d = (its pose − the previous setpoint's) / elapsed
        time. An unchanged one is moved on by ṗ_d·dt in place (``dt`` [s], the control step), so
        the target keeps moving between setpoints.
        """
        if self._t_set is not None and np.array_equal(ref, self._seen):
            if t - self._t_set > self.max_gap_s:  # no new setpoint for a while: hold still
                self.vel[:] = 0.0
            elif self.vel.any():  # extrapolate: p_d ← p_d + dt v, q_d ← exp(dt ω) q_d
                ref[:, :3] += dt * self.vel[:, :3]
                ref[:, 3:] = quat_mul(quat_exp(dt * self.vel[:, 3:]), ref[:, 3:])
                ref[:, 3:] /= np.linalg.norm(ref[:, 3:], axis=1, keepdims=True)
        else:
            gap = None if self._t_set is None else t - self._t_set
            if gap is not None and 0.0 < gap <= self.max_gap_s:
                self.vel[:] = pose_error(ref, self._set) / gap
            else:
                self.vel[:] = 0.0
            self._set[:] = ref
            self._t_set = t
        self._seen[:] = ref
        return self.vel
