"""Closed loop: a policy drives the world from the post-pick-up pose to release.

Each policy step (every k-th control tick, k = control_hz / policy_hz) reads the observation,
feeds the policy's observed dimensions, sends its next references with ``World.set_references``
and advances k ticks. The run ends on phase ≥ ``release_phase`` (then the grasp is released and
success checked after ``settle_s``), on a world reset (divergence) or at ``timeout_s``. Pushes and
obstructions are scheduled relative to the start of the policy run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from learning.errors import ConfigError
from learning.features import observation_vector
from learning.policy import Policy, PolicyOutput
from sim.vocabulary import LayoutPushDirection, PushTarget

if TYPE_CHECKING:
    from sim.observation import Observation
    from sim.world import World


RUN_TIMEOUT_PER_DEMO = 2.5
"""A run of a model of slow demos times out after this many × its longest demo at the earliest
(the app and ``bimanual eval`` alike)."""


def run_timeout(timeout_s: float, durations: np.ndarray | None) -> float:
    """``timeout_s`` [s], raised to RUN_TIMEOUT_PER_DEMO × the longest training demo [s]."""
    if durations is None or len(durations) == 0:
        return float(timeout_s)
    return max(float(timeout_s), RUN_TIMEOUT_PER_DEMO * float(np.max(durations)))


Outcome = Literal["success", "released_not_seated", "timeout", "diverged", "policy_error"]


@dataclass(frozen=True, kw_only=True)
class PushSpec:
    """A constant horizontal push, the paper's disturbance (between 4.5 and 7.5 s)."""

    target: PushTarget = "ur5_gripper"
    """Body pushed."""
    magnitude_n: float = 1.75
    """Force magnitude [N] (the evaluation draws it from N(1.75, 0.5))."""
    t_start: float = 4.5
    """Start [s] after the policy run begins."""
    t_end: float = 7.5
    """End [s] after the policy run begins."""
    direction: LayoutPushDirection = "backwards"
    """Backwards: from the pegs towards the start (against the approach); sideways: ⟂ to it."""


@dataclass(frozen=True, kw_only=True)
class ObstructionSpec:
    """An obstruction block in the bracket's way during [t_on, t_off) [s] of the run."""

    t_on: float = 0.0
    t_off: float = 4.0


@dataclass(frozen=True, kw_only=True)
class RolloutConfig:
    """How a policy run is executed."""

    policy_hz: float = 100.0
    """Policy rate [Hz]; the world's control ticks between policy steps hold the references."""
    timeout_s: float = 25.0
    """Give up after this long [s] of policy time."""
    release_phase: float = 0.98
    """Release the grasp once the policy's phase reaches this (models with a phase)."""
    settle_s: float = 0.8
    """Time after the release before success is read [s]."""
    push: PushSpec | None = None
    """Optional push disturbance."""
    obstruction: ObstructionSpec | None = None
    """Optional temporary obstruction."""


@dataclass
class RolloutResult:
    """Outcome and traces of one policy run (times relative to the run start)."""

    outcome: Outcome
    success: bool
    inserted: bool
    duration_s: float
    t: np.ndarray = field(repr=False)
    """Policy step times [s], shape (n,)."""
    phase_mean: np.ndarray = field(repr=False)
    """Phase estimates, shape (n,) (nan for phase-less models)."""
    phase_var: np.ndarray = field(repr=False)
    """Phase variances, shape (n,)."""
    bracket: np.ndarray = field(repr=False)
    """Bracket poses, shape (n, 7)."""
    release_t: float = math.nan
    """When the grasp was released [s], nan if never."""
    push_n: float = math.nan
    """Push magnitude used [N], nan without a push."""
    error: str | None = None


def push_force(world: World, spec: PushSpec) -> np.ndarray:
    """World-frame force (3,) [N] of ``spec`` for this world's layout."""
    L = world.scene.layout
    d = np.array(L.start_xy, dtype=float) - np.array(L.fixture_xy, dtype=float)
    d /= np.linalg.norm(d)
    if spec.direction == "sideways":
        d = np.array([-d[1], d[0]])
    return spec.magnitude_n * np.array([d[0], d[1], 0.0])


def run_policy(
    world: World,
    policy: Policy,
    *,
    seed: int,
    config: RolloutConfig = RolloutConfig(),  # frozen dataclass
    reset: bool = True,
    on_step: Callable[[float, Observation, PolicyOutput], None] | None = None,
) -> RolloutResult:
    """Run ``policy`` on ``world`` (reset with pick-up unless ``reset=False``); see module doc."""
    if config.policy_hz <= 0 or config.timeout_s <= 0:
        raise ConfigError(
            f"rollout: expected positive policy_hz and timeout_s, got {config.policy_hz}, "
            f"{config.timeout_s}"
        )
    if reset:
        from sim.planner import reset_world  # sim is driven, never imported, at module level

        reset_world(world, seed)
    resets: list[str] = []
    world.on_reset.append(resets.append)
    k = max(1, round(1.0 / (config.policy_hz * world.control_dt)))
    dt = k * world.control_dt
    n_arms = len(world.arms)
    policy.reset(seed=seed)
    world.set_mode("policy")
    t0 = world.time
    push_n = math.nan
    if config.push is not None:
        push_n = config.push.magnitude_n
        world.add_push(
            config.push.target, push_force(world, config.push),
            t0 + config.push.t_start, t0 + config.push.t_end,
        )  # fmt: skip
    obstructed = False
    ts, pm, pv, br = [], [], [], []
    outcome: Outcome = "timeout"
    release_t = math.nan
    error = None
    try:
        while True:
            t = world.time - t0
            if config.obstruction is not None:
                want = config.obstruction.t_on <= t < config.obstruction.t_off
                if want != obstructed:
                    world.set_obstruction(want)
                    obstructed = want
            obs = world.observe()
            try:
                out = policy.act(observation_vector(obs, policy.inputs), dt)
                world.set_references(np.asarray(out.control, dtype=float).reshape(n_arms, 7))
            except Exception as exc:  # a failing policy ends the run, it is not a crash
                outcome, error = "policy_error", f"{type(exc).__name__}: {exc}"
                break
            ts.append(t)
            pm.append(out.phase_mean)
            pv.append(out.phase_var)
            br.append(obs.bracket)
            if on_step is not None:
                on_step(t, obs, out)
            if out.phase_mean >= config.release_phase:
                world.release()
                release_t = t
                world.step(max(1, round(config.settle_s / world.control_dt)))
                outcome = "success" if world.success() else "released_not_seated"
                break
            if t >= config.timeout_s:
                outcome = "timeout"
                break
            world.step(k)
            if resets:
                outcome, error = "diverged", resets[0]
                break
    finally:
        world.on_reset.remove(resets.append)
        if obstructed:
            world.set_obstruction(False)
    inserted = outcome != "diverged" and world.inserted()
    return RolloutResult(
        outcome=outcome,
        success=outcome == "success",
        inserted=bool(inserted),
        duration_s=float(world.time - t0) if outcome != "diverged" else float(ts[-1] if ts else 0),
        t=np.asarray(ts),
        phase_mean=np.asarray(pm, dtype=float),
        phase_var=np.asarray(pv, dtype=float),
        bracket=np.asarray(br).reshape(-1, 7),
        release_t=release_t,
        push_n=push_n,
        error=error,
    )
