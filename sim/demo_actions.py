"""Action normalisation of demos: reference-pose deltas <-> actions in [-1, 1].

`reference_actions` turns reference poses into normalised per-sample deltas plus the scale/offset
stored in a demo's attrs; `actions_to_deltas` maps them back exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.demo_errors import InvalidDemoError


@dataclass(frozen=True, kw_only=True)
class ActionBounds:
    """Nominal per-sample bounds of reference deltas that map to ±1 (widened if exceeded)."""

    linear_m: float = 0.01
    """Position delta per sample that maps to 1 [m] (1 m/s at 100 Hz)."""
    quat: float = 0.05
    """Quaternion-component delta per sample that maps to 1 [-]."""


DEFAULT_ACTION_BOUNDS = ActionBounds()


def reference_actions(
    ref: np.ndarray, *, bounds: ActionBounds = DEFAULT_ACTION_BOUNDS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised actions from reference poses.

    Args:
        ref: reference poses, shape (N, 7 n_arms).
        bounds: nominal scale; a column whose deltas exceed it gets its scale widened so that
            every action stays in [-1, 1] and the mapping back stays exact.

    Returns:
        actions shape (N, 7 n_arms) float32, scale shape (7 n_arms,), offset shape (7 n_arms,).
    """
    ref = np.asarray(ref, dtype=np.float64)
    if ref.ndim != 2 or ref.shape[1] % 7 != 0 or ref.shape[0] < 1:
        raise InvalidDemoError(f"ref must have shape (N>=1, 7*n_arms), got {ref.shape}")
    delta = np.zeros_like(ref)
    delta[:-1] = np.diff(ref, axis=0)
    nominal = np.tile([bounds.linear_m] * 3 + [bounds.quat] * 4, ref.shape[1] // 7)
    scale = np.maximum(nominal, np.abs(delta).max(axis=0) * (1.0 + 1e-6))
    offset = np.zeros_like(scale)
    actions = np.clip((delta - offset) / scale, -1.0, 1.0).astype(np.float32)
    return actions, scale, offset


def actions_to_deltas(actions: np.ndarray, scale: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Reference deltas shape (N, A) from actions shape (N, A) and attrs scale/offset shape (A,)."""
    deltas: np.ndarray = np.asarray(actions, np.float64) * np.asarray(scale) + np.asarray(offset)
    return deltas
