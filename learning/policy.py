"""The one policy interface of all models (EnBIP, ProMP, ProMP + DTW, behaviour cloning).

A policy maps the observed dimensions (shape (len(observed),)) at each control tick to the next
reference values (the ``ref_pose`` columns), and reports its phase estimate when it has one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from learning.basis import BasisEvaluator
from learning.enbip import EnBIP, EnBIPFilter, PhaseEstimate
from learning.errors import ConfigError, ShapeError
from learning.features import key_names
from learning.pacer import ReferencePacer
from learning.tracking import TrackingModel, position_columns


@dataclass(frozen=True)
class PolicyOutput:
    """What a policy returns each tick."""

    control: np.ndarray
    """Next reference values, shape (n_controls,) (``ref_pose`` columns)."""
    phase_mean: float
    """Phase estimate in [0, 1]; nan for models without a phase."""
    phase_var: float
    """Phase variance; nan for models without a phase."""
    reference_phase: float = math.nan
    """The phase the control was read at (EnBIP: the paced reference, :mod:`learning.pacer`,
    or the estimate); nan for models without one."""


@runtime_checkable
class Policy(Protocol):
    """Closed-loop policy: ``reset`` before a run, then ``act`` once per observation."""

    name: str
    observed: tuple[str, ...]
    controls: tuple[str, ...]  # extension: the dimension names of PolicyOutput.control
    inputs: tuple[str, ...]
    """What ``act`` receives, in order: ``observed`` first, then any monitored dimensions (the
    tool and reference positions a disturbance-aware EnBIP compares, :mod:`learning.tracking`)."""

    def reset(self, *, seed: int) -> None: ...

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        """y: the ``inputs`` values, shape (len(inputs),); dt [s] since the last call."""
        ...


def check_step(name: str, y: np.ndarray, n: int, dt: float) -> np.ndarray:
    """Validate one policy input; returns y as a float array of shape (n,)."""
    y = np.asarray(y, dtype=float)
    if y.shape != (n,):
        raise ShapeError(f"{name}: expected an observation of shape ({n},), got {y.shape}")
    if not np.isfinite(y).all():
        raise ShapeError(f"{name}: expected finite observations, got {y}")
    if not dt > 0:
        raise ConfigError(f"{name}: expected a positive step dt [s], got {dt!r}")
    return y


class EnBIPPolicy:
    """EnBIP as a policy: EnKF phase/weight inference, control = posterior mean at φ + Δφ.

    ``lookahead`` [s] is converted to Δφ with the *prior* mean phase velocity (1 / mean demo
    duration), not the filtered one: the reference then always leads the robot by the same
    amount, so the closed loop cannot settle into "phase stalled because the robot waits for the
    phase" at stationary parts of the demonstrations (observed with Δφ = 0).
    """

    name = "enbip"

    def __init__(
        self,
        model: EnBIP,
        *,
        observed: Sequence[str],
        controls: Sequence[str],
        ensemble_size: int | None = None,
        lookahead: float = 0.0,
        noise_scale: float = 1.0,
        velocity_range: tuple[float, float] | None = None,
        phase_noise_scale: float = 1.0,
        velocity_reversion_s: float | None = None,
        learned_rate: bool = False,
        tracking: TrackingModel | None = None,
        reference_lead_s: float | None = None,
        seed: int = 0,
    ) -> None:
        if lookahead < 0:
            raise ConfigError(f"lookahead: expected >= 0 s, got {lookahead}")
        self.model = model
        self.observed = tuple(observed)
        self.controls = tuple(controls)
        self._ctrl = model.index(self.controls)
        model.index(self.observed)
        self.ensemble_size = ensemble_size
        self.lookahead = float(lookahead)
        self._dphi = self.lookahead / float(np.mean(model.durations))
        self.noise_scale = float(noise_scale)
        # velocity_range (lo, hi) bounds every member's φ̇ to [lo v̄, hi v̄], v̄ = mean prior φ̇.
        v_bar = float(np.mean(1.0 / np.asarray(model.durations)))
        self._vb = None
        if velocity_range is not None:
            self._vb = (velocity_range[0] * v_bar, velocity_range[1] * v_bar)
        if not phase_noise_scale > 0:
            raise ConfigError(f"phase_noise_scale: expected > 0, got {phase_noise_scale}")
        self._q = model.phase_noise * phase_noise_scale
        self.velocity_reversion_s = velocity_reversion_s
        self.learned_rate = learned_rate
        self.tracking = tracking
        # The reference phase: the estimate itself (None) or paced apart from it (learning.pacer).
        self.pacer = None
        if reference_lead_s is not None:
            self.pacer = ReferencePacer(rate=v_bar, lead_s=reference_lead_s)
        self.last_reference_phase = math.nan
        """The phase the last control was read at (before the lookahead); nan before a step."""
        self.inputs = self.observed
        if tracking is not None:  # monitored: tool and reference positions of every arm
            cols = position_columns(tracking.n_arms)
            n = 7 * tracking.n_arms
            tcp, ref = key_names("tcp_pose", n), key_names("ref_pose", n)
            self.inputs += tuple(tcp[c] for c in cols) + tuple(ref[c] for c in cols)
        self.last_hold = 1.0
        """The phase-stopping factor of the last step (1: not held)."""
        self.last_estimate: PhaseEstimate | None = None
        # Φ(φ) each step without building an evaluator per step (``BasisSpec.evaluate`` does)
        self._basis = BasisEvaluator(model.spec, 1)
        self._phi1, self._Phi = np.empty(1), np.empty((1, model.spec.n_basis))
        self.reset(seed=seed)

    def reset(self, *, seed: int) -> None:
        """Start a fresh filter (ensemble from the demonstrations) seeded by ``seed``."""
        self._filter: EnBIPFilter = self.model.filter(
            observed=self.observed, ensemble_size=self.ensemble_size, seed=seed,
            noise_scale=self.noise_scale, velocity_bounds=self._vb, phase_noise=self._q,
            velocity_reversion_s=self.velocity_reversion_s, learned_rate=self.learned_rate,
        )  # fmt: skip
        self.last_estimate = None
        self.last_reference_phase = math.nan
        if self.pacer is not None:
            self.pacer.reset()

    def ensemble(self) -> np.ndarray:
        """Copy of the filter's ensemble in model dimension order, shape (E, 2 + D·B)."""
        return self._filter.enkf.ensemble()

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        """Filter y (shape (len(observed),)) over dt [s]; control shape (len(controls),)."""
        y = check_step(self.name, y, len(self.inputs), dt)
        m = len(self.observed)
        hold = 1.0
        if self.tracking is not None:
            k = 3 * self.tracking.n_arms
            dev = (y[m : m + k] - y[m + k : m + 2 * k]).reshape(-1, 3)
            phase = 0.0 if self.last_estimate is None else self.last_estimate.phase_mean
            hold = self.tracking.hold(phase, dev)
        self.last_hold = hold
        est = self._filter.step(y[:m], dt, hold=hold)
        self.last_estimate = est
        phi = est.phase_mean
        if self.pacer is not None:
            phi = self.pacer.step(phi, dt, hold=hold)
        self.last_reference_phase = phi
        phi += self._dphi
        self._phi1[0] = min(max(phi, 0.0), 1.0)
        Phi = self._basis(self._phi1, self._Phi)[0]
        control = est.weights[self._ctrl] @ Phi + self.model.offset[self._ctrl]
        return PolicyOutput(
            control=control, phase_mean=est.phase_mean, phase_var=est.phase_var,
            reference_phase=self.last_reference_phase,
        )  # fmt: skip
