"""Issue 11, done-when 1: a keyboard demo in the page from start to file. The test drives the
space-mouse keys only (world-frame axes), steering by the page's own offset readout, until the
header says seated; it releases with G, stops with Space, finds the demo auto-marked ok in the
list, downloads it and reads ``success=True`` and ``mask/successful`` from the HDF5. Then the
optional "Stop & save on success": a recording that stops and saves itself on release.

Single-arm scene, its default 5 mm clearance, start pose of seed 0 (deterministic); the real
app without its 3D view (to spare the two cores) and headless Chromium. Every wait counts sim
time or frames, never wall-clock rates."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from sim.teleop import PAGE_MAX_ANGULAR_RPS, PAGE_MAX_LINEAR_MPS
from tests.web.live import app_page, running_app, screenshot
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser

TOLERANCE_MM = 5.0
"""Diametral clearance of the scene driven here (the single-arm default) [mm]."""
AIM_MM = 1.0
"""How close to the peg axis the loop steers each of x and y before it descends [mm]."""
AIM_YAW_DEG = 1.0
"""How close to the peg row's yaw the loop steers before it descends [°]."""
SIM_BUDGET_S = 90.0
"""Sim time the whole keyboard manoeuvre may take [s]."""
SPEED = 0.2
"""The page's speed slider while steering (of MAX_LINEAR, MAX_ANGULAR)."""
GAIN = 0.7
"""Fraction of an offset one key hold aims to cover (under 1: lag and settling overshoot)."""

# world-frame keys: W/S = ±x, A/D = ±y, R/F = ±z, Q/E = ±yaw (web/static/spacemouse.js)
_MINUS = {"x_mm": "s", "y_mm": "d", "yaw_deg": "e"}
_PLUS = {"x_mm": "w", "y_mm": "a", "yaw_deg": "q"}
_MAX_YAW_DEG_S = math.degrees(PAGE_MAX_ANGULAR_RPS)
_AIM = {"x_mm": AIM_MM, "y_mm": AIM_MM, "yaw_deg": AIM_YAW_DEG}


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    data = tmp_path_factory.mktemp("data")
    with running_app(data, ui=False, scene="single", tolerance_mm=TOLERANCE_MM) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0], height=760) as pg:
        yield pg


def _frame(pg) -> dict:
    """The page's latest telemetry frame (what its header and readout are drawn from)."""
    return pg.evaluate("window.bimanual.state.frame")


def _after_sim(pg, dt: float, what: str) -> dict:
    """Wait until the page has seen ``dt`` [s] more sim time; that frame."""
    t0 = _frame(pg)["t"]
    box: dict = {}

    def later() -> bool:
        box["f"] = _frame(pg)
        return box["f"]["t"] > t0 + dt

    _wait(later, 60, what)
    return box["f"]


def _steer(pg, axis: str) -> None:
    """Hold the key that shrinks the readout's ``axis`` for the sim time that would cover
    ``GAIN`` of the offset at the set speed (or until it crosses zero), let go, let it settle."""
    f = _frame(pg)
    off = f["alignment"][axis]
    key = _MINUS[axis] if off > 0 else _PLUS[axis]
    rate = SPEED * (PAGE_MAX_LINEAR_MPS * 1e3 if axis != "yaw_deg" else _MAX_YAW_DEG_S)
    hold_s = min(3.0, max(0.05, GAIN * abs(off) / rate))
    pg.keyboard.down(key)
    try:
        t0 = f["t"]
        _wait(
            lambda: (g := _frame(pg))["alignment"][axis] * off <= 0 or g["t"] > t0 + hold_s,
            60,
            f"{hold_s:.2f} s of sim time with {key!r} held",
        )
    finally:
        pg.keyboard.up(key)
    _after_sim(pg, 0.4, "the bracket to settle")


def _align(pg) -> dict:
    """Closed loop over the readout: steer the axis furthest outside its aim, re-read; at most
    40 corrections. The frame once x, y and yaw are all within aim."""
    for _ in range(40):
        a = _frame(pg)["alignment"]
        worst = max(_AIM, key=lambda k: abs(a[k]) / _AIM[k])
        if abs(a[worst]) <= _AIM[worst]:
            return _frame(pg)
        _steer(pg, worst)
    raise AssertionError(f"not aligned after 40 corrections: {_frame(pg)['alignment']}")


def _descend(pg, *, to_z_mm: float | None) -> dict:
    """Hold F (down) until the readout's height is below ``to_z_mm`` (None: until seated)."""
    f = _frame(pg)
    t0 = f["t"]
    pg.keyboard.down("f")
    try:
        _wait(
            lambda: (
                (g := _frame(pg))["inserted"]
                or (to_z_mm is not None and g["alignment"]["z_mm"] < to_z_mm)
                or g["t"] > t0 + 15.0
            ),
            120,
            "the bracket to come down",
        )
    finally:
        pg.keyboard.up("f")
    return _after_sim(pg, 0.4, "the bracket to settle after the descent")


