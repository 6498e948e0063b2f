"""Model dimensions: named columns ``"<key>[<i>]"`` of demonstrations and live observations.

``demo_matrix`` stacks demo arrays (``Demo.obs[key]``, each shape (T, D_key)) into one (T, D)
matrix; ``observation_vector`` reads the same names from a live ``sim.world.Observation``
(duck-typed attribute access, so this module never imports MuJoCo).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any, Protocol

import numpy as np

from learning.errors import DimensionNameError, ShapeError
from sim.observation import DEMO_FIELDS

OBSERVE_GROUPS: dict[str, str] = {
    "joints": "joint_pos",
    "ft": "ft",
    "bracket": "bracket_pose",
}
"""Observation group (as chosen in the UI / CLI, ``ObserveGroup``) → demo key."""
CONTROL_KEY = "ref_pose"
"""The demo key of the controls: admittance reference poses, (n_arms·7) columns."""

OBSERVATION_FIELDS = DEMO_FIELDS
"""Demo key → attribute of ``sim.observation.Observation`` holding the same quantity."""
_NAME = re.compile(r"^([a-z_]+)\[(\d+)\]$")


def dim_name(key: str, i: int) -> str:
    """Standard name of column i of ``key``, e.g. ``"joint_pos[3]"``."""
    return f"{key}[{i}]"


def parse_dim_name(name: str) -> tuple[str, int]:
    """Split ``"key[i]"`` into (key, i); raise DimensionNameError for other forms."""
    m = _NAME.match(name)
    if m is None:
        raise DimensionNameError(f"dimension name: expected the form 'key[i]', got {name!r}")
    return m.group(1), int(m.group(2))


class DemoLike(Protocol):
    """What models read of a demonstration (``sim.dataset.Demo`` is one)."""

    @property
    def obs(self) -> Mapping[str, np.ndarray]:
        """Observation key → samples, shape (T, D) (or (T,))."""
        ...


def key_names(key: str, n: int) -> list[str]:
    """Names of the n columns of ``key``."""
    return [dim_name(key, i) for i in range(n)]


def demo_matrix(demo: DemoLike, keys: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """Concatenate ``demo.obs[key]`` for the keys: (array shape (T, D), dim names)."""
    cols, names = [], []
    T = None
    for key in keys:
        if key not in demo.obs:
            raise DimensionNameError(
                f"demo: expected observation key {key!r}, got keys {sorted(demo.obs)}"
            )
        a = np.asarray(demo.obs[key], dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or (T is not None and a.shape[0] != T):
            raise ShapeError(f"demo obs {key!r}: expected shape ({T or 'T'}, D), got {a.shape}")
        T = a.shape[0]
        cols.append(a)
        names += key_names(key, a.shape[1])
    if not cols:
        raise DimensionNameError("demo_matrix: expected at least one key, got none")
    return np.concatenate(cols, axis=1), names


@lru_cache(maxsize=64)
def _plan(names: tuple[str, ...]) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
    """Group names by Observation attribute: (attribute, positions in output, column indices)."""
    groups: dict[str, tuple[list[int], list[int]]] = {}
    for pos, name in enumerate(names):
        key, i = parse_dim_name(name)
        if key not in OBSERVATION_FIELDS:
            raise DimensionNameError(
                f"dimension {name!r}: expected a key of {sorted(OBSERVATION_FIELDS)}, got {key!r}"
            )
        out, idx = groups.setdefault(OBSERVATION_FIELDS[key], ([], []))
        out.append(pos)
        idx.append(i)
    return tuple((attr, np.array(o), np.array(i)) for attr, (o, i) in groups.items())


def observation_vector(obs: Any, names: Sequence[str]) -> np.ndarray:
    """Values of the named dimensions read from a ``sim.world.Observation``, shape (len(names),).

    Per-arm arrays are flattened row-major (arms in ``World.arms`` order), matching the column
    order of the demo files.
    """
    names = tuple(names)
    y = np.empty(len(names))
    for attr, pos, idx in _plan(names):
        flat = np.asarray(getattr(obs, attr), dtype=float).reshape(-1)
        if idx.max() >= flat.size:
            raise ShapeError(
                f"observation.{attr}: expected at least {idx.max() + 1} values, got {flat.size}"
            )
        y[pos] = flat[idx]
    return y
