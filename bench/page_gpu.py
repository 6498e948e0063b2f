"""The page with software WebGL (Chromium's SwiftShader): 3D frames/s, telemetry messages/s and
click-to-response in each 3D quality setting (full, low = no-GPU mode, paused).

Starts ``bimanual serve`` with its 3D view in a child process (``bench.latency.serve``), opens
the page in headless Chromium (the browser tests' flags: ``--disable-gpu``, SwiftShader) once
per setting, waits for the 3D view to draw, then over ``--seconds``:

- 3D frames/s: animation frames the 3D view ran (counted by the page's ``ViewQuality``);
- telemetry/s: frames the page received on ``/ws/telemetry``;
- click-to-response: a real click (Playwright) on a tab until its panel shows (page only), and
  on a camera-preset button until the server's answer marks it active (a REST round trip);
  median and max over ``--clicks`` clicks each.

    python -m bench.page_gpu [--scene single] [--seconds 15] [--clicks 6]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import TYPE_CHECKING

from bench.latency import serve

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

MODES = ("full", "low", "paused")


def _click_until(page: Page, selector: str, done_js: str) -> float:
    """Seconds from a real click on ``selector`` until ``done_js`` holds in the page."""
    t0 = time.perf_counter()
    page.click(selector, timeout=120_000)
    page.wait_for_function(done_js, polling=20, timeout=120_000)
    return time.perf_counter() - t0


def measure(
    browser: Browser, base: str, mode: str, *, seconds: float, clicks: int
) -> dict[str, float]:
    ctx = browser.new_context(viewport={"width": 1100, "height": 700})
    ctx.add_init_script(f"localStorage.setItem('bimanual.view3d', '{mode}')")
    page = ctx.new_page()
    page.set_default_timeout(120_000)
    page.goto(f"http://{base}/")
    page.wait_for_function("window.bimanual && window.bimanual.state.frames > 0")
    if mode != "paused":
        page.wait_for_function("window.bimanual.quality.drawn > 3", timeout=180_000)
    time.sleep(3.0)  # warm-up
    js = "[window.bimanual.quality.drawn, window.bimanual.state.frames, performance.now()]"
    d0, f0, t0 = page.evaluate(js)
    time.sleep(seconds)
    d1, f1, t1 = page.evaluate(js)
    wall = (t1 - t0) / 1000.0
    tabs, presets = [], []
    for i in range(clicks):
        tab = ("record", "teleop")[i % 2]
        tabs.append(_click_until(page, f".tabs button[data-tab={tab}]",
                                 f"!document.getElementById('tab-{tab}').hidden"))  # fmt: skip
        preset = ("top", "start")[i % 2]
        presets.append(_click_until(
            page, f"#cameraPresets button[data-camera={preset}]",
            f"document.querySelector('#cameraPresets button[data-camera={preset}]')"
            ".classList.contains('active')",
        ))  # fmt: skip
    ctx.close()
    return {
        "fps_3d": (d1 - d0) / wall,
        "telemetry_hz": (f1 - f0) / wall,
        "tab_ms_median": 1000 * statistics.median(tabs),
        "tab_ms_max": 1000 * max(tabs),
        "preset_ms_median": 1000 * statistics.median(presets),
        "preset_ms_max": 1000 * max(presets),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.page_gpu", description=__doc__.split("\n")[0])
    p.add_argument("--scene", choices=("single", "bimanual"), default="bimanual")
    p.add_argument("--seconds", type=float, default=15.0, help="measuring window per setting [s]")
    p.add_argument("--clicks", type=int, default=6, help="clicks per kind and setting")
    p.add_argument("--modes", default=",".join(MODES), help="settings to measure, e.g. low,paused")
    args = p.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from tests.web.live import CHROMIUM, CHROMIUM_ARGS

    results: dict[str, dict[str, float]] = {}
    with serve(args.scene, ui=True) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
        try:
            for mode in args.modes.split(","):
                results[mode] = measure(
                    browser, base, mode, seconds=args.seconds, clicks=args.clicks
                )
                r = results[mode]
                print(
                    f"{mode:>6}: 3D {r['fps_3d']:5.2f} frames/s · telemetry "
                    f"{r['telemetry_hz']:5.1f} msg/s · tab click {r['tab_ms_median']:6.0f} ms "
                    f"(max {r['tab_ms_max']:.0f}) · camera click {r['preset_ms_median']:6.0f} ms "
                    f"(max {r['preset_ms_max']:.0f})",
                    flush=True,
                )
        finally:
            browser.close()
    if "full" not in results or "low" not in results:
        return 0
    full, low = results["full"], results["low"]
    print(
        f"low vs full: tab click ×{full['tab_ms_median'] / max(low['tab_ms_median'], 1e-9):.1f} "
        f"faster, camera click ×{full['preset_ms_median'] / max(low['preset_ms_median'], 1e-9):.1f}"
        f" faster, telemetry ×{low['telemetry_hz'] / max(full['telemetry_hz'], 1e-9):.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
