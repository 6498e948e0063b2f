"""Demo files: robomimic layout, round trips, atomic writes, and rejection of bad files."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.dataset import (
    OBS_KEYS,
    ActionBounds,
    Demo,
    DemoFileError,
    InvalidDemoError,
    actions_to_deltas,
    load_demos,
    reference_actions,
    save_demos,
    state_qpos,
)


def make_demo(n: int = 50, *, n_arms: int = 2, seed: int = 0, success: bool = True) -> Demo:
    """A synthetic demo that follows the schema (no simulator needed)."""
    rng = np.random.default_rng(seed)
    dims = {"joint_pos": 6, "joint_vel": 6, "ft": 6, "tcp_pose": 7, "ref_pose": 7}
    obs = {k: rng.normal(size=(n, d * n_arms)).astype(np.float32) for k, d in dims.items()}
    for k, d in {"bracket_pose": 7, "twist_cmd": 6, "user_wrench": 6, "phase": 1}.items():
        obs[k] = rng.normal(size=(n, d)).astype(np.float32)
    obs["time"] = (np.arange(n) / 100.0).astype(np.float32)[:, None]
    ref = np.cumsum(rng.normal(scale=1e-3, size=(n, 7 * n_arms)), axis=0)
    obs["ref_pose"] = ref.astype(np.float32)
    actions, scale, offset = reference_actions(obs["ref_pose"])
    nq = 5
    attrs: dict[str, object] = {
        "mode": "scripted",
        "operator": "ünïcode op",
        "success": success,
        "scene": "bimanual" if n_arms == 2 else "single",
        "tolerance_mm": 1.0,
        "nq": nq,
        "action_scale": scale,
        "action_offset": offset,
        "arms": ["ur5", "ur10"][:n_arms],
        "note": "",
    }
    states = rng.normal(size=(n, 1 + 2 * nq))
    return Demo(obs=obs, actions=actions, states=states, attrs=attrs)


def assert_same_demo(a: Demo, b: Demo) -> None:
    assert set(a.obs) == set(b.obs)
    for key in a.obs:
        np.testing.assert_array_equal(a.obs[key], b.obs[key])
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.states, b.states)
    assert set(a.attrs) == set(b.attrs)
    for key, value in a.attrs.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, b.attrs[key])
        else:
            assert b.attrs[key] == value and type(b.attrs[key]) is type(value), key


def test_round_trip_many_demos_keeps_arrays_attrs_and_types(tmp_path: Path) -> None:
    demos = [make_demo(40 + i, seed=i, success=i != 1) for i in range(3)]
    path = save_demos(tmp_path / "demos.hdf5", demos, masks={"train": [0, 2]})
    loaded = load_demos(path)
    assert loaded.names == ("demo_0", "demo_1", "demo_2")
    assert len(loaded) == 3
    for a, b in zip(demos, loaded, strict=True):
        assert_same_demo(a, b)
    assert loaded.masks == {"successful": ("demo_0", "demo_2"), "train": ("demo_0", "demo_2")}
    assert loaded.subset("successful")[1] is loaded["demo_2"]
    assert loaded.env_args["env_kwargs"] == {"scene": "bimanual", "tolerance_mm": 1.0}


def test_single_arm_single_demo_file(tmp_path: Path) -> None:
    demo = make_demo(7, n_arms=1, success=False)
    loaded = load_demos(save_demos(tmp_path / "one.hdf5", [demo], env_kwargs={"scene": "single"}))
    assert loaded.masks == {"successful": ()}
    assert loaded[0].n_arms == 1 and loaded[0].actions.shape == (7, 7)
    assert_same_demo(demo, loaded[0])
    assert loaded.env_args["env_kwargs"] == {"scene": "single"}


def test_layout_is_what_robomimic_readers_expect(tmp_path: Path) -> None:
    """The accesses robomimic's get_dataset_info.py and SequenceDataset make, done by hand."""
    demos = [make_demo(30, seed=1), make_demo(20, seed=2, success=False)]
    path = save_demos(tmp_path / "d.hdf5", demos)
    with h5py.File(path, "r", swmr=True, libver="latest") as f:  # SequenceDataset's open
        assert set(f) == {"data", "mask"}
        names = list(f["data"].keys())
        order = np.argsort([int(elem[5:]) for elem in names])
        assert [names[i] for i in order] == ["demo_0", "demo_1"]
        assert int(f["data"].attrs["total"]) == 50
        env_meta = json.loads(f["data"].attrs["env_args"])
        assert isinstance(env_meta["env_name"], str) and isinstance(env_meta["type"], int)
        assert isinstance(env_meta["env_kwargs"], dict)
        assert [e.decode("utf-8") for e in np.array(f["mask/successful"])] == ["demo_0"]
        for name, demo in zip(["demo_0", "demo_1"], demos, strict=True):
            g = f[f"data/{name}"]
            n = g.attrs["num_samples"]
            assert n == demo.n_samples == g["actions"].shape[0]
            actions = g["actions"][()]
            assert actions.min() >= -1.0 and actions.max() <= 1.0
            assert g["rewards"].shape == (n,) and g["dones"].shape == (n,)
            assert g["dones"][-1] == 1.0 and g["dones"][:-1].sum() == 0
            assert g["rewards"][-1] == float(demo.attrs["success"])
            for key in OBS_KEYS:
                obs, nxt = g[f"obs/{key}"][()], g[f"next_obs/{key}"][()]
                assert obs.dtype == np.float32 and obs.ndim == 2 and obs.shape[0] == n
                np.testing.assert_array_equal(nxt[:-1], obs[1:])
                np.testing.assert_array_equal(nxt[-1], obs[-1])
            assert g["states"].dtype == np.float64


