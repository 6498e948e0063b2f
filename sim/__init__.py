"""Bimanual: the simulated world (MuJoCo UR5 + UR10 bracket insertion).

``import sim`` stays light (no MuJoCo), so ``sim.dataset`` can be used without it. The main
names load lazily on first access: ``sim.World``, ``sim.SceneConfig``, ``sim.Observation``,
``sim.scripted_insertion``.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "World": "sim.world",
    "Observation": "sim.observation",
    "InputMode": "sim.world",
    "WorldError": "sim.world",
    "SceneConfig": "sim.scene",
    "build_scene": "sim.scene",
    "AdmittanceParams": "sim.admittance",
    "scripted_insertion": "sim.planner",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
