"""``Observation``: one snapshot of the simulated cell, as ``World.observe`` returns it.

All array fields live in one flat vector ``values`` (layout: ``observation_layout``), so a
snapshot is one copy of the world's buffers (``observation_sources``) and a recorder keeps it
whole; the fields are views of ``values`` made on access.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sim.errors import SimError

_FIELDS: tuple[tuple[str, int, bool], ...] = (
    ("q", 6, True),
    ("dq", 6, True),
    ("wrench", 6, True),
    ("tcp", 7, True),
    ("ref", 7, True),
    ("wrench_w", 6, True),
    ("bracket", 7, False),
    ("twist_cmd", 6, False),
    ("user_wrench", 6, False),
)
"""Array fields in ``values`` order: (name, width, per arm: one row of ``width`` per arm)."""

DEMO_FIELDS: dict[str, str] = {
    "joint_pos": "q",
    "joint_vel": "dq",
    "ft": "wrench",
    "tcp_pose": "tcp",
    "bracket_pose": "bracket",
    "ref_pose": "ref",
    "twist_cmd": "twist_cmd",
    "user_wrench": "user_wrench",
}
"""Demo obs key (``sim.dataset``) → the array field recording it (flat, arms concatenated); a demo
also holds ``phase``, ``time`` (since the first sample [s]) and ``grasped`` (``sim.recorder``)."""


class ObservationError(SimError, ValueError):
    """Arrays given for an observation do not have the layout's shapes."""


@lru_cache(maxsize=8)
def observation_layout(n_arms: int) -> dict[str, tuple[slice, tuple[int, ...]]]:
    """Array field name → (slice of ``values``, shape) for ``n_arms`` arms."""
    layout: dict[str, tuple[slice, tuple[int, ...]]] = {}
    start = 0
    for name, width, per_arm in _FIELDS:
        shape = (n_arms, width) if per_arm else (width,)
        size = n_arms * width if per_arm else width
        layout[name] = (slice(start, start + size), shape)
        start += size
    return layout


def observation_size(n_arms: int) -> int:
    """Length of ``values`` for ``n_arms`` arms."""
    return sum(n_arms * width if per_arm else width for _, width, per_arm in _FIELDS)


def observation_sources(**arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The array fields (each of the layout's shape, any strides) in ``values`` order: then
    ``np.concatenate(sources, axis=None, out=values)`` packs them."""
    return tuple(arrays[name] for name, _, _ in _FIELDS)


@dataclass(frozen=True, slots=True)
class Observation:
    """One snapshot of the world (arrays stacked in ``World.arms`` order)."""

    values: np.ndarray
    """All array fields, one flat vector of length ``observation_size(n_arms)``."""
    n_arms: int
    """Number of arms."""
    t: float
    """Simulation time [s]."""
    mode: str
    """Input mode."""
    grasped: bool
    """Whether the grasp welds hold the bracket."""
    phase_gt: float
    """Ground-truth phase of a scripted demo in [0, 1], nan otherwise."""

    @classmethod
    def of(
        cls, *, t: float, mode: str, grasped: bool, phase_gt: float, **arrays: np.ndarray
    ) -> Observation:
        """An observation from its fields (``wrench_w`` defaults to zeros); checks the shapes."""
        q_shape = np.shape(arrays["q"]) if "q" in arrays else ()
        if len(q_shape) != 2:
            raise ObservationError(f"expected q of shape (n_arms, 6), got {q_shape}")
        layout = observation_layout(q_shape[0])
        arrays.setdefault("wrench_w", np.zeros((q_shape[0], 6)))
        if set(arrays) != set(layout):
            raise ObservationError(f"expected the arrays {sorted(layout)}, got {sorted(arrays)}")
        for name, (_, shape) in layout.items():
            if np.shape(arrays[name]) != shape:
                raise ObservationError(
                    f"expected {name} of shape {shape}, got {np.shape(arrays[name])}"
                )
        values = np.concatenate(observation_sources(**arrays), axis=None)
        return cls(values, q_shape[0], float(t), mode, bool(grasped), float(phase_gt))

    def _field(self, name: str) -> np.ndarray:
        span, shape = observation_layout(self.n_arms)[name]
        return self.values[span].reshape(shape)

    @property
    def q(self) -> np.ndarray:
        """Joint positions, shape (n_arms, 6) [rad]."""
        return self._field("q")

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, shape (n_arms, 6) [rad/s]."""
        return self._field("dq")

    @property
    def wrench(self) -> np.ndarray:
        """Payload-compensated external wrench on the tool, sensor frame, shape (n_arms, 6)
        [N, N m]."""
        return self._field("wrench")

    @property
    def tcp(self) -> np.ndarray:
        """Measured TCP poses, shape (n_arms, 7)."""
        return self._field("tcp")

    @property
    def ref(self) -> np.ndarray:
        """Admittance reference poses p_d, shape (n_arms, 7)."""
        return self._field("ref")

    @property
    def wrench_w(self) -> np.ndarray:
        """Same wrench as ``wrench`` rotated to the world frame, shape (n_arms, 6) [N, N m]."""
        return self._field("wrench_w")

    @property
    def bracket(self) -> np.ndarray:
        """Bracket pose, shape (7,)."""
        return self._field("bracket")

    @property
    def twist_cmd(self) -> np.ndarray:
        """Space-mouse twist command, bracket frame, shape (6,) [m/s, rad/s]."""
        return self._field("twist_cmd")

    @property
    def user_wrench(self) -> np.ndarray:
        """Kinesthetic user wrench at the bracket, world frame, shape (6,) [N, N m]."""
        return self._field("user_wrench")
