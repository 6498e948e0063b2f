"""Study design: conditions, the study configuration, counterbalancing and each participant's plan.

Condition orders come from a Latin square. For an even number of conditions it is the balanced
(Williams) square: every condition appears once in every position and follows every other condition
exactly once. For an odd number the square is followed by its mirror image (2n rows). Participant k
(0-based, in enrolment order) gets row k mod rows, so with two conditions orders alternate AB, BA.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from server.study.tlx import PerformanceScale
from sim.vocabulary import Modality

Method = Modality
Variant = Literal["standard", "varied_start"]
WeightsMode = Literal["once", "per_condition"]
StepKind = Literal["practice", "trial", "weights", "tlx"]

METHOD_TITLES: dict[Method, str] = {"space_mouse": "Space-Mouse", "kinesthetic": "kinesthetic"}
VARIANT_TITLES: dict[Variant, str] = {
    "standard": "standard start",
    "varied_start": "varied start (±3 cm)",
}


class StudyDesignError(ValueError):
    """A study configuration is not usable."""


@dataclass(frozen=True, kw_only=True)
class Condition:
    """One experimental condition: a teaching method on a dataset variant."""

    method: Method
    """Teaching method."""
    variant: Variant = "standard"
    """Dataset variant: standard start or bracket start varied within ±3 cm."""

    @property
    def label(self) -> str:
        """Short identifier, e.g. ``space_mouse/standard``."""
        return f"{self.method}/{self.variant}"

    @property
    def title(self) -> str:
        """Human-readable name, e.g. ``Space-Mouse, standard start``."""
        return f"{METHOD_TITLES[self.method]}, {VARIANT_TITLES[self.variant]}"


@dataclass(frozen=True, kw_only=True)
class StudyConfig:
    """Everything that fixes how a study runs; stored as JSON with the study."""

    conditions: tuple[Condition, ...] = (
        Condition(method="space_mouse"),
        Condition(method="kinesthetic"),
    )
    """Conditions in canonical order (the Latin square permutes their indices)."""
    trials_per_condition: int = 3
    """Recorded demonstrations per condition (after the practice run)."""
    practice_per_method: bool = True
    """One unrecorded practice demonstration before the first block of each method."""
    weights_mode: WeightsMode = "once"
    """``once``: the 15 comparisons are collected once per participant, before the first ratings;
    ``per_condition``: the comparisons are repeated with every condition's ratings."""
    performance_scale: PerformanceScale = "good_to_poor"
    """Performance endpoints: ``good_to_poor`` (standard: 0 = Good) or ``poor_to_good``."""
    seed: int = 0
    """Seeds the order of the pairwise comparisons shown to participants."""
    synthetic: bool = False
    """True for studies made by ``bimanual study synth`` (scripted participants)."""

    def __post_init__(self) -> None:
        if not self.conditions:
            raise StudyDesignError("a study needs at least one condition, got none")
        labels = [c.label for c in self.conditions]
        dupes = sorted({x for x in labels if labels.count(x) > 1})
        if dupes:
            raise StudyDesignError(f"conditions must be distinct, got duplicates: {dupes}")
        if not 1 <= self.trials_per_condition <= 100:
            raise StudyDesignError(
                f"trials_per_condition must be 1–100, got {self.trials_per_condition}"
            )

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON form (inverse of ``from_json``)."""
        return {
            "conditions": [{"method": c.method, "variant": c.variant} for c in self.conditions],
            "trials_per_condition": self.trials_per_condition,
            "practice_per_method": self.practice_per_method,
            "weights_mode": self.weights_mode,
            "performance_scale": self.performance_scale,
            "seed": self.seed,
            "synthetic": self.synthetic,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> StudyConfig:
        """Rebuild a configuration stored with ``to_json``."""
        d = dict(data)
        d["conditions"] = tuple(Condition(**c) for c in d["conditions"])
        return cls(**d)


def latin_square(n: int) -> list[list[int]]:
    """Counterbalancing rows for ``n`` conditions (see module docstring).

    Returns ``n`` rows for even n (balanced Williams square), ``2n`` rows for odd n > 1.
    """
    if n < 1:
        raise StudyDesignError(f"need at least one condition, got {n}")
    first: list[int] = [0]
    lo, hi = 1, n - 1
    take_lo = True
    while len(first) < n:
        first.append(lo if take_lo else hi)
        if take_lo:
            lo += 1
        else:
            hi -= 1
        take_lo = not take_lo
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def condition_order(n_conditions: int, participant_index: int) -> list[int]:
    """Condition indices in the order participant ``participant_index`` (0-based) performs them."""
    rows = latin_square(n_conditions)
    return rows[participant_index % len(rows)]


@dataclass(frozen=True, kw_only=True)
class Step:
    """One step of a participant's plan."""

    block: int
    """0-based position of the block (condition) in the participant's order."""
    condition: int
    """Index into ``StudyConfig.conditions``."""
    kind: StepKind
    """What happens in this step."""
    trial: int = 0
    """1-based trial number for ``trial`` steps, else 0."""


def plan(config: StudyConfig, order: list[int]) -> list[Step]:
    """The full ordered list of steps for a participant with the given condition order."""
    steps: list[Step] = []
    practised: set[str] = set()
    weights_done = False
    for block, ci in enumerate(order):
        cond = config.conditions[ci]
        if config.practice_per_method and cond.method not in practised:
            steps.append(Step(block=block, condition=ci, kind="practice"))
            practised.add(cond.method)
        for t in range(1, config.trials_per_condition + 1):
            steps.append(Step(block=block, condition=ci, kind="trial", trial=t))
        if config.weights_mode == "once" and not weights_done:
            steps.append(Step(block=block, condition=ci, kind="weights"))
            weights_done = True
        steps.append(Step(block=block, condition=ci, kind="tlx"))
    return steps


def describe_step(cfg: StudyConfig, step: Step | None) -> str:
    """One-line description of a step for messages and the experimenter view."""
    if step is None:
        return "finished"
    cond = cfg.conditions[step.condition].title
    text = {
        "practice": f"practice run ({cond})",
        "trial": f"trial {step.trial} of {cfg.trials_per_condition} ({cond})",
        "weights": "pairwise comparisons (TLX weights)",
        "tlx": f"TLX ratings ({cond})",
    }[step.kind]
    return text if step.kind == "weights" else f"{text}, block {step.block + 1}"
