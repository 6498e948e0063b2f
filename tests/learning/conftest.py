"""Shared synthetic fixtures of the learning tests (small, seeded, fast)."""

from __future__ import annotations

import numpy as np
import pytest

from learning.enbip import EnBIP
from learning.synthetic import SyntheticTask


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
