"""Gripper commands of a teleoperating driver: release the bracket (a demo that ends seated and
released is a success) and grasp it again where the last grasp held it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from sim.ik import pose_inv, pose_mul

if TYPE_CHECKING:
    from sim.world import World

GripAction = Literal["release", "grasp"]
GRIP_ACTIONS: tuple[str, ...] = get_args(GripAction)
GRASP_REACH_M = 0.015
"""A grasp engages only with each TCP within this distance of its last grasp on the bracket [m]
(an arm that lets go of its load rises by up to ≈8 mm: the single-arm UR5 is compliant)."""
GRASP_REACH_DEG = 5.0
"""... and within this angle of it [deg]."""


def grip_problem(world: World, action: str) -> str | None:
    """Why ``action`` cannot be done on ``world`` now (call under the world lock), or None."""
    if action == "release":
        return None if world.grasped else "the grippers are already open"
    if world.grasped:
        return "the grippers already hold the bracket"
    tcp = world.tcp_poses()
    T_bt = pose_mul(pose_inv(np.broadcast_to(world.bracket_pose(), tcp.shape)), tcp)
    held = world.bracket_ref.T_bt
    dist = float(np.linalg.norm(T_bt[:, :3] - held[:, :3], axis=1).max())
    dots = np.abs(np.einsum("ni,ni->n", T_bt[:, 3:], held[:, 3:]))
    angle = math.degrees(2.0 * math.acos(min(1.0, float(dots.min()))))
    if dist > GRASP_REACH_M or angle > GRASP_REACH_DEG:
        return (
            f"the grippers are {dist * 1e3:.0f} mm / {angle:.0f}° from their grasp on the bracket"
            f" (at most {GRASP_REACH_M * 1e3:.0f} mm / {GRASP_REACH_DEG:.0f}°): move them back"
            " onto the bracket, or press Reset"
        )
    return None
