"""``bimanual eval --backend ray`` and ``demos generate --backend ray``: the same per-trial
outcomes and the same demos as the local process pool, on a local Ray instance (2 CPUs)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learning.episode import EpisodeSettings
from learning.evaluate import EvalConfig, evaluate
from sim.backends import BackendConfig, backend_session
from sim.dataset import save_demos
from sim.generate import GenerateConfig, generate_demos
from tests.extras import require

GEN = GenerateConfig(scene="single", tolerance_mm=1.0, n=3, seed=4, duration_s=4.0, max_attempts=1)
RAY = BackendConfig(kind="ray", workers=2)
_PER_TRIAL = ("model", "trial", "seed", "outcome", "success", "inserted", "duration_s",
              "release_t", "push_n", "error", "t", "phase_mean", "phase_var")  # fmt: skip


@pytest.fixture(scope="module")
def ray_instance() -> Any:
    require("ray", extra="ray")
    with backend_session(RAY):
        yield


@pytest.fixture(scope="module")
def demos_by_backend(ray_instance: Any) -> dict[str, list[Any]]:
    local, _ = generate_demos(GEN, backend=BackendConfig(workers=2))
    ray, _ = generate_demos(GEN, backend=RAY)
    return {"local": local, "ray": ray}


def test_ray_records_the_same_demos_as_local_processes(demos_by_backend) -> None:
    local, ray = demos_by_backend["local"], demos_by_backend["ray"]
    assert len(local) == len(ray) == GEN.n
    for a, b in zip(local, ray, strict=True):
        assert a.attrs.keys() == b.attrs.keys()
        for key, value in a.attrs.items():
            np.testing.assert_array_equal(value, b.attrs[key])
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.states, b.states)
        for key in a.obs:
            np.testing.assert_array_equal(a.obs[key], b.obs[key])


def test_ray_trials_have_the_outcomes_of_local_trials(demos_by_backend, tmp_path: Path) -> None:
    env_kwargs = {"scene": GEN.scene, "tolerance_mm": GEN.tolerance_mm}
    train = save_demos(tmp_path / "demos.hdf5", demos_by_backend["local"], env_kwargs=env_kwargs)
    base = dict(scene="single", models=("enbip", "promp"), trials=2, seed=3, train_path=str(train),
                disturbance="push", push_start_s=1.0, push_end_s=2.0, push_mean_n=6.0,
                n_basis=6, workers=2, episode=EpisodeSettings(timeout_s=6.0))  # fmt: skip
    by = {
        kind: evaluate(EvalConfig(**base, backend=kind), tmp_path / kind, progress=False)
        for kind in ("local", "ray")
    }
    local, ray = by["local"]["trials"], by["ray"]["trials"]
    assert len(local) == len(ray) == 4
    assert [r["push_n"] for r in local] == [r["push_n"] for r in ray]
    for a, b in zip(local, ray, strict=True):
        assert {k: a[k] for k in _PER_TRIAL} == {k: b[k] for k in _PER_TRIAL}
    assert by["local"]["summary"] == by["ray"]["summary"]