def test_actions_map_back_to_reference_deltas() -> None:
    demo = make_demo(60)
    ref = demo.obs["ref_pose"].astype(np.float64)
    deltas = actions_to_deltas(
        demo.actions, demo.attrs["action_scale"], demo.attrs["action_offset"]
    )
    np.testing.assert_allclose(deltas[:-1], np.diff(ref, axis=0), atol=1e-8)
    np.testing.assert_array_equal(deltas[-1], 0.0)


@settings(max_examples=40, deadline=None)
@given(
    step=st.floats(1e-6, 0.5),
    n=st.integers(1, 40),
    seed=st.integers(0, 2**16),
)
def test_reference_actions_stay_in_unit_box_and_invert(step: float, n: int, seed: int) -> None:
    ref = np.cumsum(np.random.default_rng(seed).normal(scale=step, size=(n, 14)), axis=0)
    actions, scale, offset = reference_actions(ref, bounds=ActionBounds())
    assert actions.dtype == np.float32 and actions.shape == (n, 14)
    assert np.all(np.abs(actions) <= 1.0)
    assert np.all(scale >= np.tile([0.01] * 3 + [0.05] * 4, 2))
    deltas = actions_to_deltas(actions, scale, offset)
    np.testing.assert_allclose(deltas[:-1], np.diff(ref, axis=0), rtol=1e-6, atol=1e-9)


def test_state_qpos_slices_after_time() -> None:
    demo = make_demo(4)
    np.testing.assert_array_equal(state_qpos(demo), demo.states[:, 1:6])


def test_invalid_demo_is_rejected_before_anything_is_written(tmp_path: Path) -> None:
    target = tmp_path / "d.hdf5"
    good = make_demo(10)
    save_demos(target, [good])
    before = target.read_bytes()
    bad = make_demo(10)
    bad.actions[3, 2] = 1.5
    with pytest.raises(InvalidDemoError, match=r"demo 1: actions must be finite and within"):
        save_demos(target, [good, bad])
    bad = make_demo(10)
    bad.obs["ft"] = bad.obs["ft"].astype(np.float64)
    with pytest.raises(InvalidDemoError, match=r"obs/ft must be float32, got float64"):
        save_demos(target, [bad])
    bad = make_demo(10)
    del bad.obs["phase"]
    with pytest.raises(InvalidDemoError, match=r"obs is missing keys \['phase'\]"):
        bad.validate()
    bad = make_demo(10)
    bad.attrs["success"] = "yes"
    with pytest.raises(InvalidDemoError, match=r"attr 'success' must be bool, got 'yes'"):
        save_demos(target, [bad])
    with pytest.raises(InvalidDemoError, match="at least one demo, got 0"):
        save_demos(target, [])
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.hdf5"]  # no temp files left


def test_save_replaces_the_file_atomically(tmp_path: Path) -> None:
    target = tmp_path / "d.hdf5"
    save_demos(target, [make_demo(10, seed=1)])
    inode_old = os.stat(target).st_ino
    save_demos(target, [make_demo(12, seed=2)])
    assert os.stat(target).st_ino != inode_old  # a new file renamed over, not rewritten in place
    assert load_demos(target)[0].n_samples == 12
    umask = os.umask(0o022)
    os.umask(umask)
    assert os.stat(target).st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