def test_keyboard_demo_inserts_releases_and_downloads_as_a_success(page, live, tmp_path) -> None:
    import h5py

    app = live[1]
    catalog = app.state.bm.catalog
    session = app.state.bm.session
    assert session.config.scene.seed == 0 and session.world.scene.layout.tolerance_mm == 5.0
    page.evaluate("window.bimanual.showTab('teleop')")
    if not page.evaluate("window.bimanual.state.you"):
        page.click("#claim")
    page.wait_for_function("window.bimanual.state.you === true", timeout=10000)
    page.click("#modes button[data-mode=space_mouse]")
    page.wait_for_function("window.bimanual.state.frame.mode === 'space_mouse'", timeout=10000)
    page.select_option("#axesFrame", "world")
    page.locator("#speed").fill(str(SPEED))  # 16 mm/s: fine enough to steer by the readout
    page.wait_for_function("document.getElementById('speedOut').textContent === '20 %'")
    page.locator("h1").click()  # keys go to the page, not a field
    start = _frame(page)
    assert start["grasped"] and not start["inserted"] and not start["success"]
    assert not start["alignment"]["aligned"] or start["alignment"]["z_mm"] > 5

    page.keyboard.press("Space")  # record
    _wait(lambda: session.latest().recording, 30, "the recording to start")
    page.wait_for_function("document.getElementById('recPill').dataset.state === 'rec'")
    t_start = _frame(page)["t"]
    _align(page)
    _descend(page, to_z_mm=8.0)  # over the peg tips: re-align before sliding on
    _align(page)
    seated = _descend(page, to_z_mm=None)
    assert seated["inserted"], f"not seated: {seated['alignment']}"
    page.wait_for_function(
        "document.getElementById('gripState').dataset.state === 'seated'", timeout=10000
    )
    assert page.locator("#gripState").inner_text() == "held · seated"
    page.keyboard.press("g")  # release the grippers
    page.wait_for_function(
        "document.getElementById('gripState').dataset.state === 'ok'", timeout=20000
    )
    assert page.locator("#gripState").inner_text() == "released · seated · ✓ success"
    screenshot(page, "keyboard_demo_success")
    done = _after_sim(page, 0.5, "half a second released on the pegs")
    assert done["success"] and done["t"] - t_start < SIM_BUDGET_S, done["t"] - t_start
    assert session.latest().recording  # stop on success is off: it records on
    n = len(catalog.list_demos())
    page.locator("h1").click()
    page.keyboard.press("Space")  # stop and save
    _wait(lambda: len(catalog.list_demos()) == n + 1, 30, "the demo to be saved")
    page.wait_for_function("document.getElementById('recPill').textContent === 'not recording'")
    demo_id = catalog.list_demos()[-1].id

    page.evaluate("window.bimanual.showTab('record')")
    page.click("#demosRefresh")
    row = page.locator(f'#demoTable tbody tr[data-id="{demo_id}"]')
    row.wait_for()
    assert row.locator("input[data-ok]").is_checked()  # auto-marked ok: ended seated, released
    with page.expect_download() as dl:
        row.locator("a[download]").click()
    path = tmp_path / "keyboard_demo.hdf5"
    dl.value.save_as(str(path))
    with h5py.File(path, "r") as h5:
        names = sorted(h5["data"].keys())
        assert len(names) == 1, names
        group = h5["data"][names[0]]
        assert bool(group.attrs["success"]) is True
        successful = [n.decode() if isinstance(n, bytes) else n for n in h5["mask/successful"][()]]
        assert successful == names


def test_stop_and_save_on_success_ends_the_recording_by_itself(page, live) -> None:
    """With "Stop & save on success" ticked, a recording stops and saves itself once the bracket
    is seated and released (here: grasped again on the pegs, recorded, released with G)."""
    app = live[1]
    catalog = app.state.bm.catalog
    session = app.state.bm.session
    page.evaluate("window.bimanual.showTab('teleop')")
    page.locator("h1").click()
    page.keyboard.press("g")  # grasp the seated bracket again
    page.wait_for_function(
        "document.getElementById('gripState').textContent === 'held · seated'", timeout=20000
    )
    page.check("#autoStop")
    page.locator("h1").click()
    n = len(catalog.list_demos())
    page.keyboard.press("Space")  # record
    _wait(lambda: session.latest().recording, 30, "the recording to start")
    _after_sim(page, 1.0, "a second of recording while held")
    assert session.latest().recording and not session.latest().success
    page.keyboard.press("g")  # release: seated and released is a success
    _wait(lambda: not session.latest().recording, 60, "the recording to stop by itself")
    _wait(lambda: len(catalog.list_demos()) == n + 1, 30, "the stopped demo to be saved")
    record = catalog.list_demos()[-1]
    assert record.success, record
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('stop on success')", timeout=20000
    )
    page.wait_for_function("document.getElementById('recPill').textContent === 'not recording'")
    page.evaluate("window.bimanual.showTab('record')")
    row = page.locator(f'#demoTable tbody tr[data-id="{record.id}"]')
    row.wait_for()
    assert row.locator("input[data-ok]").is_checked()
