"""Per-tick helpers that do the work of several arms in one call (issue 15: the loop's cost).

A NumPy or MuJoCo call costs about a microsecond whatever its size, so the control tick is
cheap when it makes few calls on preallocated buffers:

* ``index_view``: a strided *view* equal to ``a[index]`` for an affine index grid (each arm's
  six joints, sites or sensors at a fixed spacing), so per-tick reads and writes need no fancy
  indexing (which copies) and no per-arm loop.
* ``PoseSpace``: n poses as the qpos of n free joints of a tiny MuJoCo model, so that
  ``mj_differentiatePos`` and ``mj_integratePos`` compute all arms' pose errors and pose updates
  in one call each. MuJoCo's free joint works in the *local* frame (q₂ = q₁ exp(ω)); the
  admittance works in the world frame (q ← exp(dt ω) q, error log(q q_d⁻¹)). Both are the same
  maps on conjugate quaternions q* = q⁻¹: (q_d*)⁻¹ q* = q_d q⁻¹ and (exp(dt ω) q)* = q* exp(−dt ω),
  so the poses are held with conjugated quaternions ("conjugate form", ``CONJ``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.errors import SimError

CONJ = np.array([1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
"""Multiplier from a pose [p, q] to its conjugate form [p, q*] and back, shape (7,)."""

SIGN_ROT = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
"""Multiplier flipping the rotational half of a twist [v, ω] → [v, −ω], shape (6,)."""


class IndexLayoutError(SimError, ValueError):
    """An index set is not an affine grid, so no strided view can stand for it."""


def index_view(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """A view of ``a`` (indexed along its first axis) equal to ``a[index]``.

    ``index`` shape (n,) or (n, k) must be an affine grid of valid indices (non-negative
    constant steps along each axis, e.g. each arm's six contiguous joints with the arms a fixed
    distance apart, as ``sim.scene`` builds them), else ``IndexLayoutError``. Writes through the
    view reach ``a``.
    """
    idx = np.asarray(index, dtype=np.intp)
    bad = IndexLayoutError(f"expected an affine grid of indices below {a.shape[0]}, got {idx}")
    if idx.ndim not in (1, 2) or idx.size == 0 or idx.min() < 0 or idx.max() >= a.shape[0]:
        raise bad
    grid = idx.reshape(idx.shape[0], -1)
    step_i = int(grid[1, 0] - grid[0, 0]) if grid.shape[0] > 1 else 0
    step_j = int(grid[0, 1] - grid[0, 0]) if grid.shape[1] > 1 else 0
    affine = (
        grid[0, 0] + step_i * np.arange(grid.shape[0])[:, None] + step_j * np.arange(grid.shape[1])
    )
    if step_i < 0 or step_j < 0 or not np.array_equal(affine, grid):
        raise bad
    row = a.strides[0]
    steps = (step_i, step_j)[: idx.ndim]
    return np.lib.stride_tricks.as_strided(
        a[grid[0, 0] :],
        shape=idx.shape + a.shape[1:],
        strides=tuple(s * row for s in steps) + a.strides[1:],
        writeable=a.flags.writeable,
    )


class PoseSpace:
    """n poses [x, y, z, qw, qx, qy, qz] in conjugate form as one flat vector, shape (7 n,)."""

    def __init__(self, n: int) -> None:
        spec = mujoco.MjSpec()
        for _ in range(n):
            body = spec.worldbody.add_body()
            body.add_freejoint()
            body.add_geom(size=[0.01, 0.0, 0.0])
        self.model = spec.compile()
        self.n = n

    def difference(self, out: np.ndarray, T_from_c: np.ndarray, T_to_c: np.ndarray) -> None:
        """``out`` (6 n,) ← [p_to − p_from, log(q_from q_to⁻¹)] per pose, poses in conjugate form
        (7 n,) (world-frame rotation vector [rad], the negated admittance orientation error)."""
        mujoco.mj_differentiatePos(self.model, out, 1.0, T_from_c, T_to_c)

    def integrate(self, T_c: np.ndarray, twist_s: np.ndarray, dt: float) -> None:
        """In place: p ← p + dt v, q ← exp(dt ω) q (normalised) per pose, ``T_c`` (7 n,) in
        conjugate form, ``twist_s`` = [v, −ω] per pose (6 n,) [m/s, rad/s], ``dt`` [s]."""
        mujoco.mj_integratePos(self.model, T_c, twist_s, dt)
