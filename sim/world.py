"""``World``: the simulated cell behind one API (docs/architecture.md).

Each control tick (500 Hz, one 2 ms physics step):
  1. read the wrist F/T sensors, remove the payload (gripper + held bracket share) and turn the
     reading into the external wrench on the tool, rotated to the world frame about the TCP;
  2. update references according to the input mode (space-mouse twist on the bracket frame,
     kinesthetic: references reset to the sensed (commanded) poses, policy/scripted: as set);
  3. run each arm's admittance controller (paper eq. 8–9) and the IK to joint targets (a full
     DLS step every ``IKParams.refresh_every`` ticks, resolved-rate J⁺ ṗ dt in between);
  4. step the physics, then check for divergence (NaN/inf, velocity blow-up) and reset if so.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import get_args

import mujoco
import numpy as np

from sim.admittance import AdmittanceController, AdmittanceParams, default_params
from sim.bracket import (
    ExternalForces,
    Push,
    all_seated,
    grommet_offsets,
    obstruction_active_pos,
    obstruction_hidden_pos,
    start_pose,
)
from sim.bracket_reference import BracketReference
from sim.divergence import DivergenceCheck
from sim.grippers import Grippers, WristSensors
from sim.ik import DifferentialIK
from sim.observation import Observation
from sim.pregrasp import nominal_pregrasp_joints, pregrasp_joints, pregrasp_tcp_poses
from sim.readout import WorldReadout
from sim.reference_ff import ReferenceFeedForward
from sim.scene import SceneConfig, build_scene
from sim.servo_lead import ServoLead
from sim.vocabulary import PushTarget
from sim.world_inputs import InputMode, WorldError, finite_array, unit_quats
from sim.wrench import KINESTHETIC_DEADBAND, deadband_wrench


class World:
    """The simulated cell: build once, ``reset`` (with pick-up), ``step``, ``observe``.

    Construction builds the scene and resets without pick-up (bracket on the table, arms above
    it); call ``reset()`` to pick it up.
    """

    def __init__(
        self,
        config: SceneConfig,
        *,
        control_hz: float = 500.0,
        admittance: dict[str, AdmittanceParams] | None = None,
        reference_feedforward: bool = False,
    ) -> None:
        self.config = config
        self.scene = build_scene(config)
        self.model: mujoco.MjModel = self.scene.model
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.arms: tuple[str, ...] = self.scene.arms
        if not 1.0 <= control_hz <= 1.0 / self.model.opt.timestep:
            raise WorldError(
                f"expected control_hz in [1, {1.0 / self.model.opt.timestep:g}], got {control_hz}"
            )
        self.n_substeps = max(1, round(1.0 / (control_hz * self.model.opt.timestep)))
        self.control_dt: float = self.n_substeps * self.model.opt.timestep
        params = {**default_params(config.scene), **(admittance or {})}
        s = self.scene
        self.ik = DifferentialIK(self.model, s.tcp_site, s.qpos_adr, s.dof_adr)
        # The admittance product also gives the resolved-rate IK step dt J⁺ ṗ (``_tick``).
        self.admittance = AdmittanceController(
            [params[a] for a in self.arms],
            self.control_dt,
            readout_rows=self.ik.J_pinv_blk.shape[0],
            readout_shape=s.qpos_adr.shape,  # the joint targets q_cmd (n_arms, 6) [rad]
        )
        self.on_reset: list[Callable[[str], None]] = []
        self.last_reset_reason: str | None = None
        self.phase_gt: float = math.nan
        self.mode: InputMode = "idle"
        self.seed: int = config.seed
        n = len(self.arms)
        self._qa = s.qpos_adr.ravel()
        self._act = s.act_ids.ravel()
        self.grippers = Grippers(
            self.model,
            self.data,
            finger_act=np.concatenate(s.finger_act_ids),
            finger_qpos=np.concatenate(s.finger_qpos_adr),
            weld_eq=s.weld_eq,
        )
        self._b_q = s.bracket_qpos_adr
        self._b_body = s.bracket_body
        self.sensors = WristSensors(
            self.model,
            self.data,
            ft_site=s.ft_site,
            tcp_site=s.tcp_site,
            ft_body=s.ft_body,
            sensor_adr=s.ft_sensor_adr,
            f_out=self.admittance.f_ext,  # the sensors write the admittance input
        )
        self.bracket_ref = BracketReference(self.admittance.ref)
        self._twist_b = np.zeros(6)
        self._ref_twists = np.zeros((n, 6))
        # ṗ_d of scripted/policy references (sim/reference_ff.py); off: the paper's ṗ_d = 0
        self._ref_ff = ReferenceFeedForward(n) if reference_feedforward else None
        self.forces = ExternalForces(
            self.data, bodies=np.array([self._b_body, *s.gripper_body]), bracket_body=self._b_body
        )
        self._obstruction = False
        self._q_nominal = nominal_pregrasp_joints(self.ik, s.layout, cache_key=config)
        self._divergence = DivergenceCheck(self.data)
        self._servo = ServoLead(self.model, self.data, s.act_ids)
        self._readout = WorldReadout(
            s,
            self.data,
            sensors=self.sensors,
            ref=self.admittance.ref,
            twist_cmd=self._twist_b,
            user_wrench=self.forces.user_wrench_w,
        )
        self._b_pose = self._readout.bracket  # view of the bracket's pose
        self._t_before = 0.0
        self._reset_state(self.seed)

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def grasped(self) -> bool:
        """Whether the grasp welds are engaged."""
        return self.grippers.grasped

    @property
    def obstruction(self) -> bool:
        """Whether the obstruction block is in place."""
        return self._obstruction

    # ------------------------------------------------------------------ reset
    def _reset_state(self, seed: int) -> None:
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        T_wb = start_pose(s.layout, self.config.start_margin_m, seed)
        d.qpos[self._b_q : self._b_q + 7] = T_wb
        T_pre = pregrasp_tcp_poses(s.layout, T_wb)
        q = pregrasp_joints(self.ik, self._q_nominal, T_pre)
        d.qpos[self._qa] = q.ravel()
        d.ctrl[self._act] = q.ravel()
        self.grippers.release()
        d.mocap_pos[s.obstruction_mocap] = (
            obstruction_active_pos(s.layout, T_wb)
            if self._obstruction
            else obstruction_hidden_pos(s.layout)
        )
        mujoco.mj_forward(m, d)
        self._ik_countdown = 0
        self.sensors.set_payload(np.zeros(len(self.arms)), np.zeros((len(self.arms), 3)))
        self.admittance.reset(self.tcp_poses())
        self.admittance.set_readout_value(q)
        self.bracket_ref.set_grasp(T_wb, T_pre)
        self._twist_b[:] = 0.0
        self.forces.clear()
        self.sensors.clear()
        if self._ref_ff is not None:
            self._ref_ff.reset()
        self.phase_gt = math.nan
        self.mode = "idle"
        self._divergence.rearm()

    def reset(
        self, seed: int | None = None, *, pick_up: Callable[[World], None] | None = None
    ) -> None:
        """Reset the cell: bracket on the table at the seeded start, grippers open, mode idle.

        ``seed`` randomises the bracket start (None keeps the current seed). ``pick_up`` is the
        caller's pick-up, run after the state reset (``sim.planner.reset_world`` passes the
        waypoint planner's ``pick_up``: grasp, lift, stop at the approach start); the reset
        listeners hear of the reset once, after it. The world itself plans nothing.
        """
        if pick_up is not None and not callable(pick_up):
            raise WorldError(
                "expected pick_up to be a callable taking the world (e.g. sim.planner.pick_up;"
                f" sim.planner.reset_world(world, seed, pick_up=True) does both), got {pick_up!r}"
            )
        if seed is not None:
            self.seed = int(seed)
        self._reset_state(self.seed)
        if pick_up is not None:
            pick_up(self)
            self.mode = "idle"
        self._announce_reset(f"reset (seed={self.seed}, pick_up={pick_up is not None})")

    def _announce_reset(self, reason: str) -> None:
        self.last_reset_reason = reason
        for cb in list(self.on_reset):
            with contextlib.suppress(Exception):  # a faulty listener must not break the sim loop
                cb(reason)

    # ------------------------------------------------------------------ measurements
    def tcp_poses(self) -> np.ndarray:
        """Measured TCP poses, shape (n_arms, 7)."""
        return self._readout.measure_tcp().copy()

    def joint_targets(self) -> np.ndarray:
        """Joint position targets sent to the servos (IK output), shape (n_arms, 6) [rad]."""
        return self.admittance.readout.copy()

    def bracket_pose(self) -> np.ndarray:
        """Bracket pose, shape (7,)."""
        pose: np.ndarray = self._b_pose.copy()
        return pose

    # ------------------------------------------------------------------ commands
    def set_mode(self, mode: InputMode) -> None:
        """Switch input mode; space-mouse and kinesthetic start from the current poses."""
        if mode not in get_args(InputMode):
            raise WorldError(f"expected mode in {get_args(InputMode)}, got {mode!r}")
        if mode == "space_mouse":
            self.bracket_ref.T_wb[:] = self.bracket_reference()
        if mode != self.mode:
            self._twist_b[:] = 0.0
            self.admittance.set_target_velocity(None)
            if self._ref_ff is not None:
                self._ref_ff.reset()
            self.forces.user_wrench_w[:] = 0.0
            self.forces.active = True
        self.mode = mode

    @property
    def reference_feedforward(self) -> bool:
        """Whether policy/scripted references' velocity is fed forward (``sim/reference_ff.py``)."""
        return self._ref_ff is not None

    def set_reference_feedforward(self, enabled: bool) -> None:
        """Turn the reference feed-forward on (fresh estimate) or off (the paper's ṗ_d = 0)."""
        if bool(enabled) != self.reference_feedforward:
            self._ref_ff = ReferenceFeedForward(len(self.arms)) if enabled else None
            self.admittance.set_target_velocity(None)

    def command_twist(self, twist_b: np.ndarray) -> None:
        """Space-mouse twist on the bracket frame, shape (6,) [m/s, rad/s]."""
        self._twist_b[:] = finite_array(twist_b, (6,), "twist")

    def apply_user_wrench(self, wrench_w: np.ndarray) -> None:
        """Kinesthetic user wrench at the bracket frame origin, world frame, (6,) [N, N m]."""
        self.forces.user_wrench_w[:] = finite_array(wrench_w, (6,), "user wrench")
        self.forces.active = True

    def set_references(self, poses: np.ndarray) -> None:
        """Admittance reference poses p_d per arm, shape (n_arms, 7)."""
        p = unit_quats(finite_array(poses, (len(self.arms), 7), "reference poses"))
        self.admittance.ref[:] = p

    def set_bracket_reference(self, pose: np.ndarray) -> None:
        """Bracket reference (7,); each arm's reference follows via its grasp transform."""
        T_wb = unit_quats(finite_array(pose, (7,), "bracket pose"))
        self.bracket_ref.set(T_wb)

    def bracket_reference(self) -> np.ndarray:
        """Bracket pose implied by the first arm's reference and grasp transform, shape (7,).

        Equals the last ``set_bracket_reference`` pose while references follow the bracket,
        and stays consistent after ``set_references`` or kinesthetic guidance.
        """
        return self.bracket_ref.implied_by_ref()

    def add_push(
        self, target: PushTarget, force_w: np.ndarray, t_start: float, t_end: float
    ) -> None:
        """Push ``target`` with a constant world force (3,) [N] during [t_start, t_end) [s]."""
        names = {"bracket": self._b_body}
        for i, a in enumerate(self.arms):
            names[f"{a}_gripper"] = int(self.scene.gripper_body[i])
        if target not in names:
            raise WorldError(f"expected push target in {sorted(names)}, got {target!r}")
        f = finite_array(force_w, (3,), "push force")
        if not t_end > t_start:
            raise WorldError(f"expected t_end > t_start, got t_start={t_start}, t_end={t_end}")
        push = Push(body=names[target], force_w=f, t_start=float(t_start), t_end=float(t_end))
        self.forces.pushes.append(push)
        self.forces.active = True

    def set_obstruction(self, enabled: bool) -> None:
        """Put (or remove) a block between the middle pegs that stops the descending bracket
        above the peg tips; enabled under a lower bracket it rises only to just below the plate."""
        L, on = self.scene.layout, bool(enabled)
        self._obstruction = on
        pos = obstruction_active_pos(L, self.bracket_pose()) if on else obstruction_hidden_pos(L)
        self.data.mocap_pos[self.scene.obstruction_mocap] = pos

    def grasp(self) -> None:
        """Close fingers and engage the grasp welds at the current relative poses."""
        self.grippers.close()
        self.grippers.engage()
        n = len(self.arms)
        T_wb = self.bracket_pose()
        self.bracket_ref.set_grasp(T_wb, self.tcp_poses())
        # Payload: each arm carries an equal share of the bracket at the bracket's CoM.
        share = np.full(n, float(self.model.body_mass[self._b_body]) / n)
        self.sensors.set_payload(share, np.tile(self.data.xipos[self._b_body], (n, 1)))

    def release(self) -> None:
        """Disengage the grasp welds and open the fingers."""
        self.grippers.release()
        self.sensors.set_payload(np.zeros(len(self.arms)), np.zeros((len(self.arms), 3)))

    # ------------------------------------------------------------------ stepping
    def _tick(self) -> None:
        """One control tick: sense, update references, admittance, IK, physics."""
        self.sensors.read()
        mode = self.mode
        if mode == "space_mouse":
            self.bracket_ref.integrate_twist(self._twist_b, self.control_dt)
            # ṗ_d = commanded twist (extension of eq. 8, sim/admittance.py): no spring lag.
            twist = self._twist_b
            if twist.any() or self.admittance.ref_vel.any():
                self.admittance.set_target_velocity(
                    self.bracket_ref.arm_twists(twist, self._ref_twists)
                )
        elif self._ref_ff is not None and mode in ("scripted", "policy"):
            v = self._ref_ff.tick(self.admittance.ref, self.data.time, self.control_dt)
            if v.any() or self.admittance.ref_vel.any():
                self.admittance.set_target_velocity(v)
        elif mode == "kinesthetic":
            # References follow the arm's sensed pose, taken as the pose the position-controlled
            # arm is commanded to (within its servo error). The measured TCP would feed the
            # servos' static sag under the bracket back through K as a slow downward drift.
            self.admittance.ref[:] = self.admittance.pose
        if self.forces.active:
            self.forces.apply(user=mode == "kinesthetic")
        f_tcp = self.sensors.f_tcp_w  # (the admittance's own input buffer)
        adm = self.admittance
        if mode == "kinesthetic":  # p_d = p: no spring; drop the compensation's residue
            measured = f_tcp.copy()
            adm.update(deadband_wrench(measured, *KINESTHETIC_DEADBAND))
            f_tcp[:] = measured  # the sensors' reading stays what they measured
        else:
            adm.update(f_tcp)
        q_cmd = adm.readout  # q + dt J⁺ ṗ: resolved rate with the last pseudo-inverse
        self._ik_countdown -= 1
        if self._ik_countdown <= 0:  # full DLS step from q instead: fresh J, drift removed
            self._ik_countdown = self.ik.params.refresh_every
            self.ik.step_unchecked(adm.readout_before, adm.pose_conj, out=q_cmd, conjugate=True)
            adm.set_readout(self.ik.J_pinv_blk)
        if adm._moving_ref:  # servo velocity feed-forward of ṗ_d (sim/servo_lead.py)
            self._servo.track(q_cmd, self.ik.J_pinv, adm.ref_vel)
        else:
            self._servo.hold(q_cmd)
        self._t_before = self.data.time
        mujoco.mj_step(self.model, self.data, self.n_substeps)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` control ticks; on divergence or an internal error, reset and stop early."""
        for _ in range(int(n)):
            try:
                self._tick()
                reason = self._divergence.reason(self._t_before)
            except Exception as exc:  # never let an exception escape the sim loop
                reason = f"error: {type(exc).__name__}: {exc} at t={self.data.time:.3f} s"
            if reason is not None:
                self._recover(reason)
                return

    def _recover(self, reason: str) -> None:
        try:
            self._reset_state(self.seed)
        except Exception as exc:
            reason = f"{reason}; reset failed: {exc}"
        self._announce_reset(reason)

    # ------------------------------------------------------------------ observation
    def observe(self) -> Observation:
        """Snapshot of the current state (one copy of the world's buffers)."""
        return self._readout.observe(self.mode, self.grippers.grasped, self.phase_gt)

    def grommet_offsets(self) -> np.ndarray:
        """Per grommet [dx, dy, plate-bottom height above the fixture], shape (n_holes, 3) [m]."""
        return grommet_offsets(self.scene.layout, self.bracket_pose())

    def inserted(self) -> bool:
        """All grommets on their pegs down to seat depth (the grasp may still hold)."""
        return all_seated(self.scene.layout, self.bracket_pose())

    def success(self) -> bool:
        """All grommets seated and all grippers released (paper's success criterion)."""
        return self.inserted() and not self.grippers.grasped and self.grippers.is_open()
