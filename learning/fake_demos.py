"""Demo-like objects built from the synthetic task (tests, benchmarks, CLI dry runs; no sim).

They duck-type ``sim.dataset.Demo`` far enough for :mod:`learning.registry`: ``obs`` holds
``joint_pos``, ``ft``, ``bracket_pose``, ``ref_pose`` and ``time`` columns derived from one smooth
synthetic trajectory per demonstration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learning.synthetic import SyntheticTask


@dataclass
class FakeDemo:
    """Minimal stand-in for ``sim.dataset.Demo`` (obs and attrs only)."""

    obs: dict[str, np.ndarray]
    attrs: dict[str, object] = field(default_factory=dict)


def fake_demos(
    n: int, *, n_arms: int = 2, dt: float = 0.01, seed: int = 0
) -> tuple[list[FakeDemo], list[np.ndarray]]:
    """n fake demos with ``n_arms`` arms and their true phases (each shape (T_i,))."""
    joints, ft, ref = 6 * n_arms, 6 * n_arms, 7 * n_arms
    task = SyntheticTask(n_dims=joints + ft + ref + 7, dt=dt, seed=seed, noise_std=0.002)
    Ys, phases = task.sample(n, np.random.default_rng(seed + 1))
    demos = []
    for Y in Ys:
        T = Y.shape[0]
        j, f, r = joints, joints + ft, joints + ft + ref
        obs = {
            "joint_pos": Y[:, :j],
            "ft": 5.0 * Y[:, j:f],
            "ref_pose": Y[:, f:r],
            "bracket_pose": Y[:, r:],
            "time": (np.arange(T) * dt)[:, None],
        }
        demos.append(FakeDemo(obs=obs, attrs={"success": True}))
    return demos, phases
