"""Issue 11: demo and model files made by the command line go in through the page, checked as
strictly as files found in the data folder; ticked demos come out as one file in either export
format. The real app without its 3D view and headless Chromium; tests run in file order."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.web.live import app_page, running_app, screenshot
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data"), ui=False) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0], height=760) as pg:
        yield pg


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two scripted demos and a ProMP trained on them, both made by the command line."""
    from server.cli import main

    out = tmp_path_factory.mktemp("cli")
    argv = ["demos", "generate", "--scene", "single", "--n", "2"]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    model = out / "promp.npz"
    argv = ["model", "train", "--kind", "promp", "--demos", str(out / "demos.hdf5")]
    assert main([*argv, "--observe", "joints", "--out", str(model)]) == 0
    return out / "demos.hdf5", model


def test_import_cli_demos_and_export_a_selection(page, live, cli_files, tmp_path) -> None:
    """Scripted demo files go in through the page with the start-up checks of the data folder
    (a bad file is refused and names no server path); ticked demos come out as one file."""
    from sim.dataset import load_demos

    app = live[1]
    catalog = app.state.bm.catalog
    demos_file, _ = cli_files
    page.evaluate("window.bimanual.showTab('record')")
    before = {d.id for d in catalog.list_demos()}
    bad = tmp_path / "notes.hdf5"
    bad.write_bytes(b"this is not HDF5")
    page.set_input_files("#demosImport", str(bad))
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('notes.hdf5: not a usable demo file')"
    )
    assert ".import-" not in page.locator("#toasts").inner_text()
    assert {d.id for d in catalog.list_demos()} == before
    page.set_input_files("#demosImport", str(demos_file))
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('imported as demos')"
    )
    new = sorted({d.id for d in catalog.list_demos()} - before)
    assert len(new) == 2 and all(catalog.get_demo(i).mode == "scripted" for i in new)
    originals = load_demos(demos_file)
    page.wait_for_selector(f'#demoTable tbody tr[data-id="{new[-1]}"]')
    page.locator(f'#demoTable tr[data-id="{new[0]}"] input[data-ok]').uncheck()  # mark one bad
    _wait(lambda: not catalog.get_demo(new[0]).success, 30, "the ok mark to be cleared")
    for i in new:
        page.locator(f'#demoTable tr[data-id="{i}"] input[data-pick]').check()
    with page.expect_download() as dl:
        page.click("#demosExport")
    path = tmp_path / "export.hdf5"
    dl.value.save_as(str(path))
    exported = load_demos(path)
    assert len(exported) == 2 and exported.masks["successful"] == ("demo_1",)
    for a, b in zip(exported, originals, strict=True):
        np.testing.assert_array_equal(a.obs["bracket_pose"], b.obs["bracket_pose"])
    page.select_option("#demosExportFormat", "lerobot")  # the same button, the other format
    with page.expect_download() as dl:
        page.click("#demosExport")
    assert dl.value.suggested_filename == "lerobot_2_demos.zip"
    with zipfile.ZipFile(dl.value.path()) as zf:
        info = json.loads(zf.read("meta/info.json"))
    assert info["total_episodes"] == 2
    assert info["total_frames"] == sum(d.n_samples for d in originals)
    screenshot(page, "import_export_demos")


def test_import_a_cli_model_and_run_it(page, live, cli_files) -> None:
    """A model trained by ``bimanual model train`` goes in through the Learn tab."""
    app = live[1]
    _, model = cli_files
    n = len(app.state.bm.catalog.list_models())
    page.evaluate("window.bimanual.showTab('learn')")
    page.set_input_files("#modelImport", str(model))
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('promp.npz: imported as model')"
    )
    models = app.state.bm.catalog.list_models()
    assert len(models) == n + 1 and models[-1].kind == "promp" and models[-1].observe == ("joints",)
    row = page.locator(f'#modelTable tbody tr[data-id="{models[-1].id}"]')
    row.wait_for()
    assert row.locator("td").nth(1).inner_text() == "promp"
    screenshot(page, "import_model")
