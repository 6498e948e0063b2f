"""End-to-end: train a model in the page on demos made by the command line, run it, watch the
phase and disturb the run. The real app without its 3D view (to spare the two cores) and headless
Chromium; tests run in file order (train, run, then the monitor's disturbances)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.web.live import app_page, get_json, running_app, screenshot, session_of
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data"), ui=False) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0]) as pg:
        yield pg


@pytest.fixture(scope="module")
def cli_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two scripted single-arm demos made by ``bimanual demos generate``."""
    from server.cli import main

    out = tmp_path_factory.mktemp("cli")
    argv = ["demos", "generate", "--scene", "single", "--n", "2", "--workers", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    return out / "demos.hdf5"


def test_no_gpu_hint_only_when_there_is_a_3d_view(page, live) -> None:
    """Software WebGL is detected here, but this server runs no 3D view (``--no-ui``): the page
    does not suggest making it lighter, and its 3D quality picker is off, saying why
    (test_browser.py: with the view, the hint shows and the picker works)."""
    assert "swiftshader" in page.evaluate("window.bimanual.quality.renderer").lower()
    assert live[1].state.bm.ui is None
    page.wait_for_function("document.getElementById('gpuHint').hidden", timeout=10000)
    page.wait_for_function("document.getElementById('view3d').disabled", timeout=10000)
    assert "--no-ui" in page.locator("#view3d").get_attribute("title")


def test_train_and_run_policy_updates_phase_plot(page, live, cli_demos) -> None:
    base, _ = live
    page.evaluate("window.bimanual.showTab('record')")
    page.set_input_files("#demosImport", str(cli_demos))
    page.wait_for_function("document.querySelectorAll('#demoTable tbody tr[data-id]').length >= 2")
    page.click(".tabs button[data-tab=learn]")
    page.click("#pickAll")
    page.select_option("#modelKind", "enbip")
    page.click("#train")
    page.locator("#modelTable tbody tr[data-id]").first.wait_for(timeout=60000)
    screenshot(page, "04_trained")
    models = get_json(base, "/api/models")
    assert len(models) == 1 and models[0]["kind"] == "enbip"
    assert sorted(models[0]["observe"]) == ["ft", "joints"]
    page.click("#modelTable tbody tr button:has-text('Run')")
    page.wait_for_function("window.bimanual.state.frame.mode === 'policy'", timeout=15000)
    # The monitor opens by itself when the run request returns (may trail the first policy frame).
    page.locator("#tab-monitor").wait_for(state="visible", timeout=5000)
    page.wait_for_function("window.bimanual.plots.phase.points > 20", timeout=20000)
    n0 = page.evaluate("window.bimanual.plots.phase.data.cols[0].length")
    page.wait_for_timeout(1000)
    cols = page.evaluate("window.bimanual.plots.phase.plot.data")
    assert len(cols[0]) > n0, "the phase plot stopped following the run"
    t, mean, hi, lo, ref = (np.array(c, dtype=float) for c in cols)
    assert np.all(np.isfinite(mean)) and np.all((mean >= -0.5) & (mean <= 1.5))
    assert np.all(hi >= mean) and np.all(lo <= mean)
    assert np.all(np.diff(t) >= 0)
    # The dashed reference line: the paced phase the references are read at, never behind the
    # estimate (learning/pacer.py), and its value in the readout.
    assert np.all(np.isfinite(ref)) and np.all(ref >= np.clip(mean, 0.0, 1.0) - 1e-9)
    assert "reference" in page.inner_text("#phaseOut")
    screenshot(page, "05_monitor")
    page.click("#monStop")
    page.wait_for_function("window.bimanual.state.frame.mode !== 'policy'", timeout=10000)
    # The stored outcome shows in the Learn tab (status line and runs table).
    page.click(".tabs button[data-tab=learn]")
    page.wait_for_function(
        "document.getElementById('runStatus').textContent.includes('stopped in')", timeout=10000
    )
    page.wait_for_function(
        "document.querySelector('#runTable tbody tr[data-id]')?.textContent.includes('stopped')",
        timeout=10000,
    )
    row = page.locator("#runTable tbody tr[data-id]").first
    assert "stopped" in row.inner_text() and " s" in row.inner_text()


def test_monitor_push_form_and_obstruction_reach_the_world(page, live) -> None:
    session = session_of(live)
    page.click(".tabs button[data-tab=monitor]")
    page.wait_for_function("document.getElementById('pushLimits').textContent.includes('50 N')")
    page.fill("#pushForm input[name=force_n]", "30")
    page.fill("#pushForm input[name=duration_s]", "0.5")
    page.select_option("#pushForm select[name=direction]", "sideways")
    page.click("[data-push=bracket]")
    page.wait_for_function(
        "(() => { const s = window.bimanual.plots.phase.spans.push;"
        " return s.length > 0 && !s[s.length - 1].open; })()",
        timeout=10000,
    )
    t0, t1 = page.evaluate("window.bimanual.plots.phase.spans.push.at(-1).slice(0, 2)")
    assert t1 - t0 == pytest.approx(0.5, abs=0.1)  # the frames' "pushing" flag, shaded
    page.wait_for_selector(".toast:has-text('30 N sideways for 0.5 s')", timeout=5000)
    page.fill("#pushForm input[name=force_n]", "500")
    page.click("[data-push=bracket]")
    page.wait_for_selector(".toast.error:has-text('less than or equal to 50')", timeout=5000)
    page.check("#obstruction")
    _wait(lambda: session.world.obstruction, 30, "the obstruction to be placed")
    page.wait_for_function("window.bimanual.plots.phase.spans.obstruct.length > 0")
    page.uncheck("#obstruction")
    _wait(lambda: not session.world.obstruction, 30, "the obstruction to be removed")


def test_a_push_armed_for_the_pegs_meets_the_policy_s_descent(page, live) -> None:
    """ "When over the pegs": the form arms the push (the panel says so, Cancel disarms it);
    armed again, it waits through the run's approach and starts when the policy brings the
    bracket over the pegs (the trigger of ``bimanual eval --push-trigger over_pegs``), shaded
    in the phase plot."""
    from sim.disturbance import over_pegs

    session = session_of(live)
    page.click(".tabs button[data-tab=monitor]")
    page.fill("#pushForm input[name=force_n]", "2")
    page.fill("#pushForm input[name=duration_s]", "1.5")
    page.select_option("#pushForm select[name=direction]", "backwards")
    page.select_option("#pushForm select[name=trigger]", "over_pegs")
    page.click("[data-push=ur5_gripper]")
    page.locator("#pushArmed").wait_for(state="visible", timeout=10000)
    text = page.locator("#pushArmedText").inner_text()
    assert (
        text == "Armed: push ur5 gripper: 2 N backwards for 1.5 s when the bracket is over the pegs"
    )
    page.click("#pushDisarm")
    page.locator("#pushArmed").wait_for(state="hidden", timeout=10000)
    page.wait_for_selector(".toast:has-text('Armed push cancelled')", timeout=5000)
    assert not session.teleop.armed.armed

    session.reset(seed=4)  # a start pose for the run, held (the last run was stopped midway)
    page.click("[data-push=ur5_gripper]")
    _wait(lambda: session.teleop.armed.armed, 30, "the push to be armed")
    page.click(".tabs button[data-tab=learn]")
    page.click("#modelTable tbody tr button:has-text('Run')")
    page.wait_for_function("window.bimanual.state.frame.mode === 'policy'", timeout=15000)
    t_run = session.latest().t
    _wait(lambda: session.teleop.armed.started_t is not None, 60.0, "the armed push to start")
    started = session.teleop.armed.started_t
    assert started > t_run + 1.0  # not at the run's start: the approach came first
    with session.lock:
        w = session.world
        assert over_pegs(w.scene.layout, w.bracket_pose()) or w.time > started  # (moved on)
        push = w.forces.pushes[-1]
    assert push.t_start == pytest.approx(started) and push.t_end - started == pytest.approx(1.5)
    page.wait_for_function(  # shaded from when it started (spans: [t0, t1, open])
        f"window.bimanual.plots.phase.spans.push.some((s) => Math.abs(s[0] - {started}) < 0.1)",
        timeout=30000,
    )
    page.locator("#pushArmed").wait_for(state="hidden", timeout=10000)
    screenshot(page, "armed_push_monitor")
    page.click("#monStop")
    page.wait_for_function("window.bimanual.state.frame.mode !== 'policy'", timeout=15000)
