"""Grippers and wrist force/torque sensors, built into an arm ``MjSpec`` under the tool flange.

Each arm gets a body ``ft`` fixed to the flange carrying the sensor site ``ft_site``; MuJoCo's
``force``/``torque`` sensors at that site read the wrench the flange exerts on everything below
it (sensor housing, gripper, fingers and, through the grasp weld, the bracket share). The gripper
palm body ``gripper`` hangs under the sensor and carries the fingers and the ``tcp`` site.

Frames (all share the flange orientation; z points out of the flange, along the approach):
``ft_site`` at the flange, ``tcp`` between the fingers ``TCP_OFFSET_M`` below it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from sim.batched import index_view
from sim.robots import FLANGE_BODY, Q_FLANGE, T_FLANGE_POS, ArmKind

GripperKind = Literal["parallel", "three_finger"]

COLLIDE_ENV = 1
"""Contact bit of static environment geoms (table, fixture, pegs, obstruction)."""
COLLIDE_BRACKET = 2
"""Contact bit of bracket geoms."""
COLLIDE_GRIPPER = 4
"""Contact bit of gripper geoms."""

SENSOR_LENGTH_M = 0.03
"""Height of the F/T sensor housing between flange and palm [m]."""
PALM_HEIGHT_M = 0.03
"""Height of the gripper palm [m]."""
FINGER_LENGTH_M = 0.055
"""Finger length below the palm [m]."""
TCP_OFFSET_M = SENSOR_LENGTH_M + PALM_HEIGHT_M + 0.035
"""Distance flange → TCP along the flange z axis [m]."""
FINGER_OPEN_M = 0.0
"""Finger joint position when open (joint coordinate is the inward travel) [m]."""
FINGER_STROKE_M = 0.03
"""Maximum inward travel of each finger [m]."""


@dataclass(frozen=True, kw_only=True)
class GripperSpec:
    """Geometry/mass of one gripper type."""

    kind: GripperKind
    """Parallel jaw (UR5) or adaptive three-finger (UR10)."""
    palm_half: tuple[float, float, float]
    """Half sizes of the palm box [m]."""
    palm_mass: float
    """Palm mass [kg]."""
    finger_x: tuple[float, ...]
    """Finger positions along the palm x axis, shape (n_fingers,) [m]."""
    finger_side: tuple[int, ...]
    """Which side (+1 / −1 along palm y) each finger closes from, shape (n_fingers,)."""
    finger_half: tuple[float, float, float]
    """Half sizes of a finger box [m]."""
    finger_mass: float
    """Mass of one finger [kg]."""
    open_gap_m: float
    """Half distance palm y-axis → inner finger face when open [m]."""
    finger_kp: float
    """Finger position-servo gain [N/m]."""


GRIPPERS: dict[ArmKind, GripperSpec] = {
    "ur5": GripperSpec(
        kind="parallel",
        palm_half=(0.025, 0.05, PALM_HEIGHT_M / 2),
        palm_mass=0.6,
        finger_x=(0.0, 0.0),
        finger_side=(1, -1),
        finger_half=(0.012, 0.006, FINGER_LENGTH_M / 2),
        finger_mass=0.05,
        open_gap_m=0.035,
        finger_kp=600.0,
    ),
    "ur10": GripperSpec(
        kind="three_finger",
        palm_half=(0.045, 0.055, PALM_HEIGHT_M / 2),
        palm_mass=1.0,
        finger_x=(-0.012, 0.012, 0.0),
        finger_side=(1, 1, -1),
        finger_half=(0.007, 0.006, FINGER_LENGTH_M / 2),
        finger_mass=0.06,
        open_gap_m=0.035,
        finger_kp=600.0,
    ),
}
"""Gripper per arm kind (paper: parallel jaw on the UR5, adaptive three-finger on the UR10)."""


def add_gripper(spec: mujoco.MjSpec, arm: ArmKind) -> GripperSpec:
    """Add the F/T sensor, gripper, fingers, finger actuators and ``tcp`` site to an arm spec.

    Names created (before attach prefixes): bodies ``ft``, ``gripper``, ``finger<i>``; joints and
    actuators ``finger<i>``; sites ``ft_site``, ``tcp``; sensors ``ft_force``, ``ft_torque``.
    Returns the gripper description used.
    """
    g = GRIPPERS[arm]
    flange = spec.body(FLANGE_BODY)
    ft = flange.add_body()
    ft.name = "ft"
    ft.pos = T_FLANGE_POS[arm]
    ft.quat = Q_FLANGE
    housing = ft.add_geom()
    housing.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    housing.size = [0.035, SENSOR_LENGTH_M / 2, 0]
    housing.pos = [0, 0, SENSOR_LENGTH_M / 2]
    housing.mass = 0.25
    housing.contype = 0
    housing.conaffinity = 0
    housing.rgba = [0.2, 0.2, 0.22, 1]
    site = ft.add_site()
    site.name = "ft_site"
    site.size = [0.01, 0, 0]

    palm = ft.add_body()
    palm.name = "gripper"
    palm.pos = [0, 0, SENSOR_LENGTH_M + PALM_HEIGHT_M / 2]
    palm.gravcomp = 1.0
    palm_geom = palm.add_geom()
    palm_geom.type = mujoco.mjtGeom.mjGEOM_BOX
    palm_geom.size = list(g.palm_half)
    palm_geom.mass = g.palm_mass
    palm_geom.contype = COLLIDE_GRIPPER
    palm_geom.conaffinity = COLLIDE_ENV
    palm_geom.rgba = [0.3, 0.3, 0.35, 1]
    tcp = palm.add_site()
    tcp.name = "tcp"
    tcp.pos = [0, 0, TCP_OFFSET_M - SENSOR_LENGTH_M - PALM_HEIGHT_M / 2]
    tcp.size = [0.006, 0, 0]
    tcp.rgba = [1, 0.3, 0.1, 0.6]

    for i, (x, side) in enumerate(zip(g.finger_x, g.finger_side, strict=True)):
        finger = palm.add_body()
        finger.name = f"finger{i}"
        finger.pos = [
            x,
            side * (g.open_gap_m + g.finger_half[1]),
            PALM_HEIGHT_M / 2 + g.finger_half[2],
        ]
        finger.gravcomp = 1.0
        joint = finger.add_joint()
        joint.name = f"finger{i}"
        joint.type = mujoco.mjtJoint.mjJNT_SLIDE
        joint.axis = [0, -side, 0]
        joint.range = [FINGER_OPEN_M, FINGER_STROKE_M]
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.armature = 0.05
        joint.damping = [5.0, 0.0, 0.0]
        geom = finger.add_geom()
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(g.finger_half)
        geom.mass = g.finger_mass
        geom.contype = COLLIDE_GRIPPER
        geom.conaffinity = COLLIDE_ENV
        geom.friction = [1.5, 0.01, 0.001]
        geom.rgba = [0.15, 0.15, 0.15, 1]
        act = spec.add_actuator()
        act.name = f"finger{i}"
        act.target = f"finger{i}"
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=g.finger_kp, dampratio=1.0)
        act.ctrlrange = [FINGER_OPEN_M, FINGER_STROKE_M]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE

    force = spec.add_sensor()
    force.name = "ft_force"
    force.type = mujoco.mjtSensor.mjSENS_FORCE
    force.objtype = mujoco.mjtObj.mjOBJ_SITE
    force.objname = "ft_site"
    torque = spec.add_sensor()
    torque.name = "ft_torque"
    torque.type = mujoco.mjtSensor.mjSENS_TORQUE
    torque.objtype = mujoco.mjtObj.mjOBJ_SITE
    torque.objname = "ft_site"
    return g


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]× with [v]× u = v × u, shape (3,) → (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def engage_weld(model: mujoco.MjModel, data: mujoco.MjData, eq: int) -> None:
    """Activate weld ``eq`` holding its two bodies at their *current* relative pose."""
    b1, b2 = int(model.eq_obj1id[eq]), int(model.eq_obj2id[eq])
    pos, quat = np.zeros(3), np.zeros(4)
    neg = np.zeros(4)
    mujoco.mju_negQuat(neg, data.xquat[b1])
    mujoco.mju_mulQuat(quat, neg, data.xquat[b2])  # orientation of body2 in body1
    mujoco.mju_rotVecQuat(pos, data.xpos[b2] - data.xpos[b1], neg)  # body2 origin in body1
    model.eq_data[eq, 0:3] = 0.0  # anchor: body2's origin (body2 frame)
    model.eq_data[eq, 3:6] = pos  # ...which sits here in body1's frame
    model.eq_data[eq, 6:10] = quat
    model.eq_data[eq, 10] = 1.0  # torquescale
    model.eq_data[eq, 11] = 0.0  # relpose given explicitly, mj_setConst must not overwrite it
    data.eq_active[eq] = 1


class WristSensors:
    """Payload-compensated wrist F/T readings of all arms (arrays stacked in arm order).

    The MuJoCo sensors read what the flange exerts on the tool, in the sensor frame about the
    site. The external wrench on the tool is payload − reading, where the static payload
    (everything under the flange, plus a held bracket share) reads f = −m g, τ = c × f.
    ``ft_site``, ``tcp_site``, ``ft_body`` shape (n,), ``sensor_adr`` shape (n, 6); ``f_out``
    (n, 6), C-contiguous: the buffer ``f_tcp_w`` is written into (e.g. the admittance input).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        ft_site: np.ndarray,
        tcp_site: np.ndarray,
        ft_body: np.ndarray,
        sensor_adr: np.ndarray,
        f_out: np.ndarray | None = None,
    ) -> None:
        self.model, self.data = model, data
        self.ft_site = np.asarray(ft_site)
        self._adr = np.asarray(sensor_adr).ravel()
        n = len(self.ft_site)
        ref = mujoco.MjData(model)
        mujoco.mj_forward(model, ref)
        R = ref.site_xmat[self.ft_site].reshape(n, 3, 3)
        p_s = ref.site_xpos[self.ft_site]
        self.tool_mass = model.body_subtreemass[ft_body].copy()
        """Mass below each flange (sensor housing, gripper, fingers), shape (n,) [kg]."""
        self.tool_com_s = np.einsum("nji,nj->ni", R, ref.subtree_com[ft_body] - p_s)
        """Its centre of mass in the sensor frame, shape (n, 3) [m]."""
        r_s = np.einsum("nji,nj->ni", R, ref.site_xpos[tcp_site] - p_s)
        # S moves a sensor-frame wrench from the site to the TCP: τ_tcp = τ_site + (−r) × f.
        self._S = np.tile(np.eye(6), (n, 1, 1))
        for i in range(n):
            self._S[i, 3:, :3] = _skew(-r_s[i])
        self._site_xmat = data.site_xmat
        # Strided views of this world's buffers (no fancy-index copies in ``read``).
        self._reading = index_view(data.sensordata, self._adr.reshape(n, 6))
        R9 = index_view(data.site_xmat, self.ft_site)  # (n, 9) rows of R_ws
        self._r2 = R9[:, 6:9]  # third rows of R_ws: gravity is −9.81 r₂ in the sensor frame
        self._R_t = R9.reshape(n, 3, 3).transpose(0, 2, 1)  # R_wsᵀ
        # One product gives [S wrench_s (about the TCP); wrench_s] of all arms (``read``).
        self._w = np.zeros(12 * n)
        self.wrench_s = self._w[6 * n :].reshape(n, 6)
        """External wrench on each tool, sensor frame about the site, shape (n, 6) [N, N m], as
        of the last ``read`` (or ``set_payload``)."""
        self.f_tcp_w = np.zeros((n, 6)) if f_out is None else f_out
        """The same, world frame about the TCP (admittance input), shape (n, 6) [N, N m]."""
        self._ft23 = self.f_tcp_w.reshape(n, 2, 3)  # (a view: f_out is C-contiguous)
        # Work buffers/views for ``read``: x = [r₂, reading] per arm, both wrenches = B x for
        # all arms in one product of the block-diagonal B (12 n, 9 n) with x (9 n,).
        self._x = np.zeros((n, 9))
        self._x_flat = self._x.reshape(-1)
        self._ws23 = self.wrench_s.reshape(n, 2, 3)
        self._wt23 = self._w[: 6 * n].reshape(n, 2, 3)
        self._B_blk = np.zeros((12 * n, 9 * n))
        self.set_payload(np.zeros(n), np.zeros((n, 3)))

    def set_payload(self, extra_mass: np.ndarray, extra_com_w: np.ndarray) -> None:
        """Payload = tool + ``extra_mass`` (n,) [kg] at world points ``extra_com_w`` (n, 3) [m].

        The extra centre of mass is fixed in the sensor frame from the current pose on (a held
        bracket share). Precomputes P (n, 6, 3) with payload reading = 9.81 P r₂, r₂ = third row
        of R_ws (gravity in the sensor frame is −9.81 r₂).
        """
        n = len(self.ft_site)
        R = self._site_xmat[self.ft_site].reshape(n, 3, 3)
        p_s = self.data.site_xpos[self.ft_site]
        extra_s = np.einsum("nji,nj->ni", R, extra_com_w - p_s)
        mass = self.tool_mass + extra_mass
        com_s = (self.tool_mass[:, None] * self.tool_com_s + extra_mass[:, None] * extra_s) / mass[
            :, None
        ]
        self.payload_mass = mass
        """Compensated payload mass per arm, shape (n,) [kg]."""
        self.payload_com_s = com_s
        """Its centre of mass in the sensor frame, shape (n, 3) [m]."""
        P = np.zeros((n, 6, 3))
        for i in range(n):
            P[i, :3] = mass[i] * np.eye(3)
            P[i, 3:] = mass[i] * _skew(com_s[i])
        # wrench_s = [9.81 P | −I] x, and about the TCP S wrench_s = [9.81 S P | −S] x.
        C = np.concatenate((9.81 * P, -np.tile(np.eye(6), (n, 1, 1))), axis=2)
        B = np.concatenate((self._S @ (9.81 * P), -self._S), axis=2)
        for i in range(n):
            self._B_blk[6 * i : 6 * i + 6, 9 * i : 9 * i + 9] = B[i]
            self._B_blk[6 * (n + i) : 6 * (n + i) + 6, 9 * i : 9 * i + 9] = C[i]
        np.dot(self._B_blk, self._x_flat, self._w)  # ``wrench_s`` of the new payload

    def read(self) -> None:
        """Update ``f_tcp_w`` from the current sensor data (hot path)."""
        np.concatenate((self._r2, self._reading), axis=1, out=self._x)
        np.dot(self._B_blk, self._x_flat, self._w)  # [about the TCP; about the site], sensor frame
        np.matmul(self._wt23, self._R_t, self._ft23)  # R f, R τ

    def wrench_w(self, *, out: np.ndarray | None = None) -> np.ndarray:
        """``wrench_s`` rotated to the world frame (about the sensor site), shape (n, 6); written
        into ``out`` (n, 6), C-contiguous, if given."""
        n = len(self.ft_site)
        out = np.empty((n, 6)) if out is None else out
        np.matmul(self._ws23, self._R_t, out.reshape(n, 2, 3))
        return out

    def clear(self) -> None:
        """Zero the stored readings (after a reset)."""
        self._x[:] = 0.0  # (so ``wrench_s`` stays zero until the next ``read``)
        self.wrench_s[:] = 0.0
        self.f_tcp_w[:] = 0.0


