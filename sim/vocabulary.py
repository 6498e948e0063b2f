"""Names and ranges shared by the world, the CLIs, the server's settings and REST schemas, and
evaluation: each spelled once, here. Imports nothing heavy (no MuJoCo), so CLIs and schemas may
import it freely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

__all__ = [
    "LAYOUT_PUSH_DIRECTIONS",
    "MODALITIES",
    "PUSH_DIRECTIONS",
    "PUSH_TARGETS",
    "PUSH_TRIGGERS",
    "SCENE_KINDS",
    "START_MARGIN_M",
    "TOLERANCE_MM",
    "LayoutPushDirection",
    "Modality",
    "PushDirection",
    "PushTarget",
    "PushTrigger",
    "Range",
    "SceneKind",
]

SceneKind = Literal["bimanual", "single"]
"""Two arms and four pegs, or one UR5 and two pins."""
SCENE_KINDS: tuple[SceneKind, ...] = get_args(SceneKind)

Modality = Literal["space_mouse", "kinesthetic"]
"""The page's teaching inputs (the paper's two methods): a 6-DoF space mouse, or dragging the
gripper by hand (kinesthetic); also the ``mode`` of the demos they record."""
MODALITIES: tuple[Modality, ...] = get_args(Modality)

PushTarget = Literal["ur5_gripper", "ur10_gripper", "bracket"]
"""Body a push acts on."""
PUSH_TARGETS: tuple[PushTarget, ...] = get_args(PushTarget)

LayoutPushDirection = Literal["backwards", "sideways"]
"""Push directions fixed by the layout: ``backwards`` from the peg fixture towards the bracket,
``sideways`` that turned +90° about world z (``sim.disturbance.backwards_xy``)."""
LAYOUT_PUSH_DIRECTIONS: tuple[LayoutPushDirection, ...] = get_args(LayoutPushDirection)
PushDirection = Literal[LayoutPushDirection, "random"]
"""A layout direction or ``random``: a seeded horizontal direction (the app's sessions)."""
PUSH_DIRECTIONS: tuple[PushDirection, ...] = get_args(PushDirection)

PushTrigger = Literal["time", "over_pegs"]
"""When a push starts: at its window's start (``time``), or at the first moment after it that
the bracket is aligned over the pegs and about to go onto them (``over_pegs``: the same point of
the task for demos of any speed, ``sim.disturbance.over_pegs``)."""
PUSH_TRIGGERS: tuple[PushTrigger, ...] = get_args(PushTrigger)


@dataclass(frozen=True)
class Range:
    """A closed interval ``[lo, hi]`` of a physical setting, with its unit."""

    lo: float
    """Smallest allowed value."""
    hi: float
    """Largest allowed value."""
    unit: str
    """Unit of both ends ("mm", "m")."""

    def __contains__(self, value: object) -> bool:
        """Finite and within the interval (NaN and ±inf are outside)."""
        return (
            isinstance(value, int | float)
            and math.isfinite(value)
            and self.lo <= float(value) <= self.hi
        )

    def __str__(self) -> str:
        return f"[{self.lo:g}, {self.hi:g}] {self.unit}"


TOLERANCE_MM = Range(0.2, 10.0, "mm")
"""Diametral grommet/peg clearance a scene may be built with [mm]."""
START_MARGIN_M = Range(0.0, 0.05, "m")
"""Half-width of the randomised bracket start box [m] (±1 cm default, ±3 cm "varied")."""
