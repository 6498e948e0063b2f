"""10 telemetry viewers for 30 s on loopback (``bench.load``): no dropped control ticks beyond a
small bound, every viewer at the contract rate, flat server memory.

Bounds:
- dropped control ticks <= 2 % of those due (300 of 15,000 at 500 Hz): the sim clock drops any
  backlog above 0.1 s (50 ticks) at once, so this allows six such stalls in 30 s caused by other
  processes on the shared 2-core machine (measured: 0 dropped on an idle machine, 246 at load
  average 7), while a server that cannot keep up under 10 viewers loses a fixed share every
  second (rtf 0.9 = 10 % = 1,500 ticks);
- mean real-time factor >= 0.97 (same reasoning), and at most 3 of the 30 one-second windows
  below 0.9: one stall of another process shows as one slow window (CI once measured 0.79 in a
  single window, every other window >= 0.99), a server that cannot keep up is slow in all of them;
- each viewer >= 50 Hz (the telemetry contract; the server publishes at 60 Hz);
- RSS at the end within 8 MiB of RSS after 10 s of warm-up: per-client queues hold at most 8
  frames (~2 KB each, ~160 KB for 10 viewers); leaking one frame per viewer and publish would add
  10 x 60 Hz x 2 KB x 20 s = 24 MiB, three times the bound.
"""

from __future__ import annotations

from bench.load import HEADER, LoadConfig, run_load

VIEWERS, SECONDS = 10, 30.0


def test_ten_viewers_for_30_s() -> None:
    result = run_load(LoadConfig(viewers=VIEWERS, seconds=SECONDS))
    assert len(result.rates_hz) == VIEWERS
    assert min(result.rates_hz) >= 50.0, result.rates_hz
    assert result.ticks_due > 0.9 * SECONDS * 500
    table = f"\n{HEADER}\n{result.row()}"
    assert result.dropped_ticks <= 0.02 * result.ticks_due, (
        f"{result.dropped_ticks:.0f} of {result.ticks_due:.0f} control ticks dropped{table}"
    )
    rtf = [s.rtf for s in result.samples]
    slow_windows = sum(r < 0.9 for r in rtf)
    assert sum(rtf) / len(rtf) >= 0.97 and slow_windows <= 3, f"rtf per second {rtf}{table}"
    warm = [s.rss_mib for s in result.samples if s.t >= 10.0]
    assert max(warm) - warm[0] <= 8.0, f"RSS grew {max(warm) - warm[0]:.1f} MiB: {warm}"
