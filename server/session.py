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
    PushDirection,
    validate_mode,
    validate_pose,
    validate_push,
    validate_twist,
)
from server.grip import GRIP_ACTIONS, grip_problem
from server.inputs import OperatorInputs
from server.recording import demo_states, scene_attrs, store_demo
from server.runs import PolicyLike, PolicyRun
from server.session_loop import SimLoop
from server.settings import SessionConfig
from server.simloop import RealTimeClock
from sim.recorder import Recorder

if TYPE_CHECKING:
    import mujoco

    from server.catalog import Catalog, DemoRecord, RunRecord
    from sim.scene import SceneConfig
    from sim.world import World

__all__ = ["Frame", "InvalidCommandError", "NotDriverError", "Session", "SessionConfig"]


class SessionStateError(RuntimeError):
    """An action does not fit the session's state (e.g. stop recording while not recording)."""


class Session(SimLoop):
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
            self.world.reset(config.scene.seed, pick_up=config.pick_up)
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
        target: str,
        *,
        force_n: float = 5.0,
        duration_s: float = 1.0,
        direction: PushDirection = "backwards",
    ) -> None:
        """Constant horizontal push of ``force_n`` [N] for ``duration_s`` [s] on a gripper or the
        bracket, starting at the next tick.

        ``direction`` (``server.frames.PushDirection``): ``backwards`` along the approach, from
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
            self.world.reset(seed, pick_up=self.config.pick_up)
            self._reset_reason = None
            self._world_reset_flag = None
            self._clock.restart(self.world.time)
            self._publish_locked()

    def set_scene(self, scene: SceneConfig) -> None:
        """Replace the world by one built from ``scene`` (the model may change)."""
        world = self._factory(scene, self.config.control_hz)
        world.reset(scene.seed, pick_up=self.config.pick_up)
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

    # ------------------------------------------------------------- recording
    def start_recording(self, operator: str | None = None) -> None:
        """Start sampling the world at ``record_hz``."""
        with self.lock:
            if self._recorder.recording:
                raise SessionStateError("already recording; stop or discard first")
            self._recorder.start(operator=operator or "", **scene_attrs(self.config.scene))
            self._rec_ticks = 0
            self._guard.started(self.seat.holder)
            self._guard.notice = None

    def discard_recording(self) -> None:
        """Drop the current recording."""
        with self.lock:
            if not self._recorder.discard():
                raise SessionStateError(self._not_recording())

    def _not_recording(self) -> str:
        why, notice = self._recorder.last_discard_reason, self._guard.notice
        if notice:
            return f"not recording ({notice})"
        return "not recording" + (f" (last recording discarded: {why})" if why else "")

    def _on_seat_change(self, holder: str | None) -> None:
        """A recording whose driver leaves stops and is saved (``server.autostop``)."""
        with self.lock:
            if not self._recorder.recording:
                return
            reason = self._guard.driver_changed(holder)
            if reason is not None:
                self._auto_stop_locked(reason)

    def stop_recording(self) -> DemoRecord:
        """Stop, write the demo atomically under ``DATA/demos/`` and catalogue it."""
        if self.catalog is None:
            raise SessionStateError("this session has no catalogue to store demos in")
        with self.lock:
            if not self._recorder.recording:
                raise SessionStateError(self._not_recording())
            if self._recorder.n_samples < 2:
                self._recorder.discard()
                raise SessionStateError("recording too short to store (< 2 samples); discarded")
            demo = self._recorder.stop()
        return store_demo(self.catalog, demo)

    def load_demo_states(self, demo_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,), qpos (N, nq)) of a catalogued demo, for replay."""
        if self.catalog is None:
            raise SessionStateError("this session has no catalogue")
        record = self.catalog.get_demo(demo_id)
        return demo_states(self.catalog.path_of(record.file), self.model)

    # ------------------------------------------------------------------ runs
    def check_ready_to_run(self) -> None:
        """Raise ``SessionStateError`` unless a policy can start here: the grippers hold the
        bracket and it is not on the pegs yet (a finished run leaves it seated and released,
        and a new run would end at once as a "success")."""
        w = self.world
        if w.grasped and not w.inserted():
            return
        state = "seated on the pegs" if w.inserted() else "not held"
        grip = "closed" if w.grasped else "open"
        raise SessionStateError(
            f"a run starts with the bracket held at a start pose; the bracket is {state} and"
            f" the grippers are {grip}: press Reset (new start pose) first"
        )

    def start_run(
        self,
        policy: PolicyLike,
        *,
        run_id: int,
        model_id: int,
        observed: Sequence[str],
        timeout_s: float | None = None,
    ) -> None:
        """Hand the sim thread a policy; it is queried at ``policy_hz``. ``timeout_s`` [s]
        overrides the configured run timeout for this run."""
        settings = self.config.run
        if timeout_s is not None:
            settings = replace(settings, timeout_s=float(timeout_s))
        with self.lock:
            if self._run is not None:
                raise SessionStateError(f"run {self._run.run_id} is active; stop it first")
            self.check_ready_to_run()
            policy.reset(seed=self.config.seed)
            self._inputs.clear()
            self.world.set_mode("policy")
            self._run = PolicyRun(
                run_id=run_id,
                model_id=model_id,
                policy=policy,
                observed=tuple(observed),
                t_start=self.world.time,
                settings=settings,
            )
            self._last_error = None

    def stop_run(self) -> RunRecord | None:
        """Stop the running policy (mode back to idle); returns the closed run record."""
        return self._end_run("stopped")

    @property
    def run_id(self) -> int | None:
        """Catalogue id of the active run, or None."""
        run = self._run
        return None if run is None else run.run_id

    @property
    def run_model_id(self) -> int | None:
        """Model id of the active run, or None."""
        run = self._run
        return None if run is None else run.model_id

    def _end_run(self, outcome: str) -> RunRecord | None:
        with self.lock:
            run, self._run = self._run, None
            if run is None:
                return None
            self.world.set_mode("idle")
            end = run.end(self.world, outcome)
        return self._store_run_end(run.run_id, end)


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
