"""A small real-MuJoCo session for testing the 3D view without the full server.

It implements the contract's Session surface used by ``web.ui`` (model, latest, subscribe,
set_drag_target, load_demo_states) on a tiny MJCF: a table, two pegs, a two-link "arm" and a
free "bracket". Frames are real ``server.frames.Frame`` objects computed by mj_kinematics.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import mujoco
import numpy as np

from server.frames import Frame, NotDriverError, validate_pose

MJCF = """
<mujoco model="tiny">
  <worldbody>
    <light pos="0 0 3"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="table" pos="0.5 0 0.35">
      <geom type="box" size="0.4 0.4 0.35" rgba="0.55 0.4 0.3 1"/>
    </body>
    <body name="peg0" pos="0.45 0 0.74"><geom type="cylinder" size="0.01 0.04"/></body>
    <body name="peg1" pos="0.55 0 0.74"><geom type="cylinder" size="0.01 0.04"/></body>
    <body name="link1" pos="0 0 0.2">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.04" rgba="0.2 0.3 0.8 1"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.035" rgba="0.2 0.6 0.8 1"/>
      </body>
    </body>
    <body name="marker" mocap="true" pos="0.2 0.3 0.8">
      <geom type="box" size="0.03 0.03 0.03" rgba="0.9 0.1 0.1 1"/>
    </body>
    <body name="bracket" pos="0.5 0 0.9">
      <freejoint/>
      <geom type="box" size="0.12 0.05 0.01" rgba="0.9 0.6 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
"""


class FakeSession:
    """Publishes frames on demand; records every drag target it is sent."""

    MJCF_EXTRA_BODY = MJCF.replace(
        '<body name="bracket"',
        '<body name="box2" pos="0 0.5 0.5"><freejoint/>'
        '<geom type="box" size="0.05 0.05 0.05"/></body><body name="bracket"',
    )

    def __init__(self) -> None:
        self.model = mujoco.MjModel.from_xml_string(MJCF)
        self.data = mujoco.MjData(self.model)
        self.arms = ("ur5",)
        self.bracket_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "bracket")
        self.driver: str | None = None
        self.mode = "idle"
        self.drag_targets: list[tuple[str, list[float] | None]] = []
        self.demo_states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._subs: list[Callable[[Frame], None]] = []
        self._lock = threading.Lock()
        mujoco.mj_kinematics(self.model, self.data)
        self._latest = self._make_frame()

    def _make_frame(self) -> Frame:
        d = self.data
        bracket = np.concatenate([d.xpos[self.bracket_id], d.xquat[self.bracket_id]])
        tcp = np.array([[0.6, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0]])
        return Frame(
            t=float(d.time),
            mode=self.mode,
            driver=self.driver,
            recording=False,
            n_samples=0,
            rec_duration=0.0,
            phase_mean=None,
            phase_var=None,
            rtf=1.0,
            last_reset_reason=None,
            wrench=np.array([[0.0, 0.0, 10.0, 0.0, 0.0, 0.0]]),
            tcp=tcp,
            bracket=bracket,
            xpos=d.xpos.copy(),
            xquat=d.xquat.copy(),
        )

    def publish(self, *, bracket_xyz: tuple[float, float, float] | None = None) -> Frame:
        """Move the bracket (optionally), run kinematics and send a frame to subscribers."""
        if bracket_xyz is not None:
            adr = self.model.jnt_qposadr[self.model.body_jntadr[self.bracket_id]]
            self.data.qpos[adr : adr + 3] = bracket_xyz
        mujoco.mj_kinematics(self.model, self.data)
        frame = self._make_frame()
        with self._lock:
            self._latest = frame
            subs = list(self._subs)
        for cb in subs:
            cb(frame)
        return frame

    def latest(self) -> Frame:
        return self._latest

    def subscribe(self, cb: Callable[[Frame], None]) -> Callable[[], None]:
        with self._lock:
            self._subs.append(cb)

        def unsubscribe() -> None:
            with self._lock:
                if cb in self._subs:
                    self._subs.remove(cb)

        return unsubscribe

    def set_drag_target(self, client_id: str, pose: list[float] | None) -> None:
        if client_id != self.driver:
            raise NotDriverError(f"client {client_id!r} is not the driver")
        self.drag_targets.append(
            (client_id, None if pose is None else validate_pose(pose).tolist())
        )

    def load_demo_states(self, demo_id: int) -> tuple[np.ndarray, np.ndarray]:
        if demo_id not in self.demo_states:
            raise KeyError(f"no demo {demo_id}")
        return self.demo_states[demo_id]

    def load_run_states(self, run_id: int) -> tuple[np.ndarray, np.ndarray]:
        raise KeyError(f"no run {run_id}")
