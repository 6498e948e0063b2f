"""Synthetic human operators that demonstrate the insertion through the page's input paths.

A ``HumanOperator`` steers the bracket from the approach start to the pegs as a person at the
page does: a primary minimum-jerk movement towards a hover point above the pegs (overshooting by
its habit), corrective sub-movements on what it saw ``delay_s`` ago until aligned within 2 mm,
a stop-and-align pause, a descent, on a misaligned first contact a lift and retry, then it lets
go and releases the grippers. Space-mouse mode sends page twists (``sim.teleop.page_twist`` at
the page's rate, zero once on release, held by the server's dead-man); kinesthetic mode moves
the gizmo's drag target, whose spring (``sim.teleop.drag_wrench``) pulls the bracket. It never
sets references. Model and figures: docs/operator_model.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from sim.bracket import PLATE_THICKNESS_M, all_seated, grommet_offsets
from sim.errors import SimError
from sim.ik import quat_to_mat
from sim.operator_motion import DelayedView, SubMovement, Tremor, fitts_time
from sim.operator_params import DemoDraw, ModalityProfile, OperatorParams
from sim.planner import APPROACH_LIFT_M, InsertionTiming
from sim.teleop import (
    DRAG_CHUNK_TICKS,
    PAGE_MAX_LINEAR_MPS,
    DeadManTwist,
    DragSpring,
    drag_wrench,
    page_twist,
)
from sim.vocabulary import MODALITIES, Modality

if TYPE_CHECKING:
    from sim.recorder import Recorder
    from sim.world import World

ALIGN_TOL_XY_M = 0.002
"""Aligned above the pegs: seen lateral error below this [m]."""
ALIGN_TOL_Z_M = 0.004
"""... and seen height error below this [m]."""
SETTLE_SPEED_MPS = 0.003
"""The operator judges a position once the bracket seems to move slower than this [m/s]."""
OFF_PEG_M = 0.004
"""After a stall, grommets this far (x or y) off their pegs look misaligned: lift, retry [m]."""
PRESS_M = {"space_mouse": 0.004, "kinesthetic": 0.015}
"""How far below seat depth the operator aims the descent (the hand presses) [m]."""
MAX_CORRECTIONS = 12
"""Corrective sub-movements per alignment before the operator accepts what it has."""
MAX_DESCENTS = 3
"""Descents (first + retries) before the operator gives up."""
MAX_DEMO_S = 150.0
"""A demo that has not ended by then is ended (released where it is) [s]."""
SCRIPTED = InsertionTiming.for_duration(9.0)
"""The scripted demo's timing: pace 1 moves at its mean approach and descent speeds."""


class OperatorError(SimError, RuntimeError):
    """The operator could not drive the world (e.g. an unknown modality)."""


