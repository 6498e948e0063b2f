"""Damped-least-squares differential IK to joint position targets, plus the pose maths it needs.

Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]`` (MuJoCo wxyz quaternions); all quaternion
helpers broadcast over leading axes, shape (..., 4). The IK works on its own scratch ``MjData``
so it evaluates the kinematics at the *commanded* joint positions, not the measured ones.

DLS step (Wampler / Nakamura): Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e, with e = [p_t − p, log(q_t q⁻¹)].
All arms are solved at once: their site Jacobians stacked, (6 n, nv), make J Jᵀ + λ² I block
diagonal (each arm moves only its own dofs), so one Cholesky solve (LAPACK ``dposv``) gives every
arm's (J Jᵀ + λ² I)⁻¹ J.
Between full steps the world uses the resolved-rate form Δq = J⁺ ṗ dt with the cached
pseudo-inverse J⁺ (the admittance pose moves by exactly ṗ dt per tick); the next full step
refreshes J⁺ and removes the (second-order) drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg import lapack

from sim.batched import CONJ, SIGN_ROT, PoseSpace, index_view
from sim.errors import SimError


class IKError(SimError, ValueError):
    """Bad input to the IK (wrong shapes or non-finite targets)."""


def _chain_dofs(model: mujoco.MjModel, body: int) -> set[int]:
    """Dofs of ``body`` and its ancestors: the only nonzero columns of its Jacobians."""
    dofs: set[int] = set()
    while body > 0:
        start, count = int(model.body_dofadr[body]), int(model.body_dofnum[body])
        dofs.update(range(start, start + count))
        body = int(model.body_parentid[body])
    return dofs


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b, shapes (..., 4) → (..., 4)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion), shape (..., 4)."""
    q_conj: np.ndarray = q * np.array([1.0, -1.0, -1.0, -1.0])
    return q_conj


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector θ·axis (shortest arc) of unit quaternions, (..., 4) → (..., 3) [rad]."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-12, theta / np.maximum(s, 1e-12), 2.0)
    return v * scale


