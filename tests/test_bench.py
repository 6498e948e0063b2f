"""The benchmark scripts follow the code they measure (they are not type-checked: a change to the
filter's internals once broke ``bench/phase_filter_diagnose.py`` unseen)."""

from __future__ import annotations

import numpy as np

from bench.phase_filter import Settings, standard_task
from bench.phase_filter_diagnose import run_variant
from learning.enbip import EnBIP


def test_diagnose_variants_run_on_the_filters_internals() -> None:
    """The explicit-gain rewrite of the update gives our filter's phase estimates (its perturbed
    update) over a whole held-out demo (same noise, same order of use); a different noise
    stream does not; the deterministic default differs from both and tracks the phase too."""
    task, train, tests, truths = standard_task(1.5, 1, seed=3)
    model = EnBIP.fit(train, dim_names=task.dim_names(), n_basis=10, dt=task.dt)
    s = Settings(E=20)
    base = run_variant(model, tests[0], 7, s, {"update": "perturbed"})
    det = run_variant(model, tests[0], 7, s, {})
    explicit = run_variant(model, tests[0], 7, s, {"cls": "explicit"})
    f64 = run_variant(model, tests[0], 7, s, {"cls": "f64"})
    np.testing.assert_allclose(explicit, base, rtol=0, atol=1e-9)
    assert np.abs(f64 - base).max() > 1e-6
    assert np.abs(det - base).max() > 1e-4
    for est in (base, f64, det):  # all track the held-out demo's phase
        assert np.mean(np.abs(est - truths[0])) < 0.02
