"""``bimanual demos generate``: scripted Bézier demos through the admittance stack."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

import sim.generate as sim_generate
from server.cli import main
from sim.cli import GenerateConfig, generate_demos, record_scripted_demo
from sim.dataset import Demo, load_demos
from tests.sim.test_dataset import make_demo

CONFIG = GenerateConfig(scene="bimanual", tolerance_mm=1.0, n=2, seed=5, duration_s=4.0)


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, str, Path]:
    out = tmp_path_factory.mktemp("gen")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = main(
            ["demos", "generate", "--n", "2", "--seed", "5", "--tolerance", "1",
             "--duration", "4", "--out", str(out)]
        )  # fmt: skip
    return rc, stdout.getvalue(), stderr.getvalue(), out / "demos.hdf5"


def test_cli_writes_successful_demos_and_reports_the_count(generated) -> None:
    rc, out, err, path = generated
    assert rc == 0
    assert out.strip() == f"successful: 2/2 demos (2 attempts), written to {path}"
    assert re.search(r"demos: 100%.*2/2", err)  # tqdm on stderr
    f = load_demos(path)
    assert f.names == ("demo_0", "demo_1")
    assert f.masks == {"successful": ("demo_0", "demo_1")}
    assert f.env_args["env_kwargs"] == {
        "scene": "bimanual", "tolerance_mm": 1.0, "start_margin_m": 0.01, "rate_hz": 100.0,
    }  # fmt: skip
    for i, demo in enumerate(f):
        assert demo.attrs["success"] is True and demo.attrs["inserted"] is True
        assert demo.attrs["demo_index"] == i and demo.attrs["operator"] == "scripted"
        assert demo.attrs["mode"] == "scripted" and "mode_changes" not in demo.attrs
        t = demo.obs["time"][:, 0]
        assert demo.n_samples == 401
        np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-5)
        phase = demo.obs["phase"][:, 0]
        assert phase[0] == 0.0 and phase[-1] == 1.0 and np.all(np.diff(phase) >= 0)
        z = demo.obs["bracket_pose"][:, 2]
        assert z[-1] < z[0] - 0.05  # went down onto the pegs


def test_cli_without_progress_bar_prints_only_the_summary(tmp_path: Path) -> None:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(["demos", "generate", "--scene", "single", "--n", "1", "--seed", "3",
                   "--no-progress", "--out", str(tmp_path)])  # fmt: skip
    assert rc == 0 and (tmp_path / "demos.hdf5").is_file()
    assert "demos:" not in err.getvalue(), err.getvalue()


def test_demos_are_contact_rich_and_driven_through_admittance(generated) -> None:
    demo = load_demos(generated[3])[0]
    force = np.linalg.norm(demo.obs["ft"].reshape(-1, 2, 6)[:, :, :3], axis=2).max(axis=1)
    phase, grasped = demo.obs["phase"][:, 0], demo.obs["grasped"][:, 0] > 0.5
    seated_hold = (phase == 1.0) & grasped
    assert force[seated_hold].max() > 5.0 > np.median(force[phase < 0.5])  # pegs push back
    tcp = demo.obs["tcp_pose"].reshape(-1, 2, 7)[:, :, :3]
    ref = demo.obs["ref_pose"].reshape(-1, 2, 7)[:, :, :3]
    lag = np.linalg.norm(tcp - ref, axis=2).max(axis=1)
    assert lag.max() > 0.01  # compliant: the TCP lags a moving reference (ṗ_d = 0)
    assert lag[0] < 0.005  # but catches up with it (at rest after the pick-up)


def test_bezier_paths_vary_between_demos(generated) -> None:
    a, b = load_demos(generated[3])
    mid = slice(50, 200)  # the approach part of the path
    gap = np.linalg.norm(a.obs["bracket_pose"][mid, :3] - b.obs["bracket_pose"][mid, :3], axis=1)
    assert gap.max() > 0.005


def test_demo_depends_only_on_seed_and_index_not_order(generated) -> None:
    again = record_scripted_demo(CONFIG, 1)
    stored = load_demos(generated[3])[1]
    assert again is not None
    for key in stored.obs:
        np.testing.assert_array_equal(again.obs[key].astype(np.float32), stored.obs[key])
    np.testing.assert_array_equal(again.states, stored.states)


def test_workers_give_the_same_demos_as_serial_and_jitter_varies_durations() -> None:
    config = GenerateConfig(
        scene="single", tolerance_mm=5.0, n=2, seed=1, duration_s=4.0, duration_jitter=0.15
    )
    serial, n_serial = generate_demos(config, workers=1)
    parallel, n_parallel = generate_demos(config, workers=2)
    assert n_serial == n_parallel == 2
    for a, b in zip(serial, parallel, strict=True):
        assert a.obs["joint_pos"].shape[1] == 6 and a.attrs["success"] is True
        np.testing.assert_array_equal(a.obs["joint_pos"], b.obs["joint_pos"])
    lengths = [d.n_samples for d in serial]
    assert lengths[0] != lengths[1]
    assert all(4.0 * 0.85 * 100 <= n - 1 <= 4.0 * 1.15 * 100 for n in lengths)


def test_start_margin_reaches_the_scene_and_the_demo_attributes() -> None:
    config = GenerateConfig(scene="single", tolerance_mm=5.0, duration_s=3.2, start_margin_m=0.03)
    demo = record_scripted_demo(config, 0)
    assert demo is not None
    assert demo.attrs["start_margin_m"] == pytest.approx(0.03)


def test_failed_attempts_are_retried_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int, int]] = []

    def fake(config: GenerateConfig, index: int, attempt: int = 0) -> Demo | None:
        calls.append((index, attempt))
        if index == 0 and attempt == 0:
            return None  # diverged
        return make_demo(5, seed=index, success=index == 0 and attempt == 2)

    monkeypatch.setattr(sim_generate, "record_scripted_demo", fake)
    demos, attempts = generate_demos(GenerateConfig(n=2, max_attempts=3))
    assert calls == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    assert attempts == 6
    assert [d.attrs["success"] for d in demos] == [True, False]  # index 1 keeps its last failure


def test_bench_json_breakdown_adds_up(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["sim", "bench", "--json", "--scene", "single", "--repeat", "1", "--duration", "3"]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    us = result["us_per_tick"]
    parts = ("physics", "sensors", "admittance", "ik", "recorder", "other")
    assert sorted(us) == sorted((*parts, "total"))
    assert sum(us[k] for k in parts) == pytest.approx(us["total"])
    assert all(us[k] > 0 for k in parts if k != "other")
    assert result["ticks"] == 1500 and result["sim_s"] == pytest.approx(3.0)
    assert 0 < result["contact_ticks"] < result["ticks"]
    assert result["rtf_contact"] > 0 and result["rtf"] > 0
    # CPU-time figure vs the instrumented total: same tick cost within instrumentation overhead
    assert 2e-3 / result["rtf_contact"] * 1e6 == pytest.approx(us["total"], rel=0.8)
    # the ratio is the plain run's loop time per contact tick over its replayed bare mj_step
    loop_us = 2e-3 / result["rtf_contact"] * 1e6
    assert result["physics_us"] > 0
    assert result["loop_over_physics"] == pytest.approx(loop_us / result["physics_us"])
    assert result["loop_over_physics"] > 1.0  # the loop contains the physics


def test_bad_arguments(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["demos", "generate", "--n", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "expected --n, --max-attempts and --operators >= 1, got 0, 3 and 8" in err
    with pytest.raises(SystemExit) as exc:
        main(["demos", "generate", "--scene", "triple", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "invalid choice: 'triple'" in capsys.readouterr().err
    assert main(["demos", "generate", "--start-margin", "0.08", "--out", str(tmp_path)]) == 2
    assert "expected --start-margin in [0, 0.05] m, got 0.08" in capsys.readouterr().err
    args = ["demos", "generate", "--duration", "3.2", "--duration-jitter", "0.1"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--duration × (1 - --duration-jitter) = 2.88 s: expected --duration >= 3 s" in err
    assert list(tmp_path.iterdir()) == []
