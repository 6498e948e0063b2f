"""Wrist wrenches [force [N], torque [N m]], shape (n, 6): frames, reference points, payload,
and the kinesthetic deadband.
"""

from __future__ import annotations

import numpy as np

GRAVITY_W = np.array([0.0, 0.0, -9.81])
"""Gravity in the world frame [m/s²]."""


KINESTHETIC_DEADBAND = (0.05, 0.03)
"""Wrist wrench deadband in kinesthetic mode (force [N], torque [N m]), ``deadband_wrench``.

Hand guiding sets p_d = p each tick, so eq. 8 loses its spring and integrates any wrench the
payload compensation leaves: the two arms' closed chain shares the bracket's load in a way the
equal-share model misses by up to 0.017 N m at rest, mostly about the bracket's long axis, and
the untouched bracket rolled ≈0.1°/s (issue 11). Hand-guiding controllers drop such sensor
residue with a deadband; the kinesthetic drag spring (300 N/m, 15 N m/rad) crosses this one
within 0.2 mm / 0.12°.
"""


def deadband_wrench(wrench: np.ndarray, force_n: float, torque_nm: float) -> np.ndarray:
    """Soft deadband of wrenches (n, 6): each force and torque loses ``force_n`` [N] /
    ``torque_nm`` [N m] of its magnitude (zero inside the band), its direction kept; continuous,
    so a growing push starts moving the arm smoothly. Returns a new array."""
    out = np.array(wrench, dtype=float)
    for part, band in ((out[:, :3], force_n), (out[:, 3:], torque_nm)):
        mag = np.sqrt(np.einsum("ni,ni->n", part, part))[:, None]
        part *= np.clip(1.0 - band / np.maximum(mag, 1e-12), 0.0, None)
    return out


def wrench_to_world(wrench_s: np.ndarray, R_ws: np.ndarray) -> np.ndarray:
    """Rotate sensor-frame wrenches to the world frame, shapes (n, 6), (n, 3, 3) → (n, 6)."""
    f = np.einsum("nij,nj->ni", R_ws, wrench_s[:, :3])
    t = np.einsum("nij,nj->ni", R_ws, wrench_s[:, 3:])
    return np.concatenate((f, t), axis=1)


def shift_wrench(wrench_w: np.ndarray, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """Express world wrenches about another point: τ_to = τ_from + (p_from − p_to) × f.

    Shapes (n, 6), (n, 3), (n, 3) → (n, 6).
    """
    f = wrench_w[:, :3]
    t = wrench_w[:, 3:] + np.cross(p_from - p_to, f)
    return np.concatenate((f, t), axis=1)


def payload_wrench_s(mass: np.ndarray, com_s: np.ndarray, R_ws: np.ndarray) -> np.ndarray:
    """Sensor reading a static payload produces, in the sensor frame, shape (n, 6).

    ``mass`` shape (n,) [kg], ``com_s`` payload centre of mass in the sensor frame, shape (n, 3)
    [m]. The flange holds the payload up: f = −m g, τ = c × f (both rotated into the sensor frame).
    """
    g_s = np.einsum("nji,j->ni", R_ws, GRAVITY_W)
    f_s = -mass[:, None] * g_s
    return np.concatenate((f_s, np.cross(com_s, f_s)), axis=1)
