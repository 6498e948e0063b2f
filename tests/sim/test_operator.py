"""Synthetic human operators (`sim.operator`): deterministic, paced, pausing above the pegs,
driving only through the page's inputs, and recorded in the app's layout."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import h5py
import numpy as np
import pytest

from sim.bracket import bracket_layout
from sim.dataset import Demo, save_demos
from sim.generate import GenerateConfig, record_operator_demo
from sim.operator_params import (
    APP_RECORD_HZ,
    OperatorParamsError,
    draw_operator,
    operator_of,
)
from sim.operator_stats import demo_figures
from sim.teleop import PAGE_MAX_LINEAR_MPS, twist_accepted

BASE = GenerateConfig(scene="single", tolerance_mm=1.0, n=8, seed=0, operator="human",
                      operators=8, rate_hz=APP_RECORD_HZ)  # fmt: skip
LAYOUT = bracket_layout("single", 1.0)
FAST, SLOW = 6, 7
"""Operators 6 (pace 1.47) and 7 (pace 0.62) of seed 0; demo i is operator i (round-robin)."""


@cache
def demo(modality: str, index: int) -> Demo:
    d = record_operator_demo(replace(BASE, modality=modality), index)
    assert d is not None, "the world diverged"
    return d


def test_same_seed_gives_the_same_demo() -> None:
    a = demo("kinesthetic", FAST)
    b = record_operator_demo(replace(BASE, modality="kinesthetic"), FAST)
    assert b is not None and a.attrs.keys() == b.attrs.keys()
    for key in a.attrs:
        np.testing.assert_array_equal(a.attrs[key], b.attrs[key])
    for key in a.obs:
        np.testing.assert_array_equal(a.obs[key], b.obs[key])
    np.testing.assert_array_equal(a.states, b.states)


def test_operators_span_the_pace_range_and_their_demos_follow_it() -> None:
    paces = [draw_operator(0, o).pace for o in range(8)]
    assert all(0.6 <= p <= 1.6 for p in paces) and max(paces) / min(paces) > 2.0
    assert draw_operator(0, FAST).pace > 1.4
    assert draw_operator(0, SLOW).pace == min(paces)
    assert draw_operator(0, 3) == draw_operator(0, 3) != draw_operator(1, 3)
    fast = demo_figures(demo("kinesthetic", FAST), LAYOUT)
    slow = demo_figures(demo("kinesthetic", SLOW), LAYOUT)
    assert slow.approach_s / fast.approach_s > 1.8  # pace ratio 2.4; plus fixed reaction time
    assert slow.length_s > fast.length_s


def test_demos_are_shared_round_robin_or_in_blocks() -> None:
    assert [operator_of(i, n=6, operators=3, assign="round_robin") for i in range(6)] == [
        0, 1, 2, 0, 1, 2,
    ]  # fmt: skip
    assert [operator_of(i, n=6, operators=3, assign="blocks") for i in range(6)] == [
        0, 0, 1, 1, 2, 2,
    ]  # fmt: skip
    with pytest.raises(OperatorParamsError, match="operators"):
        operator_of(0, n=6, operators=0, assign="blocks")


def test_operator_pauses_aligned_above_the_pegs_then_inserts() -> None:
    d = demo("kinesthetic", SLOW)
    fig = demo_figures(d, LAYOUT)
    assert fig.pauses_s and max(fig.pauses_s) >= 0.3  # still, aligned within 3 mm, above tips
    assert d.attrs["success"] is True and d.attrs["inserted"] is True
    assert d.attrs["operator"] == f"op{SLOW}"


def test_space_mouse_commands_are_page_twists_within_its_limits() -> None:
    d = demo("space_mouse", FAST)
    assert d.attrs["mode"] == "space_mouse" and d.attrs["success"] is True
    tw = d.obs["twist_cmd"].astype(float)
    speed = draw_operator(0, FAST).speed
    assert np.abs(tw[:, :3]).max() <= speed * PAGE_MAX_LINEAR_MPS + 1e-7  # per-axis clamp
    assert np.abs(tw[:, :3]).max() > 0.5 * speed * PAGE_MAX_LINEAR_MPS  # it did move fast
    assert not tw[:, 3:].any()  # level bracket: rotation pads untouched
    assert all(twist_accepted(v) for v in tw)
    np.testing.assert_allclose(tw * 1e5, np.round(tw * 1e5), atol=1e-2)  # the page's rounding
    assert (np.abs(tw).sum(axis=1) == 0).sum() > 10  # pad released between sub-movements
    assert not d.obs["user_wrench"].any()


def test_kinesthetic_demos_drag_the_bracket_with_the_gizmo_spring() -> None:
    d = demo("kinesthetic", FAST)
    assert d.attrs["mode"] == "kinesthetic" and "mode_changes" not in d.attrs
    f = np.linalg.norm(d.obs["user_wrench"][:, :3].astype(float), axis=1)
    assert f.max() > 1.0 and f.max() <= 60.0 + 1e-4  # the drag spring's saturation
    assert not d.obs["twist_cmd"].any()
    assert f[-1] == 0.0  # let go before the release


def test_misaligned_first_contact_is_lifted_and_retried() -> None:
    # seed 0, demo 0 (operator 0) draws a misaligned first descent
    d = demo("kinesthetic", 0)
    fig = demo_figures(d, LAYOUT)
    assert fig.lifts >= 1 and d.attrs["success"] is True


def test_file_layout_equals_an_app_recording(tmp_path) -> None:
    from server.recording import scene_attrs
    from server.settings import SessionConfig
    from sim.recorder import Recorder
    from sim.scene import SceneConfig
    from sim.world import World

    scene = SceneConfig(scene="single", tolerance_mm=1.0)
    assert SessionConfig(scene=scene).record_hz == APP_RECORD_HZ
    world = World(scene)
    world.set_mode("kinesthetic")
    rec = Recorder(world, rate_hz=SessionConfig(scene=scene).record_hz)
    rec.start(operator="P01", **scene_attrs(scene))
    for _ in range(5):
        world.step(10)
        rec.tick()
    app = rec.stop()
    ours = demo("kinesthetic", FAST)
    assert set(ours.attrs) == set(app.attrs) and ours.attrs["rate_hz"] == app.attrs["rate_hz"]

    def layout(path) -> dict[str, tuple]:
        with h5py.File(path) as f:
            g = f["data/demo_0"]
            out: dict[str, tuple] = {"attrs": tuple(sorted(g.attrs))}
            g.visititems(lambda n, o: out.update({n: (o.dtype, o.shape[1:])}) if isinstance(
                o, h5py.Dataset) else None)  # fmt: skip
            return out

    save_demos(tmp_path / "app.hdf5", [app])
    save_demos(tmp_path / "ours.hdf5", [ours])
    assert layout(tmp_path / "ours.hdf5") == layout(tmp_path / "app.hdf5")


def test_cli_records_human_demos_at_the_app_rate(tmp_path, capsys) -> None:
    from server.cli import main
    from sim.dataset import load_demos

    argv = ["demos", "generate", "--operator", "human", "--modality", "kinesthetic",
            "--scene", "single", "--n", "1", "--seed", "0", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    assert "demo length: mean" in capsys.readouterr().out
    f = load_demos(tmp_path / "demos.hdf5")
    kw = f.env_args["env_kwargs"]
    assert kw["operator"] == "human" and kw["modality"] == "kinesthetic" and kw["rate_hz"] == 50.0
    assert f[0].attrs["operator"] == "op0" and f[0].attrs["rate_hz"] == APP_RECORD_HZ
    np.testing.assert_array_equal(
        f[0].obs["bracket_pose"], demo("kinesthetic", 0).obs["bracket_pose"]
    )
