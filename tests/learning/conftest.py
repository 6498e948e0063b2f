"""Shared synthetic fixtures of the learning tests (small, seeded, fast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learning.enbip import EnBIP
from learning.synthetic import SyntheticTask


def scripted_demo_file(
    tmp_path_factory: pytest.TempPathFactory, *, n: int, duration_s: float
) -> Path:
    """``n`` scripted single-arm demos of ``duration_s`` [s] on the 1 mm bracket (as the paper
    trains; seed 0), all successful, saved to a fresh HDF5 file."""
    from sim.cli import GenerateConfig, generate_demos
    from sim.dataset import save_demos

    demos, _ = generate_demos(
        GenerateConfig(scene="single", tolerance_mm=1.0, n=n, seed=0, duration_s=duration_s)
    )
    assert all(d.attrs["success"] for d in demos)
    return save_demos(tmp_path_factory.mktemp("demos") / "demos.hdf5", demos)


@pytest.fixture(scope="session")
def task() -> SyntheticTask:
    return SyntheticTask(n_dims=4, seed=3)


@pytest.fixture(scope="session")
def demos(task: SyntheticTask) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """21 demonstrations (20 train + 1 held out) and their true phases."""
    return task.sample(21, np.random.default_rng(7))


@pytest.fixture(scope="session")
def model(task: SyntheticTask, demos: tuple[list[np.ndarray], list[np.ndarray]]) -> EnBIP:
    return EnBIP.fit(demos[0][:20], dim_names=task.dim_names(), n_basis=10, dt=task.dt)