GRASP_CLOSE_M = FINGER_STROKE_M
"""Finger joint command when closing: beyond contact, so the fingers squeeze [m]."""
FINGER_GRIP_MIN_M = 0.02
"""Fingers must have travelled at least this far for the grasp weld to engage [m]."""


class Grippers:
    """Finger commands and grasp welds of all arms (``finger_act``/``finger_qpos`` flat)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        finger_act: np.ndarray,
        finger_qpos: np.ndarray,
        weld_eq: np.ndarray,
    ) -> None:
        self.model, self.data = model, data
        self.finger_act = np.asarray(finger_act)
        self.finger_qpos = np.asarray(finger_qpos)
        self.weld_eq = np.asarray(weld_eq)
        qpos_adr = model.jnt_qposadr.tolist()
        bodies = model.jnt_bodyid[[qpos_adr.index(a) for a in self.finger_qpos]]
        self._finger_geoms = np.flatnonzero(np.isin(model.geom_bodyid, bodies))
        self._finger_contype = model.geom_contype[self._finger_geoms].copy()
        self.grasped = False
        """Whether the grasp welds hold the bracket."""

    def open(self) -> None:
        """Command all fingers open."""
        self.data.ctrl[self.finger_act] = FINGER_OPEN_M

    def close(self) -> None:
        """Command all fingers closed (squeezing)."""
        self.data.ctrl[self.finger_act] = GRASP_CLOSE_M

    def gripping(self) -> bool:
        """Whether every finger has closed at least ``FINGER_GRIP_MIN_M``."""
        return bool(np.all(self.data.qpos[self.finger_qpos] > FINGER_GRIP_MIN_M))

    def is_open(self) -> bool:
        """Whether all fingers are commanded open."""
        return bool(np.all(self.data.ctrl[self.finger_act] <= FINGER_OPEN_M + 1e-9))

    def engage(self) -> None:
        """Weld each palm to the bracket at the current relative pose.

        The weld then carries the bracket: fingers hold where they touched and stop colliding
        with it (still with the environment), which removes ~20 redundant contacts per step.
        """
        for eq in self.weld_eq:
            engage_weld(self.model, self.data, int(eq))
        self.data.ctrl[self.finger_act] = self.data.qpos[self.finger_qpos]
        self.model.geom_contype[self._finger_geoms] = 0
        self.grasped = True

    def release(self) -> None:
        """Disengage the welds, restore finger contacts and open the fingers."""
        self.data.eq_active[self.weld_eq] = 0
        self.model.geom_contype[self._finger_geoms] = self._finger_contype
        self.open()
        self.grasped = False
