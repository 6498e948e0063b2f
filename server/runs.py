"""A policy run inside the sim thread: observation → ``policy.act`` → arm references.

A run ends by itself like ``learning.rollout.run_policy``: once the phase estimate reaches
``RunSettings.release_phase`` the grasp is released (the policy is no longer queried) and after
``settle_s`` the outcome is read; the world reporting success ends it at once, and
``timeout_s`` of policy time gives up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from server.frames import InvalidCommandError


class PolicyLike(Protocol):
    """What the session needs of ``learning.policy.Policy``."""

    observed: tuple[str, ...]

    def reset(self, *, seed: int) -> None: ...
    def act(self, y: np.ndarray, dt: float) -> Any: ...


AutoOutcome = Literal["success", "released_not_seated", "timeout"]


class RunSettingsError(ValueError):
    """A run setting is out of range."""


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """When a policy run ends by itself."""

    timeout_s: float = 25.0
    """Give up after this much policy time [s] (sim time)."""
    release_phase: float = 0.98
    """Release the grasp once the phase estimate reaches this [-]."""
    settle_s: float = 0.8
    """Sim time after the release before the outcome is read [s]."""

    def __post_init__(self) -> None:
        for name in ("timeout_s", "settle_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise RunSettingsError(f"{name} must be a positive time [s], got {value}")
        if not (math.isfinite(self.release_phase) and 0.0 < self.release_phase <= 1.0):
            raise RunSettingsError(f"release_phase must be in (0, 1], got {self.release_phase}")


@dataclass(frozen=True)
class RunEnd:
    """How a run ended; stored in the catalogue's run record."""

    outcome: str
    success: bool
    duration_s: float
    final_phase: float | None


@dataclass
class PolicyRun:
    """One active run; the sim thread calls ``tick`` at the policy rate under the world lock."""

    run_id: int
    model_id: int
    policy: PolicyLike
    observed: tuple[str, ...]
    t_start: float = 0.0
    """World time when the run began [s]."""
    settings: RunSettings = field(default_factory=RunSettings)
    phase_mean: float | None = None
    phase_var: float | None = None
    release_t: float | None = None
    """Policy time of the automatic release [s], None before it."""

    def tick(self, world: Any, dt: float) -> None:
        """Query the policy once [dt s] and set its references; raises on any bad output.

        After the automatic release the references are held (the policy is not queried)."""
        from learning.features import observation_vector

        if self.release_t is not None:
            return

        y = np.asarray(observation_vector(world.observe(), self.observed), dtype=float)
        out = self.policy.act(y, dt)
        n_arms = len(world.arms)
        control = np.asarray(out.control, dtype=float).ravel()
        if control.shape != (n_arms * 7,):
            raise InvalidCommandError(
                f"policy controls must be {n_arms * 7} reference values, got {control.shape[0]}"
            )
        if not np.all(np.isfinite(control)):
            raise InvalidCommandError("policy produced non-finite references")
        world.set_references(control.reshape(n_arms, 7))
        self.phase_mean = _finite_or_none(out.phase_mean)
        self.phase_var = _finite_or_none(out.phase_var)

    def check_end(self, world: Any) -> RunEnd | None:
        """After a tick: release at the end phase, read the outcome, or time out."""
        t = float(world.time) - self.t_start
        s = self.settings
        if world.success():
            return self.end(world, "success", success=True)
        if self.release_t is None:
            if self.phase_mean is not None and self.phase_mean >= s.release_phase:
                world.release()
                self.release_t = t
        elif t - self.release_t >= s.settle_s:
            return self.end(world, "released_not_seated")
        if t >= s.timeout_s:
            return self.end(world, "timeout")
        return None

    def end(self, world: Any, outcome: str, *, success: bool = False) -> RunEnd:
        """The record of this run ending now with ``outcome``."""
        duration = max(0.0, float(world.time) - self.t_start)
        return RunEnd(outcome, bool(success), round(duration, 4), self.phase_mean)


def _finite_or_none(x: object) -> float | None:
    v = float(x)  # type: ignore[arg-type]
    return v if np.isfinite(v) else None


def observed_names(policy: PolicyLike) -> Sequence[str]:
    """The dimension names the policy observes, in input order."""
    return tuple(policy.observed)
