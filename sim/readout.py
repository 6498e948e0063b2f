"""``WorldReadout``: the world's measured state read out of the MuJoCo buffers.

It holds strided views of ``MjData`` (no fancy-index copies per call) and the ordered list of
arrays an ``Observation`` is concatenated from (``sim.observation.observation_sources``); the
arrays are updated in place, so one ``observe`` is one copy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from sim.batched import index_view
from sim.observation import Observation, observation_size, observation_sources

if TYPE_CHECKING:
    from sim.grippers import WristSensors
    from sim.scene import BuiltScene


class WorldReadout:
    """Measured TCP poses, the bracket pose and observation snapshots of one scene's data.

    ``ref``, ``twist_cmd`` and ``user_wrench`` are the world's own command buffers (admittance
    references (n, 7), space-mouse twist (6,) [m/s, rad/s], kinesthetic wrench (6,) [N, N m]),
    read whenever an observation is taken.
    """

    def __init__(
        self,
        scene: BuiltScene,
        data: mujoco.MjData,
        *,
        sensors: WristSensors,
        ref: np.ndarray,
        twist_cmd: np.ndarray,
        user_wrench: np.ndarray,
    ) -> None:
        n = len(scene.arms)
        self.data = data
        self.sensors = sensors
        self._tcp_pos = index_view(data.site_xpos, scene.tcp_site)  # (n, 3) [m]
        self.tcp = np.zeros((n, 7))
        """Measured TCP poses (``measure_tcp``), shape (n, 7)."""
        self._tcp_quat_mat = [
            (self.tcp[k, 3:], data.site_xmat[i]) for k, i in enumerate(scene.tcp_site)
        ]
        self._wrench_w = np.zeros((n, 6))  # sensor-frame wrench rotated to the world frame
        self._size = observation_size(n)
        b_q = scene.bracket_qpos_adr
        self.bracket = data.qpos[b_q : b_q + 7]
        """View of the bracket's pose in ``qpos``, shape (7,)."""
        self._sources = observation_sources(
            q=index_view(data.qpos, scene.qpos_adr),  # (n, 6) [rad]
            dq=index_view(data.qvel, scene.dof_adr),  # (n, 6) [rad/s]
            wrench=sensors.wrench_s,
            tcp=self.tcp,
            ref=ref,
            wrench_w=self._wrench_w,
            bracket=self.bracket,
            twist_cmd=twist_cmd,
            user_wrench=user_wrench,
        )

    def measure_tcp(self) -> np.ndarray:
        """Measured TCP poses into ``self.tcp`` (n_arms, 7), returned."""
        self.tcp[:, :3] = self._tcp_pos
        for q, R in self._tcp_quat_mat:
            mujoco.mju_mat2Quat(q, R)  # (its sign convention: recorded demos keep it)
        return self.tcp

    def observe(self, mode: str, grasped: bool, phase_gt: float) -> Observation:
        """Snapshot of the current state (one copy of the buffers)."""
        values = np.empty(self._size)
        self.measure_tcp()
        self.sensors.wrench_w(out=self._wrench_w)
        np.concatenate(self._sources, axis=None, out=values)
        n = len(self._tcp_quat_mat)
        return Observation(values, n, self.data.time, mode, grasped, phase_gt)
