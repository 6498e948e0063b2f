"""Optional extras in tests: skipped with a reason on a developer's machine, a failure in CI.

CI (``CI=true``, set by the runner) installs every extra through ``scripts/test.sh``; a missing
one there is a broken install, never a silent skip.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest


def require(module: str, *, extra: str) -> ModuleType:
    """Import ``module`` of the optional extra ``extra``, or skip (fail under CI)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        message = f"{module} missing ({exc}); install it with pip install -e '.[{extra}]'"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(message)
        pytest.skip(message)
