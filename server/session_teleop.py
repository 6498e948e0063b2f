"""The operator's side of a session: the driver seat and the driver's inputs (mode, twist, drag,
grippers) plus the disturbance buttons (push now or armed for the pegs, obstruction).

``TeleopService`` queues world commands on the ``SimHost`` and feeds the held twist and drag
spring to the world through the host's tick hooks. Mode and gripper changes are refused while a
policy run is active (``run_active``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from server.armed_push import ArmedPush
from server.driver import DriverSeat
from server.frames import (
    InvalidCommandError,
    validate_mode,
    validate_pose,
    validate_push,
    validate_twist,
)
from server.grip import GRIP_ACTIONS, grip_problem
from server.inputs import OperatorInputs
from sim.disturbance import PushSpec, start_push
from sim.vocabulary import PushDirection, PushTarget, PushTrigger

if TYPE_CHECKING:
    from server.sim_host import SimHost
    from sim.world import World


class TeleopService:
    """Driver seat and inputs on ``host``; ``run_active()`` tells whether a policy drives,
    ``armed`` holds the push armed for the pegs."""

    def __init__(self, host: SimHost, *, run_active: Callable[[], bool], armed: ArmedPush) -> None:
        self.host = host
        self.seat = DriverSeat()
        self.inputs = OperatorInputs()
        self._run_active = run_active
        self._rng = np.random.default_rng(host.config.seed)
        self.armed = armed
        """The push armed for the bracket's arrival over the pegs (``trigger="over_pegs"``)."""
        h = host.hooks
        h.before_ticks.append(lambda w: self.inputs.apply_twist(w, self.host.config))
        h.before_chunk.append(self._drag)
        h.on_reset.append(self.inputs.clear)
        h.on_world_reset.append(lambda _reason: self.inputs.clear())
        h.on_world_replaced.append(lambda _w: self.inputs.clear())

    def _drag(self, w: World, ticks: int) -> int | None:
        return self.inputs.apply_drag(w, self.host.config)

    @property
    def driver(self) -> str | None:
        """Client id of the driver, or None."""
        return self.seat.holder

    def claim_driver(self, client_id: str) -> bool:
        """First claimant drives; True if ``client_id`` now drives."""
        return self.seat.claim(client_id)

    def take_driver(self, client_id: str) -> None:
        """Forced claim: ``client_id`` drives now; the former driver's twist and drag go."""
        if self.seat.take(client_id) is not None:
            self.inputs.clear()

    def release_driver(self, client_id: str) -> None:
        """Release the seat if ``client_id`` holds it; its twist and drag are dropped."""
        if self.seat.release(client_id):
            self.inputs.clear()

    def set_mode(self, client_id: str, mode: str) -> None:
        """Driver selects idle / space_mouse / kinesthetic."""
        m = validate_mode(mode)
        self.seat.require(client_id)
        if self._run_active():
            raise InvalidCommandError("a policy run is active; stop it before changing the mode")
        self.inputs.clear()
        self.host.enqueue(lambda w: w.set_mode(m))

    def command_twist(self, client_id: str, twist: Sequence[float]) -> None:
        """(6,) bracket-frame twist [m/s, rad/s]; held for ``twist_timeout_s``."""
        cfg = self.host.config
        v = validate_twist(twist, max_linear=cfg.max_linear_mps, max_angular=cfg.max_angular_rps)
        self.seat.require(client_id)
        self.inputs.set_twist(v)

    def set_drag_target(self, client_id: str, pose: Sequence[float] | None) -> None:
        """Kinesthetic: spring toward ``pose`` (7,) each tick; None releases."""
        p = None if pose is None else validate_pose(pose)
        self.seat.require(client_id)
        self.inputs.set_drag(p)

    def set_gripper(self, client_id: str, action: str) -> None:
        """Driver opens (``release``) or closes (``grasp``) the grippers; a grasp only where
        the last grasp held the bracket (``server.grip``)."""
        if action not in GRIP_ACTIONS:
            raise InvalidCommandError(
                f"gripper action must be one of {', '.join(GRIP_ACTIONS)}, got {action!r}"
            )
        self.seat.require(client_id)
        if self._run_active():
            raise InvalidCommandError("a policy run is active; stop it before using the grippers")
        with self.host.lock:
            problem = grip_problem(self.host.world, action)
        if problem is not None:
            raise InvalidCommandError(problem)
        self.host.enqueue(lambda w: w.grasp() if action == "grasp" else w.release())

    def push(
        self,
        target: PushTarget,
        *,
        force_n: float = 5.0,
        duration_s: float = 1.0,
        direction: PushDirection = "backwards",
        trigger: PushTrigger = "time",
    ) -> None:
        """Constant horizontal push of ``force_n`` [N] for ``duration_s`` [s] on a gripper or the
        bracket.

        ``direction`` (``sim.disturbance.PushDirection``, the rule eval's pushes use):
        ``backwards`` along the approach, from the pegs towards the bracket where it is when the
        push starts (the paper's push); ``sideways``, that turned +90° about world z;
        ``random``, a direction drawn from the session's seeded generator.
        ``trigger``: ``time`` starts it at the next tick; ``over_pegs`` arms it
        (``server.armed_push``, replacing an armed one) to start when the bracket is over the
        pegs, as ``bimanual eval --push-trigger over_pegs`` does.
        """
        cfg = self.host.config
        validate_push(target, force_n, duration_s, max_n=cfg.max_push_n, max_s=cfg.max_push_s,
                      direction=direction, trigger=trigger)  # fmt: skip
        ang = float(self._rng.uniform(0.0, 2.0 * np.pi)) if direction == "random" else None
        mag, dur = float(force_n), float(duration_s)
        if trigger == "over_pegs":
            spec = PushSpec(target=target, magnitude_n=mag, t_start=0.0, t_end=dur,
                            direction=direction, angle_rad=ang, trigger=trigger)  # fmt: skip
            self.host.enqueue(lambda w: self.armed.arm_locked(w, spec))
            return

        def command(w: World) -> None:
            start_push(w, target, magnitude_n=mag, duration_s=dur, direction=direction,
                       angle_rad=ang)  # fmt: skip

        self.host.enqueue(command)

    def cancel_armed_push(self) -> bool:
        """Disarm the push waiting for the pegs now; True if one was armed."""
        with self.host.lock:
            return self.armed.cancel_locked()

    def set_obstruction(self, enabled: bool) -> None:
        """Place or remove the obstruction."""
        flag = bool(enabled)
        self.host.enqueue(lambda w: w.set_obstruction(flag))
