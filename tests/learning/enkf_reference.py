"""Seeded phase-filter runs for the before/after equivalence test of the EnKF step (issue 15).

``tests/learning/data/enkf_reference.npz`` holds what ``PhaseEnKF`` as it was before the
issue-15 speed-up (main at efe6e25) returned, written by::

    PYTHONPATH=. python -m tests.learning.enkf_reference

``tests/learning/test_enkf_equivalence.py`` repeats the runs on the current code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).parent / "data" / "enkf_reference.npz"
"""The stored outputs, keys ``<case>/phase``, ``<case>/var``, ``<case>/mean``."""

MEAN_EVERY = 25
"""Steps between two stored mean states (the phase moments are stored every step)."""

CASES = ("bimanual", "small_hold_dt_reversion")
"""Case names, each a key prefix in the fixture."""


def run(case: str) -> dict[str, np.ndarray]:
    """Filter one seeded held-out demo; per step (phase mean, variance, mean state (S,))."""
    from learning.enbip import EnBIP
    from learning.fake_demos import fake_demos
    from learning.features import demo_matrix
    from learning.synthetic import SyntheticTask

    if case == "bimanual":
        demos, _ = fake_demos(31, n_arms=2, seed=0)
        keys = ["joint_pos", "ft", "ref_pose"]
        mats = [demo_matrix(d, keys)[0] for d in demos]
        names = demo_matrix(demos[0], keys)[1]
        observed = [n for n in names if not n.startswith("ref_pose")]
        model = EnBIP.fit(mats[:30], dim_names=names, n_basis=10, dt=0.01)
        f = model.filter(observed=observed, ensemble_size=60, seed=11, update="perturbed")
        Y = mats[30][:, model.index(observed)]
        steps = [(y, None, 1.0) for y in Y]
    elif case == "small_hold_dt_reversion":
        task = SyntheticTask(n_dims=4, seed=0)
        demos, _ = task.sample(21, np.random.default_rng(1))
        model = EnBIP.fit(demos[:20], dim_names=task.dim_names(), n_basis=10, dt=task.dt)
        observed = ["y[0]", "y[1]"]
        f = model.filter(
            observed=observed,
            ensemble_size=50,
            seed=5,
            velocity_bounds=(0.05, 0.5),
            velocity_reversion_s=0.5,
            update="perturbed",
        )
        Y = demos[20][:, model.index(observed)]
        steps = [
            (y, 0.02 if k % 7 == 3 else None, 0.4 if 40 <= k < 60 else 1.0) for k, y in enumerate(Y)
        ]
    else:
        raise ValueError(f"expected a case in {CASES}, got {case!r}")
    out: dict[str, list] = {"phase": [], "var": [], "mean": []}
    for y, dt, hold in steps:
        est = f.step(y, dt, hold=hold)
        out["phase"].append(est.phase_mean)
        out["var"].append(est.phase_var)
        out["mean"].append(np.array(est._mean, copy=True))
    arrays = {k: np.array(v) for k, v in out.items()}
    arrays["mean"] = arrays["mean"][::MEAN_EVERY]
    return arrays


if __name__ == "__main__":
    FIXTURE.parent.mkdir(exist_ok=True)
    arrays = {f"{c}/{k}": v for c in CASES for k, v in run(c).items()}
    tmp = FIXTURE.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(FIXTURE)
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size / 1e3:.0f} kB)")
