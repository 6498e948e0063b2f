"""Shared fixtures of the user-study tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi import FastAPI

from server.study.api import mount_study
from server.study.design import Condition, StudyConfig
from server.study.store import StudyStore
from server.study.synth import SynthConfig, create_synthetic_study


@pytest.fixture
def store(tmp_path: Path) -> StudyStore:
    return StudyStore(tmp_path / "catalog.sqlite3")


@pytest.fixture
def two_method_config() -> StudyConfig:
    return StudyConfig(
        conditions=(Condition(method="space_mouse"), Condition(method="kinesthetic")),
        trials_per_condition=2,
        weights_mode="once",
        seed=7,
    )


@pytest.fixture(scope="module")
def synth_store(tmp_path_factory: pytest.TempPathFactory) -> tuple[StudyStore, int]:
    """An eight-participant synthetic study (seed 11), built once per test module."""
    store = StudyStore(tmp_path_factory.mktemp("synth") / "catalog.sqlite3")
    sid = create_synthetic_study(store, "synth", SynthConfig(participants=8, seed=11))
    return store, sid


def make_app(store: StudyStore) -> FastAPI:
    """A small app that mounts only the study router."""
    app = FastAPI()
    mount_study(app, store)
    return app
