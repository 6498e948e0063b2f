"""``Observation``: one snapshot of the simulated cell, as ``World.observe`` returns it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Observation:
    """One snapshot of the world (arrays stacked in ``World.arms`` order)."""

    t: float
    """Simulation time [s]."""
    mode: str
    """Input mode."""
    grasped: bool
    """Whether the grasp welds hold the bracket."""
    q: np.ndarray
    """Joint positions, shape (n_arms, 6) [rad]."""
    dq: np.ndarray
    """Joint velocities, shape (n_arms, 6) [rad/s]."""
    wrench: np.ndarray
    """Payload-compensated external wrench on the tool, sensor frame, shape (n_arms, 6) [N, N m]."""
    tcp: np.ndarray
    """Measured TCP poses, shape (n_arms, 7)."""
    ref: np.ndarray
    """Admittance reference poses p_d, shape (n_arms, 7)."""
    bracket: np.ndarray
    """Bracket pose, shape (7,)."""
    twist_cmd: np.ndarray
    """Space-mouse twist command, bracket frame, shape (6,) [m/s, rad/s]."""
    user_wrench: np.ndarray
    """Kinesthetic user wrench at the bracket, world frame, shape (6,) [N, N m]."""
    phase_gt: float
    """Ground-truth phase of a scripted demo in [0, 1], nan otherwise."""
    wrench_w: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """Same wrench as ``wrench`` rotated to the world frame, shape (n_arms, 6) [N, N m]."""
