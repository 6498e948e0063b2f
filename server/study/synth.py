"""A synthetic study: scripted participants with seeded answers and synthetic bracket paths.

Space-Mouse demonstrations are built from many axis-by-axis sub-movements with pauses (jerkier),
take about 44 s and make large corrections before the insertion; kinesthetic ones are one or two
smooth movements of about 14 s with small corrections (the paper's figures). Every step goes
through the real ``StudyStore`` and form-validation code, so a synthetic study exercises it all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from server.study import forms, tlx
from server.study.demo_stats import demo_stats
from server.study.design import Condition, Method, StudyConfig
from server.study.errors import StudyInputError
from server.study.store import StudyStore

# Typical workload ratings per method (workload direction), before per-participant noise.
_RATING_MEANS: dict[Method, dict[str, float]] = {
    "space_mouse": {
        "mental": 70,
        "physical": 40,
        "temporal": 50,
        "performance": 55,
        "effort": 70,
        "frustration": 65,
    },
    "kinesthetic": {
        "mental": 30,
        "physical": 40,
        "temporal": 25,
        "performance": 25,
        "effort": 35,
        "frustration": 20,
    },
}
_SEATED = np.array([0.0, 0.0, 0.10])  # bracket position when inserted [m]
_RATE_HZ = 50.0


@dataclass(frozen=True, kw_only=True)
class SynthConfig:
    """Parameters of a synthetic study."""

    participants: int = 8
    """Number of scripted participants."""
    seed: int = 0
    """Seeds every answer and trajectory."""
    trials_per_condition: int = 3
    """Recorded demonstrations per condition."""
    demo_id_base: int = 1_000_000
    """Synthetic catalogue ids count up from here (no such demos exist in the catalogue)."""

    def __post_init__(self) -> None:
        if self.participants < 1 or self.trials_per_condition < 1:
            raise StudyInputError(
                "expected participants and trials_per_condition >= 1, "
                f"got {self.participants} and {self.trials_per_condition}"
            )


def _min_jerk(p0: np.ndarray, p1: np.ndarray, n: int) -> np.ndarray:
    """n samples (n, 3) of the minimum-jerk path from p0 to p1 (end point excluded)."""
    tau = np.arange(n) / n
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    path: np.ndarray = p0 + s[:, None] * (p1 - p0)
    return path


def synthetic_path(method: Method, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic bracket path: position shape (N, 3) [m], time shape (N,) [s] at 50 Hz."""
    space = method == "space_mouse"
    start = np.array([0.0, -0.30, 0.35]) + rng.uniform(-0.01, 0.01, 3)
    above = _SEATED + np.array([0.0, 0.0, 0.045])
    waypoints = [start]
    durations: list[float] = []
    n_sub = int(rng.integers(5, 8)) if space else int(rng.integers(1, 3))
    total_approach = rng.normal(24.0, 4.0) if space else rng.normal(8.0, 1.0)
    for k in range(1, n_sub + 1):
        frac = k / n_sub
        target = start + frac * (above - start)
        if space and k < n_sub:  # axis-by-axis: move one axis at a time
            target = waypoints[-1].copy()
            axis = (k - 1) % 3
            target[axis] = start[axis] + min(1.0, frac * 1.3) * (above[axis] - start[axis])
        waypoints.append(target)
        durations.append(max(0.8, total_approach / n_sub))
        if space:  # a pause between sub-movements
            waypoints.append(target)
            durations.append(float(rng.uniform(0.5, 1.5)))
    n_corr = int(rng.integers(5, 9)) if space else int(rng.integers(1, 3))
    amp = 0.03 if space else 0.003
    for _ in range(n_corr):
        off = rng.normal(0.0, amp, 3) * np.array([1.0, 1.0, 0.3])
        waypoints.append(above + off)
        durations.append(float(rng.uniform(1.2, 2.5)) if space else float(rng.uniform(0.8, 1.5)))
    waypoints.append(above)
    durations.append(1.5 if space else 1.0)
    waypoints.append(_SEATED)
    durations.append(float(rng.uniform(3.0, 5.0)) if space else float(rng.uniform(1.5, 2.5)))
    parts = []
    for p0, p1, d in zip(waypoints[:-1], waypoints[1:], durations, strict=True):
        parts.append(_min_jerk(p0, p1, max(2, round(d * _RATE_HZ))))
    parts.append(_SEATED[None, :])
    pos = np.vstack(parts)
    return pos, np.arange(len(pos)) / _RATE_HZ


def _ratings(method: Method, bias: float, rng: np.random.Generator) -> dict[str, int]:
    out: dict[str, int] = {}
    for s in tlx.SUBSCALES:
        v = _RATING_MEANS[method][s] + bias + rng.normal(0.0, 8.0)
        out[s] = int(np.clip(5 * round(v / 5), 0, 100))
    return out


def _answer(
    pairs: list[list[tlx.Subscale]],
    importance: Mapping[tlx.Subscale, float],
    rng: np.random.Generator,
) -> list[tlx.Comparison]:
    out = []
    for left, right in pairs:
        better = left if importance[left] >= importance[right] else right
        other = right if better == left else left
        out.append(
            tlx.Comparison(left=left, right=right, winner=better if rng.random() < 0.85 else other)
        )
    return out


def create_synthetic_study(store: StudyStore, name: str, config: SynthConfig) -> int:
    """Create and fully run a synthetic study; returns its id."""
    rng = np.random.default_rng(config.seed)
    study_cfg = StudyConfig(
        conditions=(Condition(method="space_mouse"), Condition(method="kinesthetic")),
        trials_per_condition=config.trials_per_condition,
        weights_mode="once",
        seed=config.seed,
        synthetic=True,
    )
    sid = store.create_study(name, study_cfg, description="synthetic study (scripted participants)")
    next_demo = config.demo_id_base
    for i in range(config.participants):
        code = f"S{i + 1:02d}"
        store.add_participant(sid, code)
        importance = {s: float(v) for s, v in zip(tlx.SUBSCALES, rng.normal(0, 1, 6), strict=True)}
        bias = float(rng.normal(0.0, 6.0))
        while (step := store.progress(sid, code).current) is not None:
            method = study_cfg.conditions[step.condition].method
            if not store.progress(sid, code).block_started:
                store.start_next_block(sid, code)
            elif step.kind == "practice":
                store.complete_practice(sid, code)
            elif step.kind == "trial":
                pos, t = synthetic_path(method, rng)
                store.link_demo(sid, code, next_demo, stats=demo_stats(pos, t))
                next_demo += 1
            else:
                view = forms.participant_view(store, sid, code)
                comps = _answer(view["pairs"], importance, rng)
                if step.kind == "weights":
                    forms.submit_weights(store, sid, code, comps)
                else:
                    forms.submit_tlx(
                        store, sid, code, _ratings(method, bias, rng), comparisons=comps or None
                    )
    return sid
