"""Issue 11, optional auto-stop on success: ``RecordingGuard.succeeded`` stops a recording that
was started with ``stop_on_success`` once the bracket has stayed seated and released for
``SUCCESS_HOLD_S`` of recording time, and never one started without it."""

from __future__ import annotations

from server.autostop import SUCCESS_HOLD_S, RecordingGuard


def _run(guard: RecordingGuard, trace: list[tuple[float, bool]]) -> float | None:
    """Feed (recording time [s], success) samples; the time of the first stop, or None."""
    for t, ok in trace:
        if guard.succeeded(ok, t) is not None:
            return t
    return None


def _trace(*spans: tuple[float, float, bool], dt: float = 0.1) -> list[tuple[float, bool]]:
    out = []
    for t0, t1, ok in spans:
        n = round((t1 - t0) / dt)
        out += [(round(t0 + i * dt, 6), ok) for i in range(n)]
    return out


def test_stops_once_success_has_held() -> None:
    guard = RecordingGuard(max_s=600.0)
    guard.started("page-1", stop_on_success=True)
    stop = _run(guard, _trace((0.0, 3.0, False), (3.0, 6.0, True)))
    assert stop is not None and abs(stop - (3.0 + SUCCESS_HOLD_S)) < 1e-6, stop


def test_a_success_that_breaks_off_starts_the_hold_again() -> None:
    guard = RecordingGuard(max_s=600.0)
    guard.started("page-1", stop_on_success=True)
    brief = SUCCESS_HOLD_S / 2
    trace = _trace((0.0, 1.0, False), (1.0, 1.0 + brief, True), (1.0 + brief, 2.0, False))
    trace += _trace((2.0, 4.0, True))
    assert _run(guard, trace) == 2.0 + SUCCESS_HOLD_S


def test_never_stops_without_the_option_nor_after_a_restart_without_it() -> None:
    guard = RecordingGuard(max_s=600.0)
    guard.started("page-1")
    assert _run(guard, _trace((0.0, 5.0, True))) is None
    guard.started("page-1", stop_on_success=True)
    guard.succeeded(True, 0.0)  # success began, then a new recording without the option
    guard.started("page-1", stop_on_success=False)
    assert _run(guard, _trace((0.0, 5.0, True))) is None
    guard.started("page-1", stop_on_success=True)  # and the hold starts afresh
    assert _run(guard, _trace((0.0, 5.0, True))) == SUCCESS_HOLD_S
