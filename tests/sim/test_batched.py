"""Strided index views and the free-joint pose space (sim/batched.py)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.batched import CONJ, SIGN_ROT, IndexLayoutError, PoseSpace, index_view
from sim.ik import pose_error, quat_exp, quat_mul


def test_index_view_equals_fancy_indexing_and_writes_through() -> None:
    a = np.arange(17.0)
    idx = np.array([[0, 1, 2, 3, 4, 5], [8, 9, 10, 11, 12, 13]])
    v = index_view(a, idx)
    np.testing.assert_array_equal(v, a[idx])
    v[1, 0] = -1.0
    assert a[8] == -1.0
    rows = np.arange(30.0).reshape(10, 3)
    np.testing.assert_array_equal(index_view(rows, np.array([1, 4, 7])), rows[[1, 4, 7]])
    np.testing.assert_array_equal(index_view(rows, np.array([2])), rows[[2]])


@pytest.mark.parametrize(
    "idx", [np.array([1, 5, 6]), np.array([[0, 1], [3, 5]]), np.array([4, 2]), np.array([8, 9])]
)
def test_index_view_refuses_what_no_view_can_be(idx: np.ndarray) -> None:
    with pytest.raises(IndexLayoutError, match="affine grid of indices below 9"):
        index_view(np.zeros(9), idx)


def _random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    T = np.empty((n, 7))
    T[:, :3] = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    T[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return T


def test_pose_space_difference_is_the_world_frame_error_with_rotation_negated() -> None:
    rng = np.random.default_rng(0)
    T, T_t = _random_poses(rng, 3), _random_poses(rng, 3)
    out = np.empty(18)
    PoseSpace(3).difference(out, (T * CONJ).ravel(), (T_t * CONJ).ravel())
    np.testing.assert_allclose(out.reshape(3, 6), pose_error(T_t, T) * SIGN_ROT, atol=1e-12)


def test_pose_space_integrates_world_frame_angular_velocity() -> None:
    rng = np.random.default_rng(1)
    T = _random_poses(rng, 2)
    twist = rng.normal(size=(2, 6))
    dt = 0.01
    T_c = (T * CONJ).ravel()
    PoseSpace(2).integrate(T_c, (twist * SIGN_ROT).ravel(), dt)
    got = T_c.reshape(2, 7) * CONJ
    np.testing.assert_allclose(got[:, :3], T[:, :3] + dt * twist[:, :3], atol=1e-15)
    want_q = quat_mul(quat_exp(dt * twist[:, 3:]), T[:, 3:])  # q ← exp(dt ω) q
    np.testing.assert_allclose(got[:, 3:], want_q, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(got[:, 3:], axis=1), 1.0, atol=1e-15)
