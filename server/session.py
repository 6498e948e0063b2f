"""The running session: one ``World``, one lock around it, a real-time sim thread, the recorder,
the running policy and the driver lock. The web layers never step the sim; they enqueue commands
and read published ``Frame``s.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from server.autostop import RecordingGuard
from server.driver import DriverSeat
from server.frames import (
    Frame,
    InvalidCommandError,
    NotDriverError,
    SessionStateError,
    validate_mode,
    validate_pose,
    validate_push,
    validate_twist,
)
from server.grip import GRIP_ACTIONS, grip_problem
from server.inputs import OperatorInputs
from server.runs import PolicyRun
from server.session_loop import SimLoop
from server.session_recording import RecordingMixin
from server.session_runs import RunsMixin
from server.settings import SessionConfig
from server.simloop import RealTimeClock
from sim.planner import reset_world
from sim.recorder import Recorder
from sim.vocabulary import PushDirection, PushTarget

if TYPE_CHECKING:
    import mujoco

    from server.catalog import Catalog
    from sim.dataset import Demo
    from sim.scene import SceneConfig
    from sim.world import World

__all__ = [
    "Frame",
    "InvalidCommandError",
    "NotDriverError",
    "Session",
    "SessionConfig",
    "SessionStateError",
]


class Session(RecordingMixin, RunsMixin, SimLoop):
    """Owns the world and its lock; see docs/architecture.md, "Server ⇄ web contract"."""

    def __init__(
        self,
        config: SessionConfig,
        *,
        catalog: Catalog | None = None,
        world_factory: Callable[[SceneConfig, float], World] | None = None,
    ) -> None:
        self.config = config
        self.catalog = catalog
        self._factory = world_factory or partial(
            _default_world, reference_feedforward=config.reference_feedforward
        )
        self.lock = threading.Lock()
        self.world: World = self._factory(config.scene, config.control_hz)
        self.world.on_reset.append(self._on_world_reset)
        self._recorder = Recorder(self.world, rate_hz=config.record_hz)
        self._rec_ticks = 0
        self._unsaved: Demo | None = None  # a stopped recording whose save failed (kept)
        self._save_lock = threading.Lock()
        self._subs: list[Callable[[Frame], None]] = []
        self._subs_lock = threading.Lock()
        self._pending: deque[Callable[[World], None]] = deque()
        self._inputs = OperatorInputs()
        self.seat = DriverSeat()
        self.on_driver_change = self.seat.on_change
        self._guard = RecordingGuard(config.max_recording_s)
        self.seat.on_change.append(self._on_seat_change)
        self._run: PolicyRun | None = None
        self._reset_reason: str | None = None
        self._world_reset_flag: str | None = None
        self._last_error: str | None = None
        self._rng = np.random.default_rng(config.seed)
        self._clock = RealTimeClock(control_hz=config.control_hz)
        self._seq = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        with self.lock:
            reset_world(self.world, config.scene.seed, pick_up=config.pick_up)
            self._world_reset_flag = None
            self._latest = self._make_frame()

    # ------------------------------------------------------------ properties
    @property
    def model(self) -> mujoco.MjModel:
        """Read-only for renderers (replaced when the scene changes)."""
        return self.world.model

    @property
    def arms(self) -> tuple[str, ...]:
        return tuple(self.world.arms)

    @property
    def driver(self) -> str | None:
        """Client id of the driver, or None."""
        return self.seat.holder

    @property
    def rtf(self) -> float:
        """Real-time factor over the last ~1 s."""
        return self._clock.rtf

    @property
    def running(self) -> bool:
        """True while the sim thread runs."""
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start the real-time sim thread (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._clock.restart(self.world.time)
        self._thread = threading.Thread(target=self._loop, name="bimanual-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the sim thread and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._thread = None

    def latest(self) -> Frame:
        """Most recent published frame (immutable)."""
        return self._latest

    def subscribe(self, cb: Callable[[Frame], None]) -> Callable[[], None]:
        """Call ``cb(frame)`` on the sim thread per publish; returns the unsubscribe function."""
        with self._subs_lock:
            self._subs = [*self._subs, cb]

        def unsubscribe() -> None:
            with self._subs_lock:
                self._subs = [s for s in self._subs if s is not cb]

        return unsubscribe

    # ---------------------------------------------------------------- driver
    def claim_driver(self, client_id: str) -> bool:
        """First claimant drives; True if ``client_id`` now drives."""
        return self.seat.claim(client_id)

    def release_driver(self, client_id: str) -> None:
        """Release the seat if ``client_id`` holds it; its twist and drag are dropped."""
        if self.seat.release(client_id):
            self._inputs.clear()

    # -------------------------------------------------------------- commands
    def set_mode(self, client_id: str, mode: str) -> None:
        """Driver selects idle / space_mouse / kinesthetic."""
        m = validate_mode(mode)
        self.seat.require(client_id)
        if self._run is not None:
            raise InvalidCommandError("a policy run is active; stop it before changing the mode")
        self._inputs.clear()
        self._pending.append(lambda w: w.set_mode(m))

    def command_twist(self, client_id: str, twist: Sequence[float]) -> None:
        """(6,) bracket-frame twist [m/s, rad/s]; held for ``twist_timeout_s``."""
        v = validate_twist(
            twist, max_linear=self.config.max_linear_mps, max_angular=self.config.max_angular_rps
        )
        self.seat.require(client_id)
        self._inputs.set_twist(v)

    def set_drag_target(self, client_id: str, pose: Sequence[float] | None) -> None:
        """Kinesthetic: spring toward ``pose`` (7,) each tick; None releases."""
        p = None if pose is None else validate_pose(pose)
        self.seat.require(client_id)
        self._inputs.set_drag(p)

    def set_gripper(self, client_id: str, action: str) -> None:
        """Driver opens (``release``) or closes (``grasp``) the grippers; a grasp only where
        the last grasp held the bracket (``server.grip``)."""
        if action not in GRIP_ACTIONS:
            raise InvalidCommandError(
                f"gripper action must be one of {', '.join(GRIP_ACTIONS)}, got {action!r}"
            )
        self.seat.require(client_id)
        if self._run is not None:
            raise InvalidCommandError("a policy run is active; stop it before using the grippers")
        with self.lock:
            problem = grip_problem(self.world, action)
        if problem is not None:
            raise InvalidCommandError(problem)
        self._pending.append(lambda w: w.grasp() if action == "grasp" else w.release())

    def push(
        self,
        target: PushTarget,
        *,
        force_n: float = 5.0,
        duration_s: float = 1.0,
        direction: PushDirection = "backwards",
    ) -> None:
        """Constant horizontal push of ``force_n`` [N] for ``duration_s`` [s] on a gripper or the
        bracket, starting at the next tick.

        ``direction`` (``sim.vocabulary.PushDirection``): ``backwards`` along the approach, from
        the pegs towards the bracket where it is when the push starts (the paper's push: the
        robot looks as if at an earlier phase); ``sideways``, that turned +90° about world z;
        ``random``, a seeded direction.
        """
        validate_push(
            target,
            force_n,
            duration_s,
            max_n=self.config.max_push_n,
            max_s=self.config.max_push_s,
            direction=direction,
        )
        ang = float(self._rng.uniform(0.0, 2.0 * np.pi)) if direction == "random" else None
        mag, dur = float(force_n), float(duration_s)

        def apply(w: World) -> None:
            f = np.zeros(3)
            f[:2] = mag * _push_xy(w, direction, ang)
            w.add_push(target, f, w.time, w.time + dur)

        self._pending.append(apply)

    def set_obstruction(self, enabled: bool) -> None:
        """Place or remove the obstruction."""
        flag = bool(enabled)
        self._pending.append(lambda w: w.set_obstruction(flag))

    def reset(self, seed: int | None = None) -> None:
        """Reset the world (stops a run and discards a recording); without ``seed`` a fresh
        random start pose, whose seed becomes the scene's (``GET /api/scene``) to reproduce it."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        self._end_run("stopped: reset")
        with self.lock:
            self.config = replace(self.config, scene=replace(self.config.scene, seed=int(seed)))
            self._recorder.discard()
            self._pending.clear()
            self._inputs.clear()
            reset_world(self.world, seed, pick_up=self.config.pick_up)
            self._reset_reason = None
            self._world_reset_flag = None
            self._clock.restart(self.world.time)
            self._publish_locked()

    def set_scene(self, scene: SceneConfig) -> None:
        """Replace the world by one built from ``scene`` (the model may change)."""
        world = self._factory(scene, self.config.control_hz)
        reset_world(world, scene.seed, pick_up=self.config.pick_up)
        world.on_reset.append(self._on_world_reset)
        self._end_run("stopped: scene change")
        with self.lock:
            self._recorder.close()
            self._pending.clear()
            self._inputs.clear()
            self.world = world
            self._recorder = Recorder(world, rate_hz=self.config.record_hz)
            self.config = replace(self.config, scene=scene)
            self._reset_reason = None
            self._clock.restart(world.time)
            self._publish_locked()


def _push_xy(world: World, direction: PushDirection, angle: float | None) -> np.ndarray:
    """Unit horizontal push direction (2,) for ``world`` now (``angle`` [rad] for random)."""
    if angle is not None:
        return np.array([np.cos(angle), np.sin(angle)])
    from sim.bracket import backwards_xy

    u = backwards_xy(world.scene.layout, world.bracket_pose()[:2])
    return u if direction == "backwards" else np.array([-u[1], u[0]])


def _default_world(scene: SceneConfig, control_hz: float, *, reference_feedforward: bool) -> World:
    from sim.world import World

    return World(scene, control_hz=control_hz, reference_feedforward=reference_feedforward)
