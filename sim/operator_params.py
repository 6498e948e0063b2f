"""Parameters of the synthetic human operators (``sim.operator``): per modality, per operator
(drawn once from the master seed) and per demo (jitter around the operator's values).

Ranges and their sources are in docs/operator_model.md. Times are sim seconds, lengths metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from sim.errors import SimError
from sim.teleop import PAGE_SPEED_DEFAULT, PAGE_SPEED_RANGE
from sim.vocabulary import Modality

Assignment = Literal["round_robin", "blocks"]
APP_RECORD_HZ = 50.0
"""Rate at which the app records demos [Hz] (``server.settings.SessionConfig.record_hz``)."""
OPERATOR_SEED_KEY = 0x0E7A
"""``SeedSequence(seed, spawn_key=(OPERATOR_SEED_KEY, o))`` draws operator ``o``'s parameters."""


class OperatorParamsError(SimError, ValueError):
    """Operator parameters or their assignment are out of range."""


@dataclass(frozen=True, kw_only=True)
class ModalityProfile:
    """How an input device shapes the same person's movements."""

    send_hz: float
    """Rate of the operator's commands [Hz] (page twist rate; pointer events while dragging)."""
    move_time_factor: float
    """Primary-movement duration relative to the scripted approach at the same pace [-]."""
    correction_gain: float
    """Fraction of the seen error a corrective sub-movement aims to remove [-]."""
    correction_time_s: tuple[float, float]
    """Fitts' law a [s] and b [s/bit] of a corrective sub-movement, T = a + b log2(1 + D/W)."""
    tremor: float
    """Tremor RMS: space-mouse deflection [-] or kinesthetic hand displacement [m]."""
    sequential_axes: bool
    """Move horizontally, then vertically (pads and slider are separate controls)."""


PROFILES: dict[Modality, ModalityProfile] = {
    "space_mouse": ModalityProfile(
        send_hz=20.0,  # sim.teleop.PAGE_SEND_HZ
        move_time_factor=1.6,
        correction_gain=0.5,
        correction_time_s=(0.8, 0.4),
        tremor=0.02,
        sequential_axes=True,
    ),
    "kinesthetic": ModalityProfile(
        send_hz=60.0,
        move_time_factor=0.5,
        correction_gain=0.9,
        correction_time_s=(0.25, 0.12),
        tremor=0.0003,
        sequential_axes=False,
    ),
}
"""Space-mouse rate control is slower and needs more, smaller corrections than moving the
bracket by hand (paper, "Kinesthetic vs. Space-Mouse Data")."""


@dataclass(frozen=True, kw_only=True)
class OperatorParams:
    """One person's habits (operator level)."""

    name: str
    """Operator id stored in the demo's ``operator`` attr, e.g. ``"op3"``."""
    pace: float
    """Speed relative to the scripted pace [-], in [0.6, 1.6]."""
    pause_s: float
    """Mean stop-and-align pause above the pegs [s], in [0.3, 4]."""
    delay_s: float
    """Visual reaction delay: feedback uses the bracket pose this long ago [s], in [0.15, 0.3]."""
    overshoot: float
    """Relative amplitude overshoot of a sub-movement [-], in [0, 0.25]."""
    endpoint_sd: float
    """Sub-movement endpoint noise, fraction of its distance [-], in [0.03, 0.08]."""
    tremor_hz: float
    """Centre of the physiological tremor band [Hz], in [8, 12]."""
    tremor_scale: float
    """Tremor amplitude relative to the modality's [-], in [0.5, 1.5]."""
    hover_m: float
    """Clearance of the plate above the peg tips while aligning [m], in [0.01, 0.03]."""
    retry_p: float
    """Probability of a misaligned first contact followed by lift-and-retry [-], in [0.1, 0.2]."""
    speed: float
    """Space-mouse speed slider [-] (page range 0.1–1; faster people set it higher)."""

    def __post_init__(self) -> None:
        checks = {
            "pace": (0.6, 1.6), "pause_s": (0.3, 4.0), "delay_s": (0.15, 0.3),
            "overshoot": (0.0, 0.25), "endpoint_sd": (0.03, 0.08), "tremor_hz": (8.0, 12.0),
            "tremor_scale": (0.5, 1.5), "hover_m": (0.01, 0.03), "retry_p": (0.1, 0.2),
            "speed": PAGE_SPEED_RANGE,
        }  # fmt: skip
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise OperatorParamsError(f"expected {name} in [{lo}, {hi}], got {value}")


def draw_operator(seed: int, o: int) -> OperatorParams:
    """Operator ``o``'s habits, drawn from the master ``seed`` alone (not from any demo)."""
    if o < 0:
        raise OperatorParamsError(f"expected operator index >= 0, got {o}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(OPERATOR_SEED_KEY, o)))
    pace = float(np.exp(rng.uniform(np.log(0.6), np.log(1.6))))
    lo, hi = PAGE_SPEED_RANGE
    return OperatorParams(
        name=f"op{o}",
        pace=pace,
        pause_s=float(np.exp(rng.uniform(np.log(0.3), np.log(4.0)))),
        delay_s=float(rng.uniform(0.15, 0.3)),
        overshoot=float(rng.uniform(0.0, 0.25)),
        endpoint_sd=float(rng.uniform(0.03, 0.08)),
        tremor_hz=float(rng.uniform(8.0, 12.0)),
        tremor_scale=float(rng.uniform(0.5, 1.5)),
        hover_m=float(rng.uniform(0.01, 0.03)),
        retry_p=float(rng.uniform(0.1, 0.2)),
        speed=float(np.clip(PAGE_SPEED_DEFAULT * pace * rng.uniform(0.85, 1.15), lo, hi)),
    )


def operator_of(index: int, *, n: int, operators: int, assign: Assignment) -> int:
    """Which operator records demo ``index`` of ``n``: round-robin or in equal blocks."""
    if operators < 1 or not 0 <= index < n:
        raise OperatorParamsError(
            f"expected operators >= 1 and 0 <= index < n, got {operators} and {index} of {n}"
        )
    return index % operators if assign == "round_robin" else index * operators // n


@dataclass(frozen=True, kw_only=True)
class DemoDraw:
    """What varies between one person's demos."""

    pace: float
    """This demo's pace (operator pace × ≈ ±8 % lognormal) [-]."""
    pause_s: float
    """This demo's pause above the pegs [s], clipped to [0.3, 4]."""
    retry: bool
    """Whether the first descent is misaligned (then lift and retry)."""
    retry_offset_xy: np.ndarray
    """(2,) misjudged alignment of that first descent [m], 10–14 mm: the plate lands on a peg."""


def draw_demo(op: OperatorParams, rng: np.random.Generator) -> DemoDraw:
    """Per-demo jitter of ``op`` from the demo's generator."""
    angle = rng.uniform(0.0, 2 * np.pi)
    return DemoDraw(
        pace=float(np.clip(op.pace * np.exp(rng.normal(0.0, 0.08)), 0.5, 1.8)),
        pause_s=float(np.clip(op.pause_s * np.exp(rng.normal(0.0, 0.3)), 0.3, 4.0)),
        retry=bool(rng.uniform() < op.retry_p),
        retry_offset_xy=rng.uniform(0.010, 0.014) * np.array([np.cos(angle), np.sin(angle)]),
    )
