"""Plausible client time stamps of the study forms: when a form was shown (``started_at``) and
when each pairwise comparison was answered (``answered_at``), [s since the UNIX epoch].

A stamp is plausible when it is finite, not before ``EARLIEST_S`` (no study ran before this
software existed) and not after the server's clock plus ``MAX_CLOCK_SKEW_S`` (a participant's
machine may run a little fast); an answer is never before its form was shown.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

EARLIEST_S = 1_577_836_800.0
"""2020-01-01T00:00:00Z [s since epoch]: earlier stamps are client bugs (0, -5, ms as s)."""
MAX_CLOCK_SKEW_S = 86_400.0
"""How far ahead of the server's clock a client's may run [s]."""


class ImplausibleTimestampError(ValueError):
    """A client time stamp is not finite, too early, in the future, or out of order."""


def check_stamp(name: str, value: float | None, *, now_s: float | None = None) -> float | None:
    """``value`` if None or plausible, else raise ``ImplausibleTimestampError`` naming ``name``."""
    if value is None:
        return None
    now = time.time() if now_s is None else now_s
    latest = now + MAX_CLOCK_SKEW_S
    if not (math.isfinite(value) and EARLIEST_S <= value <= latest):
        raise ImplausibleTimestampError(
            f"{name} must be a time stamp [s since epoch] between {EARLIEST_S:.0f} (2020-01-01)"
            f" and {latest:.0f} (now + {MAX_CLOCK_SKEW_S:.0f} s), got {value}"
        )
    return float(value)


def check_form(
    started_at: float | None, answered_at: Sequence[float | None], *, now_s: float | None = None
) -> None:
    """Check a form's ``started_at`` and its comparisons' ``answered_at`` (in order, 1-based
    in messages): each plausible, and no answer before the form was shown."""
    check_stamp("started_at", started_at, now_s=now_s)
    for i, t in enumerate(answered_at, start=1):
        check_stamp(f"comparison {i}: answered_at", t, now_s=now_s)
        if t is not None and started_at is not None and t < started_at:
            raise ImplausibleTimestampError(
                f"comparison {i}: answered_at ({t}) is before the form was shown"
                f" (started_at {started_at})"
            )
