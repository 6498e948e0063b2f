"""The demo schema: observation keys and widths, required attrs, and the check of one demo.

``schema_problem`` names the first violation of a demo's arrays and attrs (or None); the file
layout around it is in ``sim/dataset.py``. This module never imports MuJoCo.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

OBS_KEYS: tuple[str, ...] = (
    "joint_pos", "joint_vel", "ft", "tcp_pose", "bracket_pose",
    "ref_pose", "twist_cmd", "user_wrench", "phase", "time",
)  # fmt: skip
"""Observation keys every demo holds (extra keys are allowed and kept)."""
PER_ARM_DIMS: dict[str, int] = {
    "joint_pos": 6, "joint_vel": 6, "ft": 6, "tcp_pose": 7, "ref_pose": 7,
}  # fmt: skip
"""Columns per arm of the multi-arm keys (arms concatenated in ``World.arms`` order)."""
FIXED_DIMS: dict[str, int] = {
    "bracket_pose": 7, "twist_cmd": 6, "user_wrench": 6, "phase": 1, "time": 1,
}  # fmt: skip
"""Columns of the single-width keys."""
REQUIRED_ATTRS: dict[str, type] = {"mode": str, "operator": str, "success": bool}
"""Attrs every demo carries, with their types."""
RESERVED_ATTRS = ("num_samples", "json_attrs")
"""Demo attrs ``save_demos`` writes itself (a demo may not carry them)."""


def schema_problem(
    obs: Mapping[str, np.ndarray],
    actions: np.ndarray,
    states: np.ndarray,
    attrs: Mapping[str, object],
) -> str | None:
    """The first schema violation of a demo's arrays and attrs, or None."""
    missing = [k for k in OBS_KEYS if k not in obs]
    if missing:
        return f"obs is missing keys {missing} (expected {list(OBS_KEYS)})"
    jp = np.shape(obs["joint_pos"])
    if len(jp) != 2 or jp[1] not in (6, 12):
        return f"obs/joint_pos must have shape (N, 6) or (N, 12), got {jp}"
    n, n_arms = jp[0], jp[1] // 6
    if n < 1:
        return "demo has no samples (N = 0)"
    dims = {k: d * n_arms for k, d in PER_ARM_DIMS.items()} | FIXED_DIMS
    for key, value in obs.items():
        width = dims.get(key)
        shape = np.shape(value)
        if len(shape) != 2 or shape[0] != n or (width is not None and shape[1] != width):
            return f"obs/{key} must have shape ({n}, {width or 'D'}), got {shape}"
        if np.asarray(value).dtype != np.float32:
            return f"obs/{key} must be float32, got {np.asarray(value).dtype}"
    t = np.asarray(obs["time"])[:, 0]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        return "obs/time must be finite and strictly increasing"
    a_width = 7 * n_arms
    if np.shape(actions) != (n, a_width) or np.asarray(actions).dtype != np.float32:
        return f"actions must be float32 shape ({n}, {a_width}), got {describe(actions)}"
    if not np.all(np.abs(actions) <= 1.0):
        return "actions must be finite and within [-1, 1]"
    if np.ndim(states) != 2 or np.shape(states)[0] != n or np.asarray(states).dtype != np.float64:
        return f"states must be float64 shape ({n}, S), got {describe(states)}"
    for key, kind in REQUIRED_ATTRS.items():
        if not isinstance(attrs.get(key), kind):
            return f"attr {key!r} must be {kind.__name__}, got {attrs.get(key)!r}"
    for key in ("action_scale", "action_offset"):
        if np.asarray(attrs.get(key)).shape != (a_width,):
            return f"attr {key!r} must have shape ({a_width},), got {describe(attrs.get(key))}"
    if not np.all(np.asarray(attrs["action_scale"]) > 0):
        return "attr 'action_scale' must be positive"
    bad = [k for k in attrs if k in RESERVED_ATTRS]
    return f"attrs {bad} are reserved (written by save_demos)" if bad else None


def describe(value: object) -> str:
    return f"{getattr(value, 'dtype', type(value).__name__)} shape {np.shape(value)}"  # type: ignore[call-overload]
