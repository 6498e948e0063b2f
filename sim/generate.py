"""Demonstrations: ``GenerateConfig``, ``record_scripted_demo``, ``record_operator_demo``
(synthetic people, ``sim.operator``), ``generate_demos``.

Generation follows the paper's "Data Collection": each demo is a waypoint pick-up (not recorded)
followed by the planner's randomised Bézier approach + insertion + release, driven through both
admittance controllers and IK, and recorded at a fixed sim-time rate. Every demo index has its own
seed (``SeedSequence([seed, index, attempt])``), so the output does not depend on ``workers``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Literal

import numpy as np

from sim.backends import BackendConfig, map_unordered
from sim.errors import SimError
from sim.operator_params import Assignment
from sim.vocabulary import Modality, SceneKind

if TYPE_CHECKING:
    from sim.dataset import Demo
    from sim.world import World

OperatorKind = Literal["scripted", "human"]


class GenerateConfigError(SimError, ValueError):
    """A `GenerateConfig` field is out of range."""


@dataclass(frozen=True, kw_only=True)
class GenerateConfig:
    """What ``bimanual demos generate`` produces."""

    scene: SceneKind = "bimanual"
    """Scene to record in."""
    tolerance_mm: float = 1.0
    """Diametral clearance [mm]; the paper trains on the 1 mm bracket."""
    n: int = 30
    """Number of demos (paper: 30)."""
    seed: int = 0
    """Master seed; demo i, attempt a uses ``SeedSequence([seed, i, a])``."""
    duration_s: float = 9.0
    """Scripted approach + insertion + release duration [s] (sim time)."""
    duration_jitter: float = 0.0
    """Per-demo duration drawn uniformly in ``duration_s · (1 ± jitter)`` [-] (0: the paper's
    curvature-only randomisation)."""
    approach_end: float = 0.85
    """Fraction of the approach + descent time at which the Bézier approach ends."""
    descent_start: float = 0.7
    """Fraction at which the descent starts (< ``approach_end``: the two overlap; 0.7 / 0.7 is
    the sequential profile of earlier datasets)."""
    start_margin_m: float = 0.01
    """Bracket start randomised within ± this margin [m] (paper: ±1 cm; ±3 cm for the
    "extended" datasets of Table I)."""
    rate_hz: float = 100.0
    """Recording rate [Hz] (sim time)."""
    max_attempts: int = 3
    """Attempts per demo before keeping a failed one (marked ``success=False``)."""
    operator: OperatorKind = "scripted"
    """``scripted`` (planner Bézier) or ``human`` (synthetic people through the page's inputs,
    ``sim.operator``; the duration/approach fields then do not apply)."""
    operators: int = 8
    """Number of synthetic people (``human``; paper: eight)."""
    modality: Modality = "space_mouse"
    """Their input device (``human``)."""
    assign: Assignment = "round_robin"
    """How demos are shared among the people (``human``)."""

    def __post_init__(self) -> None:
        from sim.planner import InsertionTiming, PlannerError
        from sim.scene import SceneConfig

        if self.n < 1 or self.max_attempts < 1 or self.operators < 1:
            raise GenerateConfigError(
                "expected n, max_attempts and operators >= 1, "
                f"got {self.n}, {self.max_attempts} and {self.operators}"
            )
        if not 0.0 <= self.duration_jitter < 0.5:
            raise GenerateConfigError(
                f"expected duration_jitter in [0, 0.5), got {self.duration_jitter}"
            )
        shortest_s = self.duration_s * (1.0 - self.duration_jitter)
        try:  # the shortest demo's timing
            InsertionTiming.for_duration(
                shortest_s, approach_end=self.approach_end, descent_start=self.descent_start
            )
        except PlannerError as exc:
            what = f"duration_s × (1 - duration_jitter) = {shortest_s:g} s: "
            raise GenerateConfigError((what if self.duration_jitter else "") + str(exc)) from None
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise GenerateConfigError(f"expected rate_hz > 0 [Hz], got {self.rate_hz}")
        scene = SceneConfig(
            scene=self.scene, tolerance_mm=self.tolerance_mm, start_margin_m=self.start_margin_m
        )
        scene.validate()  # SceneConfigError names scene, tolerance_mm or start_margin_m


def _world(scene: SceneKind, tolerance_mm: float, start_margin_m: float = 0.01) -> World:
    """A freshly built world (≈0.1 s) per demo, so demos cannot depend on generation order
    (``World.reset`` warm-starts the pre-grasp IK from a fixed pose and is history-free as far
    as ``tests/learning/test_eval_parity.py`` checks; a fresh world needs no such argument)."""
    from sim.scene import SceneConfig
    from sim.world import World

    return World(SceneConfig(scene=scene, tolerance_mm=tolerance_mm, start_margin_m=start_margin_m))


def record_scripted_demo(config: GenerateConfig, index: int, attempt: int = 0) -> Demo | None:
    """Pick up, then record one scripted insertion; ``attrs["success"]`` tells the outcome.

    Returns None when the world reset itself (divergence) during the demo.
    """
    from sim.planner import InsertionTiming, reset_world, scripted_insertion
    from sim.recorder import Recorder

    world = _world(config.scene, config.tolerance_mm, config.start_margin_m)
    seq = np.random.SeedSequence([config.seed, index, attempt])
    reset_seed = int(seq.generate_state(1)[0] & 0x7FFFFFFF)
    reset_world(world, reset_seed)
    world.set_mode("scripted")
    world.phase_gt = 0.0
    recorder = Recorder(world, rate_hz=config.rate_hz)
    try:
        recorder.start(
            operator="scripted",
            scene=config.scene,
            tolerance_mm=float(config.tolerance_mm),
            start_margin_m=float(world.config.start_margin_m),
            seed=reset_seed,
            demo_index=index,
            attempt=attempt,
        )
        rng = np.random.default_rng(seq)
        stretch = 1.0 + config.duration_jitter * rng.uniform(-1.0, 1.0)
        timing = InsertionTiming.for_duration(
            config.duration_s * stretch,
            approach_end=config.approach_end,
            descent_start=config.descent_start,
        )

        def tick(_w: World) -> None:
            recorder.tick()

        ok = scripted_insertion(world, rng, timing=timing, on_tick=tick)
        if not recorder.recording:  # the world reset itself (divergence) mid-demo
            return None
        demo = recorder.stop()
    finally:
        recorder.close()
    demo.attrs["success"] = bool(ok and demo.attrs["success"])
    return demo


def record_operator_demo(config: GenerateConfig, index: int, attempt: int = 0) -> Demo | None:
    """Pick up (planner, not recorded), then one operator demo recorded as the app records it.

    Operator ``operator_of(index)`` of ``config.operators``; ``attrs`` are the app's (operator
    ``"op<o>"``, scene, tolerance, start margin, seed; ``success`` = seated and released). Returns
    None when the world reset itself (divergence) during the demo.
    """
    from sim.operator import HumanOperator
    from sim.operator_params import PROFILES, draw_demo, draw_operator, operator_of
    from sim.planner import reset_world
    from sim.recorder import Recorder

    o = operator_of(index, n=config.n, operators=config.operators, assign=config.assign)
    op = draw_operator(config.seed, o)
    world = _world(config.scene, config.tolerance_mm, config.start_margin_m)
    seq = np.random.SeedSequence([config.seed, index, attempt])
    reset_seed = int(seq.generate_state(1)[0] & 0x7FFFFFFF)
    reset_world(world, reset_seed)
    rng = np.random.default_rng(seq)
    draw = draw_demo(op, rng)
    world.set_mode(config.modality)
    recorder = Recorder(world, rate_hz=config.rate_hz)
    try:
        recorder.start(
            operator=op.name,
            scene=config.scene,
            tolerance_mm=float(world.config.resolved_tolerance_mm()),
            start_margin_m=float(world.config.start_margin_m),
            seed=reset_seed,
        )
        person = HumanOperator(world, recorder, op=op, draw=draw, modality=config.modality,
                               profile=PROFILES[config.modality], rng=rng)  # fmt: skip
        person.run()
        if not recorder.recording:  # the world reset itself (divergence) mid-demo
            return None
        return recorder.stop()
    finally:
        recorder.close()


def _generate_one(config: GenerateConfig, index: int) -> tuple[int, Demo | None, int]:
    """Demo ``index`` after up to ``max_attempts`` tries: (index, demo or None, attempts used).

    Keeps the first successful attempt, else the last failed one that finished.
    """
    kept: Demo | None = None
    record = record_operator_demo if config.operator == "human" else record_scripted_demo
    for attempt in range(config.max_attempts):
        demo = record(config, index, attempt)
        kept = demo if demo is not None else kept
        if demo is not None and demo.attrs["success"]:
            break
    return index, kept, attempt + 1


def generate_demos(
    config: GenerateConfig,
    *,
    workers: int = 1,
    backend: BackendConfig | None = None,
    on_done: Callable[[Demo | None], None] | None = None,
) -> tuple[list[Demo], int]:
    """The demos in index order (one per index unless every attempt diverged) and the total
    number of attempts; ``on_done`` is called once per index (with None for a lost index).

    Each index is one job of ``backend`` (default: ``workers`` local processes)."""
    backend = backend if backend is not None else BackendConfig(workers=workers)
    results: dict[int, tuple[Demo | None, int]] = {}
    job = partial(_generate_one, config)
    for _, (index, demo, attempts) in map_unordered(job, range(config.n), config=backend):
        results[index] = (demo, attempts)
        if on_done is not None:
            on_done(demo)
    demos = [d for i in range(config.n) if (d := results[i][0]) is not None]
    return demos, sum(results[i][1] for i in range(config.n))