def quat_exp(w: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector, shape (..., 3) [rad] → (..., 4)."""
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    half = 0.5 * theta
    k = np.where(theta > 1e-12, np.sin(half) / np.maximum(theta, 1e-12), 0.5)
    return np.concatenate((np.cos(half), w * k), axis=-1)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions, shape (..., 4) → (..., 3, 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.stack(
        (
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ),
        axis=-1,
    )
    return R.reshape((*q.shape[:-1], 3, 3))


def pose_mul(T_ab: np.ndarray, T_bc: np.ndarray) -> np.ndarray:
    """Compose poses T_ac = T_ab · T_bc, shapes (..., 7) → (..., 7)."""
    R_ab = quat_to_mat(T_ab[..., 3:])
    p = T_ab[..., :3] + np.einsum("...ij,...j->...i", R_ab, T_bc[..., :3])
    return np.concatenate((p, quat_mul(T_ab[..., 3:], T_bc[..., 3:])), axis=-1)


def pose_inv(T_ab: np.ndarray) -> np.ndarray:
    """Inverse pose T_ba, shape (..., 7) → (..., 7)."""
    q_ba = quat_conj(T_ab[..., 3:])
    R_ba = quat_to_mat(q_ba)
    p = -np.einsum("...ij,...j->...i", R_ba, T_ab[..., :3])
    return np.concatenate((p, q_ba), axis=-1)


def pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """World-frame twist-like error [p_t − p, log(q_t q⁻¹)], shapes (..., 7) → (..., 6) [m, rad]."""
    dp = T_target[..., :3] - T[..., :3]
    dr = quat_log(quat_mul(T_target[..., 3:], quat_conj(T[..., 3:])))
    return np.concatenate((dp, dr), axis=-1)


@dataclass(frozen=True, kw_only=True)
class IKParams:
    """Differential-IK settings."""

    damping: float = 0.02
    """DLS damping λ [m] (regularises near singularities)."""
    max_step_rad: float = 0.05
    """Largest joint change per call, per joint [rad]."""
    q_min: float = -2 * np.pi
    """Lower joint limit [rad]."""
    q_max: float = 2 * np.pi
    """Upper joint limit [rad]."""
    refresh_every: int = 10
    """Control ticks per full DLS step; in between, ``rate_step`` reuses the pseudo-inverse."""


class DifferentialIK:
    """DLS IK for several arms of one model at once (one scratch-kinematics call per solve).

    ``site_ids`` shape (n_arms,), ``qpos_adr``/``dof_adr`` shape (n_arms, 6): the controlled
    site per arm and its arm joints.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        qpos_adr: np.ndarray,
        dof_adr: np.ndarray,
        *,
        params: IKParams | None = None,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_ids = np.asarray(site_ids, dtype=int)
        self.qpos_adr = np.asarray(qpos_adr, dtype=int)
        self.dof_adr = np.asarray(dof_adr, dtype=int)
        self.params = params or IKParams()
        n = len(self.site_ids)
        nj = self.qpos_adr.shape[1]
        if not np.all(np.diff(self.dof_adr, axis=1) == 1):
            raise IKError(f"expected each arm's dofs to be contiguous, got {self.dof_adr.tolist()}")
        nv = model.nv
        self._jac = np.zeros((n, 6, nv))
        # Each arm's 6 dof columns of its full Jacobian, as one strided view (n, 6, nj): the
        # arms' dofs are a fixed distance apart, so column offset and arm block stride add up.
        step = int(self.dof_adr[1, 0] - self.dof_adr[0, 0]) if n > 1 else 0
        self._J = np.lib.stride_tricks.as_strided(
            self._jac[:, :, self.dof_adr[0, 0] :],
            shape=(n, 6, nj),
            strides=(self._jac.strides[0] + step * 8, nv * 8, 8),
        )
        arm, row = np.arange(n)[:, None, None], np.arange(6)[:, None]
        picked = self._jac[arm, row, self.dof_adr[:, None]]
        if not np.array_equal(self._J, picked):
            raise IKError(f"expected arms' dofs evenly spaced, got {self.dof_adr.tolist()}")
        self._jacp_jacr = [
            (self._jac[i, :3], self._jac[i, 3:], int(sid)) for i, sid in enumerate(self.site_ids)
        ]
        for sid, dofs in zip(self.site_ids, self.dof_adr, strict=True):
            chain = _chain_dofs(model, int(model.site_bodyid[sid]))
            if chain != set(dofs.tolist()):
                raise IKError(f"expected site {sid} moved by its arm's dofs {dofs}, got {chain}")
        self._J_stack = self._jac.reshape(6 * n, nv)  # zero outside each arm's own dofs
        self._lam2I = self.params.damping**2 * np.eye(6 * n)
        self._A = np.zeros((6 * n, 6 * n))  # block diagonal: J_i J_jᵀ = 0 for i ≠ j
        self._dofs = self.dof_adr.ravel()
        self._e = np.zeros(6 * n)  # S e: [p_t − p, −log(q_t q⁻¹)] per arm (``PoseSpace``)
        self._sign = np.tile(SIGN_ROT, n)
        self._e_w = np.zeros(6 * n)  # e = S (S e)
        self._space = PoseSpace(n)
        self._T_c = np.zeros(7 * n)  # site poses, conjugate form
        self._Tt_c = np.zeros(7 * n)  # target poses, conjugate form
        self._T_c7, self._Tt_c7 = self._T_c.reshape(n, 7), self._Tt_c.reshape(n, 7)
        self._dq = np.zeros((n, nj))
        self._dq_flat = self._dq.reshape(-1)
        self._abs = np.zeros((n, nj))
        self._tmp = np.zeros(n * nj)
        d = self.data
        self._q_view = index_view(d.qpos, self.qpos_adr)
        self._xpos = index_view(d.site_xpos, self.site_ids)
        # The site quaternion is its body's when no site is rotated in its body (the arms' TCPs);
        # otherwise it comes from the site frame matrix per arm.
        unrotated = np.allclose(model.site_quat[self.site_ids], [1.0, 0.0, 0.0, 0.0])
        self._xquat = index_view(d.xquat, model.site_bodyid[self.site_ids]) if unrotated else None
        self._X_d = np.zeros((6 * n, n * nj))  # ((J Jᵀ + λ² I)⁻¹ J) at the arms' dofs
        self.J_pinv_blk = self._X_d.T
        """DLS pseudo-inverses of all arms from the last full step as one block-diagonal matrix,
        shape (n nj, 6 n) (a transposed view): Δq = J⁺ ṗ dt for the stacked twists
        (``rate_step``)."""
        self.J_pinv = np.lib.stride_tricks.as_strided(
            self._X_d, shape=(n, nj, 6), strides=((6 * n * nj + nj) * 8, 8, n * nj * 8)
        )
        """The same per arm, shape (n, nj, 6): a view of the blocks of ``J_pinv_blk``."""

    def reset(self) -> None:
        """Forget all state of earlier calls (scratch kinematics, cached J⁺ and target views)."""
        mujoco.mj_resetData(self.model, self.data)
        self.J_pinv_blk[:] = 0.0

    @property
    def n_arms(self) -> int:
        """Number of arms handled."""
        return len(self.site_ids)

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != self.qpos_adr.shape:
            raise IKError(f"expected joint positions of shape {self.qpos_adr.shape}, got {q.shape}")
        return q

    def _kinematics(self, q: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr.ravel()] = q.ravel()
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def _site_poses(self) -> np.ndarray:
        T = np.empty((self.n_arms, 7))
        T[:, :3] = self.data.site_xpos[self.site_ids]
        for i, s in enumerate(self.site_ids):
            mujoco.mju_mat2Quat(T[i, 3:], self.data.site_xmat[s])
        return T

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Site poses at joint positions ``q`` (n_arms, 6) [rad] → shape (n_arms, 7)."""
        self._kinematics(self._check_q(q))
        return self._site_poses()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """World-frame site Jacobians [linear; angular] at ``q``, shape (n_arms, 6, 6)."""
        self._kinematics(self._check_q(q))
        self._fill_jacobian()
        return self._J.copy()

    def _fill_jacobian(self) -> None:
        for jacp, jacr, sid in self._jacp_jacr:
            mujoco.mj_jacSite(self.model, self.data, jacp, jacr, sid)

    def step(self, q: np.ndarray, T_target: np.ndarray) -> np.ndarray:
        """One DLS step from ``q`` (n_arms, 6) toward site poses ``T_target`` (n_arms, 7).

        Returns new joint targets, shape (n_arms, 6) [rad]: the step is scaled down (direction
        kept) so no joint moves more than ``max_step_rad``; results stay within joint limits.
        """
        q = self._check_q(q)
        if T_target.shape != (self.n_arms, 7) or not np.all(np.isfinite(T_target)):
            raise IKError(
                f"expected finite target poses of shape ({self.n_arms}, 7), got "
                f"shape {T_target.shape}"
            )
        q_cmd: np.ndarray = np.clip(
            self.step_unchecked(q, T_target), self.params.q_min, self.params.q_max
        )
        return q_cmd

    def step_unchecked(
        self,
        q: np.ndarray,
        T_target: np.ndarray,
        *,
        out: np.ndarray | None = None,
        conjugate: bool = False,
    ) -> np.ndarray:
        """``step`` without input checks or joint-limit clamping (the per-tick hot path).

        The UR joint ranges (±2π, elbow ±π) are far from the task's configurations and MuJoCo
        enforces them physically; same shapes as ``step``. ``out`` (n_arms, 6) receives the
        result (may be ``q`` itself); None allocates it. ``conjugate``: ``T_target`` is the flat
        vector (7 n_arms,) of the poses in conjugate form [p, q*] (``sim.batched``), as the
        admittance keeps them.
        """
        m, d = self.model, self.data
        self._q_view[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self._fill_jacobian()
        T_c = self._T_c7
        T_c[:, :3] = self._xpos
        if self._xquat is not None:
            np.multiply(self._xquat, CONJ[3:], out=T_c[:, 3:])
        else:
            for i, sid in enumerate(self.site_ids):
                mujoco.mju_mat2Quat(T_c[i, 3:], d.site_xmat[sid])
            T_c[:, 3:] *= CONJ[3:]
        if conjugate:
            Tt_c = T_target
        else:
            Tt_c = self._Tt_c
            np.multiply(T_target, CONJ, out=self._Tt_c7)
        self._space.difference(self._e, self._T_c, Tt_c)  # S [p_t − p, log(q_t q⁻¹)]
        J = self._J_stack
        A = np.dot(J, J.T, self._A)
        A += self._lam2I
        _, X, info = lapack.dposv(A, J)  # X = (J Jᵀ + λ² I)⁻¹ J, so J⁺ = Xᵀ (A symmetric)
        if info:  # (not positive definite: only with non-finite joint positions)
            X.fill(np.nan)
        np.take(X, self._dofs, axis=1, out=self._X_d)
        np.multiply(self._e, self._sign, self._e_w)
        np.dot(self._e_w, self._X_d, self._dq_flat)  # Δq = J⁺ e
        dq, max_step = self._dq, self.params.max_step_rad
        if mujoco.mju_norm(self._dq_flat) > max_step:  # |Δq| bounds every |Δq_i|: mostly done
            step = float(np.abs(dq, out=self._abs).max())
            if step > max_step:  # scale the whole step down, keeping its direction
                dq *= max_step / step
        q_next: np.ndarray = np.add(dq, q, out=out)
        return q_next

    def rate_step(
        self, q: np.ndarray, twist_w: np.ndarray, dt: float, *, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Resolved-rate step Δq = J⁺ [v; ω] dt with the pseudo-inverse of the last full step.

        ``q`` (n_arms, 6) [rad], ``twist_w`` world-frame target twists (n_arms, 6) [m/s, rad/s],
        C-contiguous, ``dt`` [s]. First-order exact between the full DLS steps that refresh J⁺
        and remove the drift (every ``refresh_every`` ticks in the world); returns shape
        (n_arms, 6) [rad], written to ``out`` if given (may be ``q`` itself).
        """
        dq = np.dot(self.J_pinv_blk, twist_w.reshape(-1), out=self._tmp)  # all arms: one product
        dq *= dt
        q_next: np.ndarray = np.add(q, dq.reshape(q.shape), out=out)
        return q_next

    def solve(
        self,
        q0: np.ndarray,
        T_target: np.ndarray,
        *,
        iterations: int = 300,
        tol: float = 1e-5,
    ) -> tuple[np.ndarray, float]:
        """Iterate ``step`` from ``q0`` until the pose error norm is below ``tol``.

        Returns (joint positions (n_arms, 6) [rad], final max error norm [m or rad]).
        """
        q = self._check_q(q0).copy()
        err = np.inf
        for _ in range(iterations):
            err = float(np.max(np.abs(pose_error(T_target, self.forward(q)))))
            if err < tol:
                break
            q = self.step(q, T_target)
        return q, err
