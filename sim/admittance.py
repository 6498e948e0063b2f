"""Cartesian admittance control (paper eq. 8–9), one controller state per arm, stacked.

Virtual dynamics (eq. 8): M p̃'' + D p̃' + K p̃ = f_ext, p̃ = p − p_d. The paper holds a static
target (ṗ_d = 0). Extension: when the reference velocity ṗ_d is known (space-mouse mode: the
commanded twist), it is set in ``ref_vel`` and eq. 8 is integrated in the error velocity
p̃' = ṗ − ṗ_d, so the commanded pose tracks a moving reference without the spring lag while
external wrenches still act through M, D, K. With ``ref_vel`` = 0 (policy/scripted references
by default; ``sim/reference_ff.py`` can estimate theirs) this is exactly the paper's form.
Solved for the acceleration (eq. 9):
p̃'' = −M⁻¹(D p̃' + K p̃) + M⁻¹ f_ext, and integrated at the control rate with backward
(implicit) Euler, which is unconditionally stable and keeps a critically damped setting
(D = 2√(KM)) free of overshoot:

    (M + dt D + dt² K) p̃'ₙ₊₁ = M p̃'ₙ + dt (f_ext − K p̃ₙ),   ṗₙ₊₁ = ṗ_d + p̃'ₙ₊₁,
    pₙ₊₁ = pₙ ⊕ dt ṗₙ₊₁,

with p̃ₙ taken against the reference at the start of the tick (callers move p_d by ṗ_d dt
before ``update``).

The orientation part of p̃ is the world-frame rotation vector log(q q_d⁻¹); poses integrate on
the quaternion manifold (q ← exp(dt ω) q). Wrenches are [force [N], torque [N m]] at the TCP.
(The paper numbers its equations 1–9; docs/architecture.md refers to these two as 5–6.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sim.batched import CONJ, SIGN_ROT, PoseSpace
from sim.bracket_reference import BracketReference
from sim.errors import SimError
from sim.ik import pose_error
from sim.wrench import (
    KINESTHETIC_DEADBAND,
    deadband_wrench,
    payload_wrench_s,
    shift_wrench,
    wrench_to_world,
)

__all__ = [  # the wrench helpers and BracketReference are re-exported (their earlier home)
    "DEFAULT_PARAMS",
    "KINESTHETIC_DEADBAND",
    "LATERAL_STIFFNESS_N_M",
    "SINGLE_ARM_PARAMS",
    "AdmittanceController",
    "AdmittanceError",
    "AdmittanceParams",
    "BracketReference",
    "deadband_wrench",
    "default_params",
    "payload_wrench_s",
    "shift_wrench",
    "wrench_to_world",
]


class AdmittanceError(SimError, ValueError):
    """Bad admittance parameters or inputs."""


def _diag(values: Sequence[float]) -> np.ndarray:
    return np.diag(np.asarray(values, dtype=float))


@dataclass(frozen=True, kw_only=True)
class AdmittanceParams:
    """Virtual inertia, damping and stiffness of one arm, each shape (6, 6) [linear; angular]."""

    M: np.ndarray = field(default_factory=lambda: _diag([4.0] * 3 + [0.08] * 3))
    """Virtual inertia [kg, kg m²]."""
    D: np.ndarray = field(default_factory=lambda: _diag([160.0] * 3 + [3.2] * 3))
    """Virtual damping [N s/m, N m s/rad]."""
    K: np.ndarray = field(default_factory=lambda: _diag([1600.0] * 3 + [32.0] * 3))
    """Virtual stiffness [N/m, N m/rad]."""

    def __post_init__(self) -> None:
        for name in ("M", "D", "K"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (6, 6) or not np.all(np.isfinite(value)):
                raise AdmittanceError(
                    f"expected {name} to be a finite 6x6 matrix, got shape {value.shape}"
                )
            object.__setattr__(self, name, value)
        if np.any(np.linalg.eigvalsh(0.5 * (self.M + self.M.T)) <= 0):
            raise AdmittanceError("expected M positive definite, got a non-positive eigenvalue")

    @classmethod
    def critically_damped(
        cls, *, mass: float, inertia: float, k_lin: float, k_rot: float
    ) -> AdmittanceParams:
        """Diagonal parameters with ζ = 1, i.e. D = 2√(K M) per axis."""
        m = np.array([mass] * 3 + [inertia] * 3)
        k = np.array([k_lin] * 3 + [k_rot] * 3)
        return cls(M=np.diag(m), D=np.diag(2 * np.sqrt(k * m)), K=np.diag(k))

    @classmethod
    def critically_damped_axes(
        cls, *, mass: Sequence[float], stiffness: Sequence[float]
    ) -> AdmittanceParams:
        """Diagonal parameters per axis (6,) [kg, kg m²], (6,) [N/m, N m/rad], D = 2√(K M)."""
        m = np.asarray(mass, dtype=float)
        k = np.asarray(stiffness, dtype=float)
        return cls(M=np.diag(m), D=np.diag(2 * np.sqrt(k * m)), K=np.diag(k))


DEFAULT_PARAMS: dict[str, AdmittanceParams] = {
    "ur5": AdmittanceParams.critically_damped(mass=3.0, inertia=0.06, k_lin=1200.0, k_rot=25.0),
    "ur10": AdmittanceParams.critically_damped(mass=5.0, inertia=0.1, k_lin=2000.0, k_rot=40.0),
}
"""Per-arm defaults (paper: different hyper-parameters per robot); the UR10 is heavier/stiffer."""

LATERAL_STIFFNESS_N_M = 80.0
"""Single-arm UR5 horizontal (x, y) stiffness [N/m]: the paper's push, 1.75 N, moves it ≈2.2 cm
(ProMP's collapse under push needs centimetres; K = 1200 N/m gave ≈1.5 mm)."""

SINGLE_ARM_PARAMS: dict[str, AdmittanceParams] = {
    "ur5": AdmittanceParams.critically_damped_axes(
        mass=(0.75, 0.75, 3.0, 0.06, 0.06, 0.06),
        stiffness=(LATERAL_STIFFNESS_N_M, LATERAL_STIFFNESS_N_M, 1200.0, 25.0, 25.0, 25.0),
    ),
}
"""Single-arm scene: laterally compliant (as a peg-in-hole admittance is) so a push displaces
the gripper by centimetres, vertical and rotational stiffness kept high to seat the grommets.
Lateral virtual mass 0.75 kg, critically damped (D ≈ 15.5 N s/m, ω ≈ 10 rad/s): a light mass
keeps the free-space ramp lag D/K ≈ 0.19 s short (1.5 kg: 0.32 s)."""


def default_params(scene: str) -> dict[str, AdmittanceParams]:
    """Per-arm defaults of a scene: ``SINGLE_ARM_PARAMS`` for "single", else ``DEFAULT_PARAMS``."""
    return {**DEFAULT_PARAMS, **(SINGLE_ARM_PARAMS if scene == "single" else {})}


class AdmittanceController:
    """Stacked admittance controllers, one per arm, integrated at ``dt`` [s].

    State per arm: commanded pose ``pose`` (n, 7) and velocity ``vel`` (n, 6); the reference p_d
    is ``ref`` (n, 7). ``update(f_ext)`` advances one tick. ``readout_rows`` > 0 adds a read-out
    that integrates a linear map of the new velocity, y ← y + dt W ṗ (``set_readout``), in the
    same product as ṗ (the world's joint targets: q ← q + dt J⁺ ṗ, the resolved-rate IK step);
    ``readout_shape`` (default (readout_rows,)) is the shape ``readout`` is given in.
    """

    def __init__(
        self,
        params: Sequence[AdmittanceParams],
        dt: float,
        *,
        readout_rows: int = 0,
        readout_shape: tuple[int, ...] | None = None,
    ) -> None:
        if dt <= 0:
            raise AdmittanceError(f"expected a positive control period dt, got {dt}")
        if readout_rows < 0:
            raise AdmittanceError(f"expected readout_rows >= 0, got {readout_rows}")
        shape = (readout_rows,) if readout_shape is None else tuple(readout_shape)
        if math.prod(shape) != readout_rows:
            raise AdmittanceError(f"expected a readout_shape of {readout_rows}, got {shape}")
        self.params = tuple(params)
        self.dt = float(dt)
        n, m = len(self.params), int(readout_rows)
        M = np.stack([p.M for p in self.params])
        D = np.stack([p.D for p in self.params])
        K = np.stack([p.K for p in self.params])
        A_inv = np.linalg.inv(M + dt * D + dt * dt * K)
        # ṗₙ₊₁ = [A⁻¹M | dt A⁻¹ | −dt A⁻¹K] · [ṗₙ; f_ext; p̃ₙ]  (backward Euler of eq. 9), all
        # arms in one block matrix G (6n, 18n) on the stacked [ṗ (6n); f (6n); p̃ (6n)]. The
        # state holds velocities and pose errors as ``PoseSpace`` takes and gives them, S ṗ and
        # S p̃ (S = diag(1, 1, 1, −1, −1, −1) per arm), so G becomes S G diag(S, I, S): exact sign
        # flips of its rows and columns.
        blocks = (SIGN_ROT[:, None] * A_inv @ M * SIGN_ROT, dt * A_inv, -dt * A_inv @ K)
        self._G = np.zeros((6 * n, 18 * n))
        for i in range(n):
            for j, B in enumerate(blocks):
                self._G[6 * i : 6 * i + 6, 6 * (j * n + i) : 6 * (j * n + i) + 6] = B[i]
        self._G[:, 6 * n :] *= np.tile(SIGN_ROT, n)[:, None]
        self._G[:, 12 * n :] *= np.tile(SIGN_ROT, n)
        self._space = PoseSpace(n)
        self.ref = np.zeros((n, 7))
        """Reference poses p_d (n, 7), written in place by the callers."""
        self.ref[:, 3] = 1.0
        self.ref_vel = np.zeros((n, 6))
        """Target velocity ṗ_d per arm, world frame (n, 6) [m/s, rad/s]; set it with
        ``set_target_velocity`` (0, the default, is the paper's static target)."""
        self._ref_vel_s = np.zeros(6 * n)  # S ṗ_d
        self._ref_vel_prev_s = np.zeros(6 * n)
        self._moving_ref = False  # skip the feed-forward arithmetic while ṗ_d stays 0
        # One buffer [y_odd (m) | v_even (6n) | f (6n) | p̃ (6n) | v_odd (6n) | y_even (m)]: the
        # product reads [y; v; f; p̃] and writes the new S ṗ and y next to it, alternating between
        # two column orders of G so that nothing is copied back (``_phases``).
        buf = np.zeros(24 * n + 2 * m)
        v0, f, e, v1 = (buf[m + 6 * n * k : m + 6 * n * (k + 1)] for k in range(4))
        self.f_ext = f.reshape(n, 6)
        """Input wrench buffer (n, 6) [N, N m]: ``update(f_ext)`` copies into it unless given it."""
        self._err = e
        self._G_even = np.zeros((6 * n + m, m + 18 * n))  # rows [ṗ; y], columns [y; v; f; p̃]
        self._G_odd = np.zeros((m + 6 * n, 18 * n + m))  # rows [y; ṗ], columns [f; p̃; v; y]
        self._G_even[: 6 * n, m:] = self._G
        self._G_odd[m:, : 18 * n] = np.roll(self._G, -6 * n, axis=1)
        self._G_even[6 * n :, :m] = np.eye(m)  # y ← y + …
        self._G_odd[:m, 18 * n :] = np.eye(m)
        # dt W ṗ = W (dt S G) [v; f; p̃]: the read-out rows are W times these (both orders).
        self._SG_even = dt * self._G * np.tile(SIGN_ROT, n)[:, None]
        self._SG_odd = np.roll(self._SG_even, -6 * n, axis=1)
        self._WSG = np.zeros((m, 18 * n))
        y_odd, y_even = buf[:m].reshape(shape), buf[24 * n + m :].reshape(shape)
        self._phases = (  # (matrix, input, output, old velocity, new velocity, read-out)
            (self._G_even, buf[: m + 18 * n], buf[m + 18 * n :], v0, v1, y_even),
            (self._G_odd, buf[m + 6 * n :], buf[: m + 6 * n], v1, v0, y_odd),
        )
        self._phase = 0
        self._W = np.zeros((m, 6 * n))  # the read-out's W
        self._sign6n = np.tile(SIGN_ROT, n)
        self.pose_conj = np.zeros(7 * n)
        """Commanded poses in conjugate form [p, q*] (``sim.batched``), arms concatenated,
        shape (7 n,): the integrated state."""
        self._pose_c7 = self.pose_conj.reshape(n, 7)
        self._ref_c = np.zeros(7 * n)
        self._ref_flat = self.ref.reshape(-1)  # (a view: ``ref`` is only written in place)
        self._conj_n = np.tile(CONJ, n)
        self._tmp = np.zeros(6 * n)
        self._tmp_m = np.zeros(shape)
        self._tmp_m_flat = self._tmp_m.reshape(-1)
        self.reset(self.ref)

    @property
    def n_arms(self) -> int:
        """Number of stacked controllers."""
        return len(self.params)

    @property
    def pose(self) -> np.ndarray:
        """Commanded poses p (n, 7), a new array (set them with ``reset``)."""
        pose: np.ndarray = self._pose_c7 * CONJ
        return pose

    @property
    def vel(self) -> np.ndarray:
        """Commanded velocities ṗ, world frame (n, 6) [m/s, rad/s], a new array."""
        vel: np.ndarray = (self._phases[self._phase][3] * self._sign6n).reshape(-1, 6)
        return vel

    @property
    def readout(self) -> np.ndarray:
        """The integrated read-out y after the last ``update`` (``set_readout``), in
        ``readout_shape``: a view of the state (fetch it anew after each update; what is written
        into it is what the next update adds to)."""
        return self._phases[self._phase ^ 1][5]

    @property
    def readout_before(self) -> np.ndarray:
        """The read-out y before the last ``update``, in ``readout_shape`` (a view)."""
        return self._phases[self._phase][5]

    def reset(self, pose: np.ndarray) -> None:
        """Set commanded pose and reference to ``pose`` (n, 7), velocity (and read-out) to zero."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (self.n_arms, 7):
            raise AdmittanceError(f"expected poses of shape ({self.n_arms}, 7), got {pose.shape}")
        self.ref[:] = pose
        np.multiply(pose, CONJ, out=self._pose_c7)
        for phase in self._phases:
            phase[2][:] = 0.0
        self._phase = 0  # the same column order after every reset: history-free rounding
        self.set_readout(np.zeros_like(self._W))  # (and y = 0)
        self.ref_vel[:] = 0.0
        self._ref_vel_s[:] = 0.0
        self._ref_vel_prev_s[:] = 0.0
        self._moving_ref = False

    def set_readout(self, W: np.ndarray) -> None:
        """From the next ``update`` on, ``readout`` integrates W ṗ for W (readout_rows, 6n):
        each update adds dt W ṗ (W is read now)."""
        W_mine = self._W
        if W.shape != W_mine.shape:
            raise AdmittanceError(f"expected a read-out of shape {W_mine.shape}, got {W.shape}")
        W_mine[:] = W
        m, n6 = len(W_mine), self._G.shape[0]
        self._G_even[n6:, m:] = np.dot(W_mine, self._SG_even, out=self._WSG)
        self._G_odd[:m, : 3 * n6] = np.dot(W_mine, self._SG_odd, out=self._WSG)

    def set_readout_value(self, y: np.ndarray) -> None:
        """Set the read-out's current value y (``readout_shape``), which the next update adds to."""
        self.readout[...] = y

    def set_target_velocity(self, vel: np.ndarray | None) -> None:
        """Target velocity ṗ_d (n, 6) world frame [m/s, rad/s] from the next tick; None → 0."""
        if vel is None:
            self.ref_vel[:] = 0.0
        else:
            self.ref_vel[:] = vel
        np.multiply(self.ref_vel.reshape(-1), self._sign6n, out=self._ref_vel_s)
        self._moving_ref = bool(self.ref_vel.any() or self._ref_vel_prev_s.any())

    def error(self) -> np.ndarray:
        """Pose error p̃ = p − p_d (world-frame rotation vector for orientation), shape (n, 6)."""
        return -pose_error(self.ref, self.pose)

    def update(self, f_ext: np.ndarray) -> None:
        """Advance one tick with external wrenches ``f_ext`` (n, 6) at the TCP, world frame.

        ``pose``, ``vel`` and ``readout`` then hold the new commanded state.
        """
        G, x, y, v_old, v_new, r = self._phases[self._phase]
        self._phase ^= 1
        moving = self._moving_ref
        if moving:
            v_old -= self._ref_vel_prev_s  # error velocity p̃' = ṗ − ṗ_d
        if f_ext is not self.f_ext:
            self.f_ext[:] = f_ext
        np.multiply(self._ref_flat, self._conj_n, self._ref_c)  # p_d as set from outside
        self._space.difference(self._err, self._ref_c, self.pose_conj)  # S (p − p_d)
        if moving:  # p̃ₙ against p_d at the start of the tick (p_d already moved by ṗ_d dt)
            np.multiply(self._ref_vel_s, self.dt, out=self._tmp)
            self._err += self._tmp
        np.dot(G, x, y)  # backward Euler of eq. 9 (and the read-out)
        if moving:
            v_new += self._ref_vel_s  # ṗ = ṗ_d + p̃'
            np.dot(self._W, self.ref_vel.reshape(-1), out=self._tmp_m_flat)
            self._tmp_m *= self.dt
            r += self._tmp_m
            self._ref_vel_prev_s[:] = self._ref_vel_s
            self._moving_ref = bool(self.ref_vel.any())
        self._space.integrate(self.pose_conj, v_new, self.dt)  # p ⊕ dt ṗ