class HumanOperator:
    """One demonstration by one synthetic person; ``run()`` drives ``world`` and ``recorder``."""

    def __init__(
        self,
        world: World,
        recorder: Recorder,
        *,
        op: OperatorParams,
        draw: DemoDraw,
        modality: Modality,
        profile: ModalityProfile,
        rng: np.random.Generator,
    ) -> None:
        if modality not in MODALITIES:
            raise OperatorError(f"expected modality space_mouse or kinesthetic, got {modality!r}")
        self.world, self.recorder, self.op, self.draw = world, recorder, op, draw
        self.modality, self.profile, self.rng = modality, profile, rng
        self.view = DelayedView(op.delay_s)
        rms = profile.tremor * op.tremor_scale
        self.tremor = Tremor(rng, op.tremor_hz, rms)
        self.held = DeadManTwist()
        self.spring = DragSpring()
        self.sm: SubMovement | None = None
        self.hand = world.bracket_pose()[:3]  # gizmo (kinesthetic) starts on the bracket
        self.pad_active = False
        self._what = "approach"
        self.drag_target: np.ndarray | None = None
        self.pauses: list[float] = []
        """Pause durations held above the pegs [s] (for the docs' figures)."""
        self.events: list[tuple[float, str]] = []
        """(sim time [s], what started): approach, correction, pause, descent, lift, finish."""
        L = world.scene.layout
        self.above = np.array([*L.fixture_xy, L.peg_tip_z_m + PLATE_THICKNESS_M / 2 + op.hover_m])
        self.seat = np.array([*L.fixture_xy, L.seated_z_m - PRESS_M[modality]])
        start_z = PLATE_THICKNESS_M / 2 + APPROACH_LIFT_M
        dz = self.above[2] - start_z
        d_nominal = np.linalg.norm([*np.subtract(L.fixture_xy, L.start_xy), dz])
        self.v_approach = float(d_nominal) / SCRIPTED.approach  # scripted mean speeds [m/s]
        self.v_descent = (self.above[2] - L.seated_z_m + 0.004) / SCRIPTED.descent
        self.view.add(world.time, world.bracket_pose())

    # ----------------------------------------------------------------- the page's input path
    def _send(self, t: float) -> None:
        """One command at the modality's rate: a page twist or a drag-target update."""
        sm = self.sm
        if self.modality == "space_mouse":
            if sm is None:
                if self.pad_active:  # let go of the pad: the page sends zero once
                    self.held.receive(np.zeros(6), t)
                self.pad_active = False
                return
            dt = 1.0 / self.profile.send_hz
            v_w = (sm.at(t + dt) - sm.at(t)) / dt
            R = quat_to_mat(self.view.pose(t)[3:])
            axes = R.T @ v_w / (self.op.speed * PAGE_MAX_LINEAR_MPS) + self.tremor(t)
            self.held.receive(page_twist(np.r_[axes, 0.0, 0.0, 0.0], self.op.speed), t)
            self.pad_active = True
        elif self.drag_target is not None:
            p = self.hand + (sm.at(t) if sm is not None else 0.0) + self.tremor(t)
            self.drag_target = np.r_[p, 1.0, 0.0, 0.0, 0.0]  # held level

    def _advance(self, seconds: float, stop: Callable[[float], bool] | None = None) -> None:
        """Act at the modality's rate for ``seconds`` [s] or until ``stop(t)``; the world steps
        in chunks of ``DRAG_CHUNK_TICKS`` with a recorder tick and a glance after each."""
        w = self.world
        t_end, next_send = w.time + seconds, w.time
        while w.time < t_end - 1e-9 and self.recorder.recording:
            t = w.time
            if t >= next_send - 1e-9:
                self._send(t)
                next_send += 1.0 / self.profile.send_hz
                if self.sm is not None and self.sm.done(t):
                    self.hand = self.hand + self.sm.d
                    self.sm = None
                if stop is not None and stop(t):
                    return
            if self.modality == "space_mouse":
                w.command_twist(self.held.current(t))
            elif self.drag_target is not None:
                w.apply_user_wrench(drag_wrench(w.bracket_pose(), self.drag_target, self.spring))
            w.step(DRAG_CHUNK_TICKS)
            self.recorder.tick()
            self.view.add(w.time, w.bracket_pose())

    def _move(self, d: np.ndarray, T: float, stop: Callable[[float], bool] | None = None) -> None:
        """One sub-movement of displacement ``d`` (3,) [m] over ``T`` [s]."""
        self.sm = SubMovement(self.world.time, T, np.asarray(d, dtype=float))
        self.events.append((self.world.time, self._what))
        self._advance(T + 1e-3, stop)
        if self.sm is not None:  # stopped early: the hand stays where it was
            self.hand = self.hand + self.sm.at(self.world.time)
            self.sm = None
        self._advance(1.0 / self.profile.send_hz)  # the release reaches the world

    def _duration(self, d: np.ndarray, v_scripted: float, factor: float = 1.0) -> float:
        """Movement time [s] of ``d`` (3,) at this demo's pace; under rate control also long
        enough that the minimum-jerk peak 1.875 D/T fits the slider's speed (about: 0.8–1.1)."""
        T = factor * self.profile.move_time_factor * float(np.linalg.norm(d)) / v_scripted
        T = max(T / self.draw.pace, 0.3)
        if self.modality == "space_mouse":
            v_cap = self.op.speed * PAGE_MAX_LINEAR_MPS * self.rng.uniform(0.8, 1.1)
            T = max(T, 1.875 * float(np.abs(d).max()) / v_cap)
        return T

    def _aim(self, e: np.ndarray, gain: float) -> np.ndarray:
        """Planned displacement for a seen error ``e`` (3,): overshoot and endpoint noise."""
        D = float(np.linalg.norm(e))
        over = 1.0 + self.op.overshoot * self.rng.uniform(0.5, 1.5)
        noise = self.rng.normal(0.0, self.op.endpoint_sd * D / np.sqrt(3.0) + 2e-4, 3)
        return gain * over * e + noise

    # ----------------------------------------------------------------- the task
    def _seen(self) -> np.ndarray:
        return self.view.pose(self.world.time)

    def _settle(self, extra_s: float = 0.0) -> None:
        """React: wait the reaction delay, then until the bracket seems still (≤ 2 s)."""
        self._advance(self.op.delay_s + extra_s)
        t0 = self.world.time
        self._advance(2.0, lambda t: t - t0 > 0.1 and self.view.speed(t) < SETTLE_SPEED_MPS)

    def approach(self) -> None:
        """Primary movement to the hover point: one 3-D movement, or (space mouse) xy then z."""
        e = self.above - self._seen()[:3]
        parts = [e * [1, 1, 0], e * [0, 0, 1]] if self.profile.sequential_axes else [e]
        self._what = "approach"
        for part in parts:
            d = self._aim(part, 1.0)
            self._move(d, self._duration(d, self.v_approach))
            self._settle()

    def align(self, target: np.ndarray) -> bool:
        """Corrective sub-movements until the seen bracket is within tolerance of ``target``."""
        a, b = self.profile.correction_time_s
        self._what = "correction"
        for _ in range(MAX_CORRECTIONS):
            self._settle()
            e = target - self._seen()[:3]
            if np.linalg.norm(e[:2]) < ALIGN_TOL_XY_M and abs(e[2]) < ALIGN_TOL_Z_M:
                return True
            d = self._aim(e, self.profile.correction_gain)
            T = fitts_time(float(np.linalg.norm(e)), ALIGN_TOL_XY_M, a, b) / self.draw.pace
            self._move(d, max(T, self._duration(d, self.v_approach, 0.0)))
        return False

    def descend(self) -> bool:
        """Straight down to seat depth; True once seen seated. Stalled (the bracket stays 8 mm
        above where the hand means it, still for 0.4 s) or stopped unseated, the operator looks:
        grommets visibly off their pegs → False (lift and retry), else it pushes deeper."""
        L = self.world.scene.layout
        z_log: list[tuple[float, float]] = []

        def stop(t: float) -> bool:
            pose = self.view.pose(t)
            z_log.append((t, float(pose[2])))
            if all_seated(L, pose):
                return True
            sm = self.sm
            meant = self.hand[2] + (sm.at(t - self.op.delay_s)[2] if sm is not None else 0.0)
            old = [z for tk, z in z_log if tk <= t - 0.4]
            return bool(pose[2] - meant > 0.008 and old and old[-1] - pose[2] < 0.001)

        def seated_or_still(t1: float) -> Callable[[float], bool]:
            return lambda t: (
                all_seated(L, self.view.pose(t))
                or (t - t1 > self.op.delay_s and self.view.speed(t) < SETTLE_SPEED_MPS)
            )

        self._what = "descent"
        for push in range(3):  # descent, then up to two deeper pushes
            z_goal = self.seat[2] - 0.005 * push
            d = np.array([0.0, 0.0, z_goal - min(self.hand[2], self._seen()[2])])
            z_log.clear()
            self._move(d, self._duration(d, self.v_descent), stop)
            self._advance(3.0, seated_or_still(self.world.time))
            seen = self._seen()
            if all_seated(L, seen):
                return True
            if np.abs(grommet_offsets(L, seen)[:, :2]).max() > OFF_PEG_M:
                return False
        return False

    def lift(self) -> None:
        """Lift off a misaligned contact to 2–4 cm above where the bracket is seen."""
        self._what = "lift"
        z_goal = self._seen()[2] + self.rng.uniform(0.02, 0.04)
        d = np.array([0.0, 0.0, z_goal - self.hand[2]])
        self._move(d, self._duration(d, self.v_descent))

    def pause(self, seconds: float) -> None:
        """Stop above the pegs and look (hand still, tremor only)."""
        t0 = self.world.time
        self.events.append((t0, "pause"))
        self._advance(seconds)
        self.pauses.append(self.world.time - t0)

    def finish(self) -> None:
        """Hold a moment, let go of the input, release the grippers and watch them open."""
        self.events.append((self.world.time, "finish"))
        self._advance(0.3)
        if self.drag_target is not None:
            self.drag_target = None
            self.world.apply_user_wrench(np.zeros(6))
        self.world.release()
        self._advance(0.8)

    def run(self) -> None:
        """The whole demonstration from the approach start."""
        t0 = self.world.time
        if self.modality == "kinesthetic":
            self.drag_target = np.r_[self.hand, 1.0, 0.0, 0.0, 0.0]  # grabs the gizmo
        self._advance(self.op.delay_s + 0.3)  # takes over
        self.approach()
        for k in range(MAX_DESCENTS):
            bias = self.draw.retry_offset_xy if (self.draw.retry and k == 0) else np.zeros(2)
            target = self.above + np.r_[bias, 0.0]
            self.align(target)
            self.pause(self.draw.pause_s if k == 0 else max(0.3, 0.5 * self.draw.pause_s))
            self.align(target)
            if self.descend() or self.world.time - t0 > MAX_DEMO_S:
                break
            self.lift()
        self.finish()
