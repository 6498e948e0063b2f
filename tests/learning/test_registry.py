"""Registry (train / save / load any kind) and features (demo matrices, live observations)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from learning.errors import ConfigError, DimensionNameError, ModelFileError, ShapeError
from learning.fake_demos import fake_demos
from learning.features import demo_matrix, observation_vector, parse_dim_name
from learning.policy import Policy
from learning.registry import MODEL_KINDS, load_model, train


@pytest.fixture(scope="module")
def fdemos():
    return fake_demos(8, n_arms=1, seed=2)


def test_demo_matrix_names_and_order(fdemos) -> None:
    Y, names = demo_matrix(fdemos[0][0], ["joint_pos", "ref_pose"])
    assert Y.shape[1] == 13 and names[0] == "joint_pos[0]" and names[6] == "ref_pose[0]"
    np.testing.assert_array_equal(Y[:, 6:], fdemos[0][0].obs["ref_pose"])
    with pytest.raises(DimensionNameError, match="demo: expected observation key 'tcp_pose'"):
        demo_matrix(fdemos[0][0], ["tcp_pose"])
    with pytest.raises(DimensionNameError, match="expected the form 'key\\[i\\]', got 'q3'"):
        parse_dim_name("q3")


def test_observation_vector_reads_arms_row_major() -> None:
    obs = SimpleNamespace(
        q=np.arange(12.0).reshape(2, 6), wrench=100 + np.arange(12.0).reshape(2, 6),
        bracket=np.arange(7.0),
    )  # fmt: skip
    names = ["joint_pos[7]", "ft[0]", "joint_pos[0]", "bracket_pose[6]", "ft[11]"]
    np.testing.assert_array_equal(observation_vector(obs, names), [7, 100, 0, 6, 111])
    with pytest.raises(ShapeError, match=r"observation.q: expected at least 13 values, got 12"):
        observation_vector(obs, ["joint_pos[12]"])
    with pytest.raises(DimensionNameError, match="expected a key of"):
        observation_vector(obs, ["phase[0]"])


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_train_save_load_and_act(kind: str, fdemos, tmp_path: Path) -> None:
    demos, _ = fdemos
    seen: list[float] = []
    tm = train(kind, demos[:6], observe=["joints", "ft"], progress=seen.append, seed=0)
    assert tm.kind == kind and seen[-1] == 1.0 and all(0 <= p <= 1 for p in seen)
    assert tm.observed[:6] == tuple(f"joint_pos[{i}]" for i in range(6))
    assert tm.controls == tuple(f"ref_pose[{i}]" for i in range(7))
    back = load_model(tm.save(tmp_path / kind))
    assert (back.kind, back.observed, back.controls) == (tm.kind, tm.observed, tm.controls)
    Y, _ = demo_matrix(demos[7], ["joint_pos", "ft"])
    p1, p2 = tm.make_policy(seed=1), back.make_policy(seed=1)
    assert isinstance(p1, Policy) and p1.name == kind
    for y in Y[:30]:
        o1, o2 = p1.act(y, 0.01), p2.act(y, 0.01)
    np.testing.assert_array_equal(o1.control, o2.control)
    assert o1.control.shape == (7,)


def test_observe_accepts_groups_or_demo_keys(fdemos) -> None:
    demos, _ = fdemos
    a = train("promp", demos[:4], observe=["joints"])
    b = train("promp", demos[:4], observe=["joint_pos"])
    assert a.observed == b.observed
    with pytest.raises(ConfigError, match="observe: expected groups"):
        train("promp", demos[:4], observe=["camera"])
    with pytest.raises(ConfigError, match="model kind: expected one of"):
        train("gpt", demos[:4], observe=["joints"])  # type: ignore[arg-type]


def test_load_model_rejects_foreign_and_broken_files(fdemos, tmp_path: Path) -> None:
    demos, _ = fdemos
    from learning.modelio import save_model_file

    p = save_model_file(tmp_path / "alien", kind="transformer", meta={}, arrays={})
    with pytest.raises(ModelFileError, match=f"{p}: expected a model kind of"):
        load_model(p)
    p = save_model_file(tmp_path / "noobs", kind="enbip", meta={}, arrays={})
    with pytest.raises(ModelFileError, match="expected header field 'observed'"):
        load_model(p)
    good = train("enbip", demos[:4], observe=["joints"]).save(tmp_path / "good")
    bad = tmp_path / "flipped.npz"
    raw = bytearray(good.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    bad.write_bytes(bytes(raw))
    with pytest.raises(ModelFileError, match=str(bad)):
        load_model(bad)


def test_velocity_reversion_from_the_demos_is_their_mean_duration(fdemos, tmp_path: Path) -> None:
    """τ "demos" is the mean training-demo duration, through a save and load; a number is τ in
    seconds and None (0 on the command line) constant velocity, the default with the paced
    reference (``reference_lead_s``), which a save and load keeps too."""
    demos, _ = fdemos
    tm = train("enbip", demos[:6], observe=["joints"], seed=0)
    assert tm.settings.velocity_reversion_s is None and tm.settings.reference_lead_s == 2.0
    tm = replace(tm, settings=tm.policy_settings(velocity_reversion_s="demos"))
    back = load_model(tm.save(tmp_path / "m"))
    assert back.settings == tm.settings
    mean_s = float(np.mean(tm.model.durations))  # type: ignore[union-attr]
    assert mean_s > 1.0 and np.ptp(tm.model.durations) > 0  # type: ignore[union-attr]
    for model in (tm, back):
        pol = model.make_policy(seed=0)
        assert pol.velocity_reversion_s == pytest.approx(mean_s)  # type: ignore[attr-defined]
        assert pol.pacer is not None and pol.pacer.lead_s == 2.0  # type: ignore[attr-defined]
    assert tm.make_policy(velocity_reversion_s=2.5).velocity_reversion_s == 2.5  # type: ignore[attr-defined]
    assert tm.make_policy(velocity_reversion_s=None).velocity_reversion_s is None  # type: ignore[attr-defined]
    assert tm.make_policy(reference_lead_s=None).pacer is None  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="expected a time constant \\[s\\], 'demos' or None"):
        tm.make_policy(velocity_reversion_s="demo")
