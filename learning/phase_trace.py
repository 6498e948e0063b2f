"""The phase an EnBIP model infers along a recorded demo, offline (the replay scrubber shows it).

The model's own policy filter (``TrainedModel.make_policy``, so the same ensemble, noise and
tracking hold as a run) is stepped over the demo's recorded observations of the grasped span
(``learning.registry.grasp_span``, the part the model was trained on), with the demo's sample
intervals. Before the span the task has not begun (φ = 0, σ = 0); after it the last estimate is
held. Pure numpy: no MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from learning.errors import ConfigError, ShapeError
from learning.features import DemoLike, parse_dim_name
from learning.policy import EnBIPPolicy

if TYPE_CHECKING:
    from learning.registry import TrainedModel


class PhaseTraceError(ConfigError):
    """A phase trace cannot be computed (a model without a phase filter, or a bad demo)."""


@dataclass(frozen=True)
class PhaseTrace:
    """Phase estimates at every sample of a demo."""

    t: np.ndarray
    """Sample times from the demo's first sample [s], shape (N,)."""
    phase_mean: np.ndarray
    """Ensemble mean phase, shape (N,)."""
    phase_std: np.ndarray
    """Ensemble standard deviation of the phase, shape (N,)."""

    def to_json(self) -> dict[str, object]:
        """Plain JSON lists (4 decimals)."""
        return {
            "t": np.round(self.t, 4).tolist(),
            "phase_mean": np.round(self.phase_mean, 4).tolist(),
            "phase_std": np.round(self.phase_std, 4).tolist(),
        }


def phase_policy(trained: TrainedModel, *, seed: int = 0) -> EnBIPPolicy:
    """The model's EnBIP policy; PhaseTraceError for a model without a phase filter."""
    if trained.kind != "enbip":
        raise PhaseTraceError(
            f"phase: expected an enbip model (the only kind that infers a phase from what it "
            f"sees), got a {trained.kind} model"
        )
    policy = trained.make_policy(seed=seed)
    assert isinstance(policy, EnBIPPolicy)
    return policy


def demo_inputs(demo: DemoLike, names: tuple[str, ...]) -> np.ndarray:
    """The named columns (``"key[i]"``) of a demo's observations, shape (N, len(names))."""
    cols = []
    for name in names:
        key, i = parse_dim_name(name)
        if key not in demo.obs:
            raise PhaseTraceError(f"demo: expected observation key {key!r}, got {sorted(demo.obs)}")
        a = np.asarray(demo.obs[key], dtype=float)
        a = a[:, None] if a.ndim == 1 else a
        if i >= a.shape[1]:
            raise PhaseTraceError(f"demo obs {key!r}: expected column {i}, got {a.shape[1]}")
        cols.append(a[:, i])
    return np.stack(cols, axis=1)


def demo_phase_trace(trained: TrainedModel, demo: DemoLike, *, seed: int = 0) -> PhaseTrace:
    """Run the model's phase filter over ``demo`` (see the module doc)."""
    from learning.registry import grasp_span

    policy = phase_policy(trained, seed=seed)
    t = np.asarray(demo.obs.get("time", []), dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise PhaseTraceError(f"demo: expected an increasing 'time' column, got {t.size} samples")
    try:
        span = grasp_span(demo, "grasped")
    except ShapeError as exc:
        raise PhaseTraceError(str(exc)) from None
    a, b, _ = span.indices(t.size)
    Y = demo_inputs(demo, policy.inputs)
    mean, std = np.zeros(t.size), np.zeros(t.size)
    for k in range(a, b):
        dt = float(t[k] - t[k - 1]) if k > a else policy.model.dt
        out = policy.act(Y[k], dt)
        mean[k], std[k] = out.phase_mean, np.sqrt(max(out.phase_var, 0.0))
    mean[b:], std[b:] = mean[b - 1], std[b - 1]
    return PhaseTrace(t=t - t[0], phase_mean=mean, phase_std=std)
