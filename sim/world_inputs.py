"""What the world accepts as commands: the input modes and the checks on commanded arrays.

``World`` validates every command through these before it touches a buffer, so bad input
raises ``WorldError`` and leaves the state as it was.
"""

from __future__ import annotations

import math
from typing import Literal

import mujoco
import numpy as np

from sim.errors import SimError
from sim.vocabulary import Modality

InputMode = Literal["idle", Modality, "policy", "scripted"]


class WorldError(SimError, ValueError):
    """A command to the world was malformed (wrong shape, non-finite, unknown name)."""


def finite_array(x: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``x`` as a new float array of ``shape`` with only finite entries, else ``WorldError``."""
    arr = np.array(x, dtype=float)
    if arr.shape != shape:
        raise WorldError(f"expected {what} of shape {shape}, got {arr.shape}")
    if not math.isfinite(arr.sum()):
        raise WorldError(f"expected finite {what}, got {arr.tolist()}")
    return arr


def unit_quats(poses: np.ndarray) -> np.ndarray:
    """Normalise the quaternion part of poses (7,) or (n, 7) in place and return them."""
    for q in poses.reshape(-1, 7)[:, 3:]:
        if not mujoco.mju_normalize4(q) > 1e-9:
            raise WorldError("expected non-zero quaternions in poses, got a zero quaternion")
    return poses
