"""The control loop's behaviour is unchanged by the issue-15 speed-up.

The fixture holds trajectories the loop produced before (``tests/sim/trajectory_reference.py``):
a scripted bimanual insertion with a push and 100 Hz recording, a single-arm insertion with the
reference feed-forward and a gripper push, and bimanual space-mouse then kinesthetic guidance.

Tolerance: the rewrite evaluates the same formulas with other floating-point operation orders
(batched matrix products, MuJoCo's pose routines in place of NumPy ones), which changes results
at the 1e-16 level per tick. Contact makes the dynamics sensitive to that, so differences grow
along the trajectory; ``ATOL`` bounds them far below anything the task sees (the grommet seat
tolerance is millimetres, the F/T noise floor tenths of a newton).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.trajectory_reference import EPISODES, FIXTURE, record

ATOL = {
    "qpos": 1e-6,  # [m, rad]
    "qvel": 1e-4,  # [m/s, rad/s]
    "ctrl": 1e-6,
    "cmd_pose": 1e-6,
    "ref": 1e-6,
    "q_cmd": 1e-6,
    "f_tcp": 1e-3,  # [N, N m]
    "demo_joint_pos": 1e-5,  # float32 storage
    "demo_joint_vel": 1e-4,
    "demo_ft": 1e-3,
    "demo_tcp_pose": 1e-5,  # also catches a changed quaternion sign convention
    "demo_bracket_pose": 1e-5,
    "demo_ref_pose": 1e-5,
    "demo_twist_cmd": 0,
    "demo_user_wrench": 0,
    "demo_phase": 1e-6,
    "demo_time": 1e-6,
    "demo_grasped": 0,
    "success": 0,
}
"""Absolute tolerance per recorded array (units of the array)."""


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("episode", EPISODES)
def test_trajectory_matches_reference(episode: str, reference: dict[str, np.ndarray]) -> None:
    now = record(episode)
    expected = {k.split("/", 1)[1]: v for k, v in reference.items() if k.startswith(episode)}
    assert sorted(now) == sorted(expected)
    for key, want in expected.items():
        got = now[key]
        assert got.shape == want.shape, key
        np.testing.assert_allclose(got, want, rtol=0, atol=ATOL[key], err_msg=key)