@pytest.fixture(scope="module")
def real_file(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("real") / "d.hdf5"
    save_demos(path, [make_demo(80, seed=3), make_demo(60, seed=4)])
    return path.read_bytes()


def test_truncated_files_raise_demo_file_error_naming_the_file(
    tmp_path: Path, real_file: bytes
) -> None:
    original = load_demos(_write(tmp_path / "ok.hdf5", real_file))
    for frac in (0.0, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99):
        path = _write(tmp_path / f"cut{frac}.hdf5", real_file[: int(len(real_file) * frac)])
        with pytest.raises(DemoFileError, match=re.escape(str(path))):
            load_demos(path)
    assert len(original) == 2


def test_flipped_bytes_never_load_silently_wrong(tmp_path: Path, real_file: bytes) -> None:
    reference = load_demos(_write(tmp_path / "ok.hdf5", real_file))
    rng = np.random.default_rng(0)
    offsets = rng.choice(len(real_file), size=120, replace=False)
    detected = 0
    for i, offset in enumerate(sorted(offsets)):
        corrupt = bytearray(real_file)
        corrupt[offset] ^= 0xFF
        path = _write(tmp_path / f"flip{i}.hdf5", bytes(corrupt))
        try:
            loaded = load_demos(path)
        except DemoFileError as exc:
            assert str(path) in str(exc)
            detected += 1
            continue
        for a, b in zip(reference, loaded, strict=True):  # undetected flips must be harmless
            assert_same_demo(a, b)
    print(f"detected {detected}/{len(offsets)} flips")
    assert detected > 60  # most bytes are checksummed data or metadata


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


def _edit(tmp_path: Path, real_file: bytes, edit) -> Path:
    path = _write(tmp_path / "edited.hdf5", real_file)
    with h5py.File(path, "a") as f:
        edit(f)
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda f: f.__delitem__("data/demo_1/obs/ft"),
            r"data/demo_1: obs is missing keys \['ft'\]",
        ),
        (lambda f: f.__delitem__("data/demo_0/actions"), r"missing dataset 'data/demo_0/actions'"),
        (lambda f: f.__delitem__("data/demo_0/next_obs"), r"missing group 'data/demo_0/next_obs'"),
        (lambda f: f.__delitem__("mask"), r"missing dataset 'mask/successful'"),
        (lambda f: f.__delitem__("data"), r"missing group 'data'"),
        (lambda f: f["data"].attrs.__delitem__("env_args"), r"env_args'\] missing or not JSON"),
        (lambda f: f["data"].attrs.__setitem__("env_args", "{}"), r"env_args must hold env_name"),
        (lambda f: f["data"].attrs.__setitem__("total", 3), r"'total'\] is 3, the demos hold 140"),
        (lambda f: f["data"].create_group("extra"), r"unexpected member 'data/extra'"),
        (lambda f: f["data/demo_0"].attrs.__delitem__("success"), r"attr 'success' must be bool"),
        (
            lambda f: _replace(f, "data/demo_0/obs/time", np.ones((80, 1), np.float32)),
            r"obs/time must be finite and strictly increasing",
        ),
        (
            lambda f: _replace(f, "data/demo_1/obs/ft", np.zeros((60, 12), np.float64)),
            r"data/demo_1: obs/ft must be float32, got float64",
        ),
        (
            lambda f: _replace(f, "data/demo_1/obs/tcp_pose", np.zeros((60, 13), np.float32)),
            r"obs/tcp_pose must have shape \(60, 14\), got \(60, 13\)",
        ),
        (
            lambda f: _replace(f, "data/demo_0/actions", np.full((80, 14), 2.0, np.float32)),
            r"actions must be finite and within \[-1, 1\]",
        ),
        (
            lambda f: _replace(f, "data/demo_0/states", np.zeros((79, 11))),
            r"states must be float64 shape \(80, S\), got float64 shape \(79, 11\)",
        ),
        (
            lambda f: _replace(f, "data/demo_0/rewards", np.zeros(3)),
            r"data/demo_0/rewards must have shape \(80,\)",
        ),
        (
            lambda f: _replace(f, "mask/successful", np.array([b"demo_7"])),
            r"mask/successful names unknown demos \['demo_7'\]",
        ),
    ],
)
def test_wrong_schema_raises_demo_file_error(
    tmp_path: Path, real_file: bytes, edit, message: str
) -> None:
    path = _edit(tmp_path, real_file, edit)
    with pytest.raises(DemoFileError, match=re.escape(str(path)) + ": .*" + message):
        load_demos(path)


def _replace(f: h5py.File, key: str, value: np.ndarray) -> None:
    del f[key]
    f[key] = value


def test_missing_and_non_hdf5_files(tmp_path: Path) -> None:
    with pytest.raises(DemoFileError, match=r"nope\.hdf5: no such file"):
        load_demos(tmp_path / "nope.hdf5")
    path = _write(tmp_path / "text.hdf5", b"not an hdf5 file at all")
    with pytest.raises(DemoFileError, match=r"text\.hdf5: not a readable HDF5 file"):
        load_demos(path)


def test_dataset_module_does_not_import_mujoco() -> None:
    code = "import sys, sim.dataset; print('mujoco' in sys.modules, 'h5py' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.split() == ["False", "True"]
