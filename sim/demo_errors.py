"""Errors of demo files and in-memory demos (shared by `sim.dataset` and `sim.demo_actions`)."""

from __future__ import annotations

import os
from pathlib import Path

from sim.errors import SimError


class DemoFileError(SimError):
    """A demo file is missing, corrupt, truncated or does not follow the schema."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        super().__init__(f"{os.fspath(path)}: {problem}")
        self.path = Path(path)
        self.problem = problem


class InvalidDemoError(SimError, ValueError):
    """An in-memory `Demo` breaks the schema (shapes, dtypes, attrs)."""
