"""A policy run inside the sim thread: observation → ``policy.act`` → arm references."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from server.frames import InvalidCommandError


class PolicyLike(Protocol):
    """What the session needs of ``learning.policy.Policy``."""

    observed: tuple[str, ...]

    def reset(self, *, seed: int) -> None: ...
    def act(self, y: np.ndarray, dt: float) -> Any: ...


@dataclass
class PolicyRun:
    """One active run; the sim thread calls ``tick`` at the policy rate under the world lock."""

    run_id: int
    model_id: int
    policy: PolicyLike
    observed: tuple[str, ...]
    phase_mean: float | None = None
    phase_var: float | None = None

    def tick(self, world: Any, dt: float) -> None:
        """Query the policy once [dt s] and set its references; raises on any bad output."""
        from learning.features import observation_vector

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


def _finite_or_none(x: object) -> float | None:
    v = float(x)  # type: ignore[arg-type]
    return v if np.isfinite(v) else None


def observed_names(policy: PolicyLike) -> Sequence[str]:
    """The dimension names the policy observes, in input order."""
    return tuple(policy.observed)
