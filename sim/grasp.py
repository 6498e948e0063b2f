"""Grasp geometry: where the tool centre points hold a bracket's handles."""

from __future__ import annotations

import numpy as np

from sim.bracket import BracketLayout
from sim.ik import pose_mul

__all__ = ["grasp_tcp_poses"]


def grasp_tcp_poses(layout: BracketLayout, T_wb: np.ndarray) -> np.ndarray:
    """Nominal TCP poses grasping the handles of a bracket at ``T_wb`` (7,), shape (n_arms, 7).

    Tool z points down (TCP 22 mm below the handle top), fingers close along bracket y.
    """
    T_bt = np.zeros((len(layout.handle_x), 7))
    T_bt[:, 0] = layout.handle_x
    T_bt[:, 2] = layout.handle_top_offset_m - 0.022
    T_bt[:, 3:] = [0.0, 0.0, 1.0, 0.0]
    return pose_mul(np.broadcast_to(T_wb, T_bt.shape), T_bt)
