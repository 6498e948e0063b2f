"""The page's input paths as numbers and functions: ONE definition for the server, the page's
constants (checked against ``web/static/spacemouse.js`` by a test) and the synthetic operators.

Space-mouse path: the page turns pad/key deflections (each axis clamped to [-1, 1]) into a
bracket-frame twist ``axis × speed slider × max`` (rounded to 1e-5, as ``Math.round``), sends it
at ``PAGE_SEND_HZ`` while any axis is deflected and once as zero on release; the server rejects
twists above ``TWIST_LIMIT_*`` and zeroes a twist not refreshed within ``TWIST_TIMEOUT_S``
(dead-man). Kinesthetic path: the gizmo's drag target pulls the bracket with the saturated spring
``drag_wrench``, recomputed at least every ``DRAG_CHUNK_TICKS`` control ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.ik import quat_mul

PAGE_MAX_LINEAR_MPS = 0.08
"""Bracket speed per axis at full deflection and 100 % speed [m/s] (page ``MAX_LINEAR``; also
the hardware SpaceMouse's full-deflection speed)."""
PAGE_MAX_ANGULAR_RPS = 0.4
"""Angular speed per axis at full deflection and 100 % speed [rad/s] (page ``MAX_ANGULAR``)."""
PAGE_SEND_HZ = 20.0
"""Rate at which the page sends a held twist [Hz] (page ``SEND_HZ``)."""
PAGE_SPEED_RANGE = (0.1, 1.0)
"""Range of the page's speed slider [-] (``#speed`` min/max)."""
PAGE_SPEED_DEFAULT = 0.5
"""The speed slider's initial value [-]."""
TWIST_LIMIT_LINEAR_MPS = 0.25
"""Largest twist linear speed the server accepts [m/s]."""
TWIST_LIMIT_ANGULAR_RPS = 1.5
"""Largest twist angular speed the server accepts [rad/s]."""
TWIST_TIMEOUT_S = 0.3
"""A twist not refreshed within this time decays to zero (dead-man) [s]."""
DRAG_STIFFNESS = (300.0, 15.0)
"""Kinesthetic drag spring: translational [N/m], rotational [N m/rad]."""
DRAG_MAX = (60.0, 6.0)
"""Saturation of the drag wrench: force [N], torque [N m]."""
DRAG_CHUNK_TICKS = 5
"""While dragging, the spring wrench is recomputed at least every this many control ticks."""


class DragConfig(Protocol):
    """Anything carrying the drag spring's parameters (``server.settings.SessionConfig``)."""

    @property
    def drag_stiffness(self) -> tuple[float, float]:
        """Translational [N/m], rotational [N m/rad] stiffness."""
        ...

    @property
    def drag_max(self) -> tuple[float, float]:
        """Force [N], torque [N m] saturation."""
        ...


def _js_round(x: np.ndarray, step: float) -> np.ndarray:
    """``Math.round(x / step) * step``: halves round towards +∞ (NumPy rounds half to even)."""
    return np.floor(x / step + 0.5) * step


def page_twist(axes: np.ndarray, speed: float = PAGE_SPEED_DEFAULT) -> np.ndarray:
    """(6,) bracket-frame twist [m/s, rad/s] the page sends for deflections ``axes`` (6,) [-]:
    each axis clamped to [-1, 1], times the speed slider and the per-axis maximum."""
    lo, hi = PAGE_SPEED_RANGE
    if not lo <= speed <= hi:
        raise ValueError(f"expected speed in [{lo}, {hi}], got {speed}")
    a = np.clip(np.asarray(axes, dtype=float), -1.0, 1.0)
    top = np.array([PAGE_MAX_LINEAR_MPS] * 3 + [PAGE_MAX_ANGULAR_RPS] * 3)
    return _js_round(a * speed * top, 1e-5) + 0.0  # + 0.0 turns -0.0 into 0.0


def twist_accepted(twist: np.ndarray) -> bool:
    """Whether the server's validation accepts ``twist`` (6,): finite, norms within limits."""
    v = np.asarray(twist, dtype=float)
    return bool(
        v.shape == (6,)
        and math.isfinite(float(v.sum()))
        and np.linalg.norm(v[:3]) <= TWIST_LIMIT_LINEAR_MPS
        and np.linalg.norm(v[3:]) <= TWIST_LIMIT_ANGULAR_RPS
    )


class DeadManTwist:
    """The server's held twist: the last one received, zero once older than ``timeout_s``."""

    def __init__(self, timeout_s: float = TWIST_TIMEOUT_S) -> None:
        self.timeout_s = float(timeout_s)
        self._twist = np.zeros(6)
        self._t_received = -math.inf

    def receive(self, twist: np.ndarray, t: float) -> None:
        """A twist (6,) [m/s, rad/s] arrives at time ``t`` [s]."""
        self._twist = np.asarray(twist, dtype=float).copy()
        self._t_received = float(t)

    def current(self, t: float) -> np.ndarray:
        """The twist to hand the world at time ``t`` [s]."""
        if t - self._t_received > self.timeout_s:
            self._twist = np.zeros(6)
        return self._twist


def drag_wrench(bracket: np.ndarray, target: np.ndarray, cfg: DragConfig) -> np.ndarray:
    """(6,) world wrench [N, N m]: saturated spring pulling pose ``bracket`` toward ``target``."""
    kp, kr = cfg.drag_stiffness
    fmax, tmax = cfg.drag_max
    force = kp * (target[:3] - bracket[:3])
    q_cur = bracket[3:] * np.array([1.0, -1.0, -1.0, -1.0])  # conjugate
    q_err = quat_mul(np.asarray(target[3:], dtype=float), q_cur)
    if q_err[0] < 0:
        q_err = -q_err
    torque = kr * 2.0 * q_err[1:]  # small-angle axis * angle
    fn, tn = float(np.linalg.norm(force)), float(np.linalg.norm(torque))
    if fn > fmax:
        force *= fmax / fn
    if tn > tmax:
        torque *= tmax / tn
    return np.concatenate([force, torque])


@dataclass(frozen=True)
class DragSpring:
    """The page's drag spring (``DragConfig`` with the session's defaults)."""

    drag_stiffness: tuple[float, float] = DRAG_STIFFNESS
    """Translational [N/m], rotational [N m/rad] stiffness."""
    drag_max: tuple[float, float] = DRAG_MAX
    """Force [N], torque [N m] saturation."""
