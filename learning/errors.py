"""Named error classes of the learning package.

Every message says what was expected and what was got, so a caller can show it unchanged.
"""

from __future__ import annotations


class LearningError(Exception):
    """Base class of all errors raised by :mod:`learning`."""


class ShapeError(LearningError, ValueError):
    """An array had the wrong shape, length or non-finite values."""


class DimensionNameError(LearningError, KeyError):
    """A dimension name is unknown to the model, duplicated, or not in the standard form."""

    def __str__(self) -> str:  # KeyError would print the repr of the message
        return str(self.args[0]) if self.args else ""


class ConfigError(LearningError, ValueError):
    """An option or hyper-parameter is out of its valid range."""


class ModelFileError(LearningError, OSError):
    """A saved model file is missing, corrupt, or not of the expected schema; names the file."""


def check_finite(name: str, x: object) -> None:
    """Raise :class:`ShapeError` if the array ``x`` contains NaN or inf."""
    import numpy as np

    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ShapeError(f"{name}: expected finite values, got {bad} NaN/inf entries")
