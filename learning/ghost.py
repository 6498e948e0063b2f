"""The predicted bracket path of an EnBIP ensemble: the "ghost" drawn while a person teleoperates.

Every ensemble member s_e = [φ_e, φ̇_e, w_e] predicts the rest of the task, Φ(φ)ᵀ w_e + offset at
the phases φ = φ_e + u (1 − φ_e), u ∈ [0, 1] (each member from its *own* phase to the end, so the
spread covers the phase uncertainty as well as the weight uncertainty). The bracket position of a
member's prediction comes from

- the model's ``bracket_pose[0..2]`` dimensions when it has them, else
- its ``ref_pose`` controls (the arms' reference TCP poses): p_b = p_t + R(q_t) p_tb per arm, with
  p_tb the bracket origin in the TCP frame (measured now, the grasp is rigid), averaged over the
  arms. That is the *commanded* bracket path: while moving it runs ahead of the measured one by
  the admittance tracking lag (up to ≈3 cm mid-motion on the scripted demos; the two meet at the
  end, ``tests/server/test_ghost.py``).

The band is the ensemble's spread at each u: σ_max(u), the largest principal standard deviation of
the members' positions (a sphere of radius 2 σ_max holds the ±2σ ellipsoid). It is the EnKF's
posterior covariance, carried through the basis by sampling (the ensemble *is* the posterior).
Pure numpy and scipy: no MuJoCo here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from learning.enbip import EnBIP
from learning.errors import DimensionNameError, ShapeError
from learning.features import CONTROL_KEY, key_names

BRACKET_KEY = "bracket_pose"
"""The demo key of the bracket pose (7 columns, position first)."""


@dataclass(frozen=True)
class PredictedPath:
    """One ghost: the ensemble's mean bracket path to the task's end and its ±2σ band."""

    mean: np.ndarray
    """Mean bracket position along the rest of the task [m], shape (n, 3)."""
    band: np.ndarray
    """2 σ_max at each point [m], shape (n,) (σ_max: largest principal std of the members)."""
    phase_mean: float
    """Ensemble mean phase φ ∈ [0, 1] the path starts from."""
    phase_std: float
    """Ensemble standard deviation of φ."""
    source: str
    """Where the positions come from: ``"bracket_pose"`` or ``"ref_pose"``."""

    def to_json(self) -> dict[str, object]:
        """Plain JSON values (positions rounded to 0.1 mm)."""
        return {
            "mean": np.round(self.mean, 4).tolist(),
            "band": np.round(self.band, 4).tolist(),
            "phase_mean": round(self.phase_mean, 4),
            "phase_std": round(self.phase_std, 4),
            "source": self.source,
        }


def grasp_offsets(tcp: np.ndarray, bracket: np.ndarray) -> np.ndarray:
    """Bracket origin in each TCP frame, p_tb = R(q_t)ᵀ (p_b − p_t), shape (n_arms, 3) [m].

    ``tcp`` shape (n_arms, 7) and ``bracket`` shape (7,), poses [x, y, z, qw, qx, qy, qz].
    """
    tcp = np.asarray(tcp, dtype=float).reshape(-1, 7)
    p_b = np.asarray(bracket, dtype=float).reshape(7)[:3]
    R_wt = Rotation.from_quat(tcp[:, [4, 5, 6, 3]])  # scipy: xyzw
    p_tb: np.ndarray = R_wt.inv().apply(p_b - tcp[:, :3])
    return p_tb.reshape(-1, 3)


class GhostPredictor:
    """Bracket-path predictions of one EnBIP model (which columns hold what, looked up once)."""

    def __init__(self, model: EnBIP, *, n_points: int = 30) -> None:
        if n_points < 2:
            raise ShapeError(f"n_points: expected at least 2, got {n_points}")
        self.model, self.n_points = model, int(n_points)
        names = set(model.dim_names)
        bracket = key_names(BRACKET_KEY, 3)
        if set(bracket) <= names:
            self.source = BRACKET_KEY
            self._cols = model.index(bracket)
            self.n_arms = 0
        else:
            n_ref = sum(n.startswith(CONTROL_KEY + "[") for n in model.dim_names)
            if n_ref == 0 or n_ref % 7:
                raise DimensionNameError(
                    f"ghost: expected {BRACKET_KEY}[0..2] or {CONTROL_KEY} columns (7 per arm) "
                    f"among the model's dimensions, got {model.dim_names[:4]}…"
                )
            self.source = CONTROL_KEY
            self.n_arms = n_ref // 7
            self._cols = model.index(key_names(CONTROL_KEY, n_ref))

    def predict(self, ensemble: np.ndarray, p_tb: np.ndarray | None = None) -> PredictedPath:
        """The path of ``ensemble`` (shape (E, 2 + D·B), model dimension order, as
        ``PhaseEnKF.ensemble`` gives it); ``p_tb`` (n_arms, 3) [m] for a ``ref_pose`` model."""
        m = self.model
        X = np.asarray(ensemble, dtype=float)
        D, B = len(m.dim_names), m.spec.n_basis
        if X.ndim != 2 or X.shape[1] != 2 + D * B or X.shape[0] < 2:
            raise ShapeError(f"ensemble: expected shape (E >= 2, {2 + D * B}), got {X.shape}")
        E, n = X.shape[0], self.n_points
        phi0 = np.clip(X[:, 0], 0.0, 1.0)
        u = np.linspace(0.0, 1.0, n)
        phases = phi0[:, None] + u[None, :] * (1.0 - phi0[:, None])  # (E, n)
        Phi = m.spec.evaluate(phases.reshape(-1)).reshape(E, n, B)
        W = X[:, 2:].reshape(E, D, B)[:, self._cols]  # (E, C, B)
        Y = np.einsum("enb,ecb->enc", Phi, W) + m.offset[self._cols]  # (E, n, C)
        P = Y if self.source == BRACKET_KEY else self._bracket_from_refs(Y, p_tb)
        mean = P.mean(axis=0)
        C = P - mean
        cov = np.einsum("eni,enj->nij", C, C) / (E - 1)  # (n, 3, 3)
        sigma_max = np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[:, -1], 0.0))
        return PredictedPath(
            mean=mean, band=2.0 * sigma_max, phase_mean=float(np.mean(X[:, 0])),
            phase_std=float(np.std(X[:, 0], ddof=1)), source=self.source,
        )  # fmt: skip

    def _bracket_from_refs(self, Y: np.ndarray, p_tb: np.ndarray | None) -> np.ndarray:
        """Bracket positions (E, n, 3) from predicted reference poses Y (E, n, 7·n_arms)."""
        if p_tb is None:
            raise ShapeError("p_tb: expected the grasp offsets (n_arms, 3) for a ref_pose model")
        p_tb = np.asarray(p_tb, dtype=float)
        if p_tb.shape != (self.n_arms, 3):
            raise ShapeError(f"p_tb: expected shape ({self.n_arms}, 3), got {p_tb.shape}")
        E, n, _ = Y.shape
        poses = Y.reshape(E * n, self.n_arms, 7)
        q = poses[:, :, 3:]
        q = q / np.maximum(np.linalg.norm(q, axis=2, keepdims=True), 1e-9)
        out = np.zeros((E * n, 3))
        for a in range(self.n_arms):
            R_wt = Rotation.from_quat(q[:, a][:, [1, 2, 3, 0]])
            out += poses[:, a, :3] + R_wt.apply(p_tb[a])
        return (out / self.n_arms).reshape(E, n, 3)
