"""Demonstration statistics on hand-made arrays."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from server.study.api import catalog_stats_loader
from server.study.demo_stats import (
    DemoStatsError,
    StatsConfig,
    demo_stats,
    find_insertion_start,
    load_bracket_path,
    log_dimensionless_jerk,
    pre_insertion_spread,
)


def _cubic(n: int = 2001, duration: float = 2.0, a: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, n)
    p = np.zeros((n, 3))
    p[:, 0] = a * t**3
    return p, t


def test_ldlj_of_a_cubic_by_hand() -> None:
    # x = a t³ on [0, T]: jerk = 6a, ∫ jerk² = 36 a² T, v_peak = 3 a T², so
    # DLJ = T³ · 36 a² T / (9 a² T⁴) = 4 and LDLJ = -ln 4.
    p, t = _cubic()
    assert log_dimensionless_jerk(p, t) == pytest.approx(-math.log(4.0), abs=5e-3)


def test_ldlj_is_dimensionless_and_detects_jerky_paths() -> None:
    p, t = _cubic()
    ref = log_dimensionless_jerk(p, t)
    assert log_dimensionless_jerk(3.0 * p, 2.0 * t) == pytest.approx(ref, abs=1e-9)
    wobble = p.copy()
    wobble[:, 1] = 0.002 * np.sin(2 * np.pi * 5 * t)
    assert log_dimensionless_jerk(wobble, t) < ref - 1.0


def test_insertion_start_by_hand() -> None:
    # descends 1 cm per sample from z = 0.20 to z = 0.10 straight above the seat
    z = np.linspace(0.20, 0.10, 11)
    p = np.column_stack([np.zeros(11), np.zeros(11), z])
    # first sample at most 3 cm above the final position: z = 0.13 at index 7
    assert find_insertion_start(p) == 7
    cfg = StatsConfig(above_m=0.055)
    assert find_insertion_start(p, config=cfg) == 5  # z = 0.15
    off = p.copy()
    off[:, 0] = 0.05  # 5 cm beside the given target: never in the zone
    with pytest.raises(DemoStatsError) as exc:
        find_insertion_start(off, target=np.array([0.0, 0.0, 0.10]))
    assert str(exc.value) == (
        "the bracket never comes within 0.03 m above and 0.02 m beside the pegs"
    )


def test_spread_window_by_hand() -> None:
    t = np.arange(10, dtype=float)  # 1 s steps
    p = np.zeros((10, 3))
    p[:, 0] = [9, 9, 9, 9, 9, 1, -1, 1, -1, 0]  # window [5, 8] s holds ±1 m only
    assert pre_insertion_spread(p, t, 8, window_s=3.0) == pytest.approx(1.0)
    p[:, 1] = [0, 0, 0, 0, 0, 2, 2, -2, -2, 0]
    assert pre_insertion_spread(p, t, 8, window_s=3.0) == pytest.approx(math.sqrt(5.0))


def test_demo_stats_combines_all() -> None:
    n = 101
    t = np.linspace(0.0, 10.0, n)
    p = np.zeros((n, 3))
    p[:, 0] = np.linspace(-0.3, 0.0, n) ** 2
    p[:, 2] = np.linspace(0.3, 0.1, n)
    st = demo_stats(p, t)
    assert st.duration_s == pytest.approx(10.0)
    assert st.n_samples == 101
    # z ≤ 0.13 first at index 85 (z = 0.3 - 0.002 k); lateral 0.3²·(15/100)² ≈ 0.002 m
    assert st.insertion_index == 85
    given = demo_stats(p, t, insertion_index=50)
    assert given.insertion_index == 50
    assert given.pre_insertion_spread_m > 0


def test_bad_arrays_have_clear_errors() -> None:
    with pytest.raises(DemoStatsError) as exc:
        demo_stats(np.zeros((10, 2)), np.arange(10.0))
    assert str(exc.value) == "bracket position must have shape (N, 3), got (10, 2)"
    with pytest.raises(DemoStatsError) as exc:
        demo_stats(np.zeros((10, 3)), np.arange(9.0))
    assert str(exc.value) == "time must have one entry per position sample (10), got 9"
    with pytest.raises(DemoStatsError) as exc:
        log_dimensionless_jerk(np.zeros((10, 3)), np.arange(10.0))
    assert str(exc.value) == "the bracket never moves: smoothness is undefined"
    with pytest.raises(DemoStatsError) as exc:
        demo_stats(np.zeros((10, 3)), np.zeros(10))
    assert str(exc.value) == "time must be strictly increasing"


def _descending_path(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 8.0, n)
    s = 10 * (t / 8) ** 3 - 15 * (t / 8) ** 4 + 6 * (t / 8) ** 5
    p = np.column_stack([0.2 * (1 - s), np.zeros(n), 0.1 + 0.2 * (1 - s)])
    return p, t


def test_catalog_loader_reads_sim_dataset_files(tmp_path: Path) -> None:
    from sim.dataset import Demo, save_demos

    p, t = _descending_path()
    n = len(t)
    f32 = np.float32
    obs = {
        "joint_pos": np.zeros((n, 6), f32),
        "joint_vel": np.zeros((n, 6), f32),
        "ft": np.zeros((n, 6), f32),
        "tcp_pose": np.zeros((n, 7), f32),
        "bracket_pose": np.column_stack([p, np.ones(n), np.zeros((n, 3))]).astype(f32),
        "ref_pose": np.zeros((n, 7), f32),
        "twist_cmd": np.zeros((n, 6), f32),
        "user_wrench": np.zeros((n, 6), f32),
        "phase": np.zeros((n, 1), f32),
        "time": t[:, None].astype(f32),
    }
    attrs = {
        "mode": "kinesthetic",
        "operator": "P01",
        "success": True,
        "action_scale": np.ones(7),
        "action_offset": np.zeros(7),
    }
    demo = Demo(obs=obs, actions=np.zeros((n, 7), f32), states=np.zeros((n, 3)), attrs=attrs)
    path = save_demos(tmp_path / "demo_0007.hdf5", [demo])
    loader = catalog_stats_loader(lambda demo_id: path)
    st = loader(7)
    expected = demo_stats(p.astype(f32).astype(float), t.astype(f32).astype(float))
    assert st.duration_s == pytest.approx(8.0, abs=1e-5)
    assert st.insertion_index == expected.insertion_index
    assert st.ldlj == pytest.approx(expected.ldlj, rel=1e-6)
    with pytest.raises(DemoStatsError) as exc:
        load_bracket_path(path, index=1)
    assert str(exc.value) == f"{path}: demo index 1 out of range (1 demos)"
