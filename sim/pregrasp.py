"""The arms' pre-grasp configuration: each TCP ``PREGRASP_LIFT_M`` above its handle grasp.

Every reset puts the arms there (the bracket on the table below them); the joint solution is
warm-started from the nominal one (the bracket at its unrandomised start), so it is fast and
the same for the same seed.
"""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from sim.bracket import BracketLayout, start_pose
from sim.grasp import grasp_tcp_poses
from sim.ik import DifferentialIK
from sim.world_inputs import WorldError

PREGRASP_LIFT_M = 0.06
"""Height of the pre-grasp TCPs above the grasp [m]."""

Q_HOME = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
"""Seed of the nominal IK solve per arm [rad]: elbow up, tool down."""


def pregrasp_tcp_poses(layout: BracketLayout, T_wb: np.ndarray) -> np.ndarray:
    """Pre-grasp TCP poses over a bracket at ``T_wb`` (7,), shape (n_arms, 7)."""
    T_pre = grasp_tcp_poses(layout, T_wb)
    T_pre[:, 2] += PREGRASP_LIFT_M
    return T_pre


_NOMINAL: dict[Hashable, np.ndarray] = {}


def nominal_pregrasp_joints(
    ik: DifferentialIK, layout: BracketLayout, *, cache_key: Hashable | None = None
) -> np.ndarray:
    """Joints over the bracket at its nominal start, shape (n_arms, 6) [rad].

    ``cache_key`` (e.g. the ``SceneConfig`` the model was built from) names the model: the solve
    (≈0.1 s, a tenth of a trial) then runs once per key and process, and later calls return a
    copy of its result, the same numbers the solve gives (it starts from ``Q_HOME`` every time).
    """
    key = None if cache_key is None else (cache_key, layout)
    if key in _NOMINAL:
        return _NOMINAL[key].copy()
    T_nominal = pregrasp_tcp_poses(layout, start_pose(layout, 0.0, 0))
    q_home = np.tile(Q_HOME, (len(T_nominal), 1))
    q, _ = ik.solve(q_home, T_nominal, iterations=400, tol=1e-9)
    if key is not None:
        if len(_NOMINAL) >= 16:  # a few scenes per process
            _NOMINAL.clear()
        _NOMINAL[key] = q.copy()
    return q


def pregrasp_joints(ik: DifferentialIK, q_nominal: np.ndarray, T_pre: np.ndarray) -> np.ndarray:
    """Joints reaching ``T_pre`` (n_arms, 7) from ``q_nominal``, shape (n_arms, 6) [rad].

    The IK's scratch state is cleared first so nothing of earlier solves or ticks carries over;
    ``WorldError`` if the poses are out of reach.
    """
    ik.reset()
    q, err = ik.solve(q_nominal, T_pre, iterations=200, tol=1e-7)
    if err > 1e-4:
        raise WorldError(f"expected the pre-grasp pose to be reachable, IK error {err:.3g}")
    return q
