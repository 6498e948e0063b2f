"""The sim host: one ``World``, one lock around it, the real-time sim thread, its clock, the
command queue and the frame subscribers. Everything else of a session (operator inputs and the
driver seat, recording, policy runs, telemetry) is a service that registers hooks here
(:class:`HostHooks`); the host imports none of them.

One batch of ticks (:meth:`SimHost.advance`, under the lock): queued commands run, the
``before_ticks`` hooks, then chunk by chunk the ``before_chunk`` hooks (each may act, and caps
the chunk's length: the next policy query, a drag step, the next recording sample), ``World.step``
and the ``after_chunk`` hooks. A divergence reset inside ``World.step`` ends the batch;
:meth:`SimHost.recover` then calls the ``on_world_reset`` hooks and picks the bracket up again.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from server.simloop import RealTimeClock
from sim.planner import reset_world

if TYPE_CHECKING:
    import mujoco

    from server.frames import Frame
    from server.settings import SessionConfig
    from sim.scene import SceneConfig
    from sim.world import World

log = logging.getLogger("server.session")

Command = Callable[["World"], None]
"""A queued command, run on the sim thread under the lock before the next ticks."""


@dataclass
class HostHooks:
    """Where services plug into the host (lists of callables, called in registration order)."""

    before_ticks: list[Callable[[World], None]] = field(default_factory=list)
    """Under the lock before each batch of ticks (after the queued commands)."""
    before_chunk: list[Callable[[World, int], int | None]] = field(default_factory=list)
    """Under the lock before each chunk, with the clock's tick count; returns the most ticks the
    chunk may have (None: no limit)."""
    after_chunk: list[Callable[[World, int], None]] = field(default_factory=list)
    """Under the lock after a chunk of n ticks was stepped."""
    on_world_reset: list[Callable[[str], None]] = field(default_factory=list)
    """Under the lock after the world reset itself (divergence), with the reason, before the
    bracket is picked up again."""
    before_reset: list[Callable[[str], None]] = field(default_factory=list)
    """Outside the lock before an explicit reset or scene change, with why."""
    on_reset: list[Callable[[], None]] = field(default_factory=list)
    """Under the lock during an explicit reset, before the world resets."""
    on_world_replaced: list[Callable[[World], None]] = field(default_factory=list)
    """Under the lock when a scene change installed a new world."""


def _default_world(scene: SceneConfig, control_hz: float) -> World:
    """The world of a session; each run's episode sets its own reference feed-forward."""
    from sim.world import World

    return World(scene, control_hz=control_hz)


class SimHost:
    """Owns the world, its lock, the sim thread, clock, command queue and subscribers."""

    def __init__(
        self,
        config: SessionConfig,
        *,
        world_factory: Callable[[SceneConfig, float], World] | None = None,
    ) -> None:
        self.config = config
        """The session's rates and limits (the scene's seed follows resets)."""
        self.lock = threading.Lock()
        """Held by everything that touches ``world``."""
        self.hooks = HostHooks()
        self.frame_factory: Callable[[], Frame] | None = None
        """Builds the published frame (under the lock); set by the telemetry service."""
        self.last_error: str | None = None
        """The latest command, sim or policy error, for the frames."""
        self.reset_reason: str | None = None
        """Why the world last reset itself, for the frames (None after an explicit reset)."""
        self._factory = world_factory or _default_world
        self.world: World = self._factory(config.scene, config.control_hz)
        self.world.on_reset.append(self._on_world_reset)
        self._flag: str | None = None  # a reset inside World.step not yet handled
        self._pending: deque[Command] = deque()
        self._subs: list[Callable[[Frame], None]] = []
        self._subs_lock = threading.Lock()
        self._clock = RealTimeClock(control_hz=config.control_hz)
        self._seq = 0
        self._latest: Frame | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        with self.lock:
            reset_world(self.world, config.scene.seed, pick_up=config.pick_up)
            self._flag = None

    # ------------------------------------------------------------------ state
    @property
    def model(self) -> mujoco.MjModel:
        """Read-only for renderers (replaced when the scene changes)."""
        return self.world.model

    @property
    def ticks(self) -> int:
        """Control ticks stepped since the clock's last restart."""
        return self._clock.ticks

    @property
    def rtf(self) -> float:
        """Real-time factor over the last ~1 s."""
        return self._clock.rtf

    @property
    def running(self) -> bool:
        """True while the sim thread runs."""
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------------ thread
    def start(self) -> None:
        """Start the real-time sim thread (idempotent)."""
        if self.running:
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

    # ------------------------------------------------------------------ frames
    def latest(self) -> Frame:
        """Most recent published frame (immutable)."""
        assert self._latest is not None, "publish_locked() before the first latest()"
        return self._latest

    def subscribe(self, cb: Callable[[Frame], None]) -> Callable[[], None]:
        """Call ``cb(frame)`` on the sim thread per publish; returns the unsubscribe function."""
        with self._subs_lock:
            self._subs = [*self._subs, cb]

        def unsubscribe() -> None:
            with self._subs_lock:
                self._subs = [s for s in self._subs if s is not cb]

        return unsubscribe

    def publish_locked(self) -> Frame:
        """Build the next frame now (caller holds the lock); subscribers get it on the loop."""
        assert self.frame_factory is not None, "no telemetry service registered"
        self._seq += 1
        self._latest = self.frame_factory()
        return self._latest

    @property
    def seq(self) -> int:
        """Sequence number of the latest frame."""
        return self._seq

    # ------------------------------------------------------------------ commands
    def enqueue(self, command: Command) -> None:
        """Run ``command(world)`` on the sim thread, under the lock, before the next ticks."""
        self._pending.append(command)

    def reset(self, seed: int | None = None) -> None:
        """Reset the world (the ``before_reset`` and ``on_reset`` hooks stop runs and discard
        recordings); without ``seed`` a fresh random start pose, whose seed becomes the
        scene's to reproduce it."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        for hook in list(self.hooks.before_reset):
            hook("reset")
        with self.lock:
            self.config = replace(self.config, scene=replace(self.config.scene, seed=int(seed)))
            for h in list(self.hooks.on_reset):
                h()
            self._pending.clear()
            reset_world(self.world, seed, pick_up=self.config.pick_up)
            self.reset_reason = None
            self._flag = None
            self._clock.restart(self.world.time)
            self.publish_locked()

    def set_scene(self, scene: SceneConfig) -> None:
        """Replace the world by one built from ``scene`` (the model may change)."""
        world = self._factory(scene, self.config.control_hz)
        reset_world(world, scene.seed, pick_up=self.config.pick_up)
        world.on_reset.append(self._on_world_reset)
        for hook in list(self.hooks.before_reset):
            hook("scene change")
        with self.lock:
            self._pending.clear()
            self.world = world
            for h in list(self.hooks.on_world_replaced):
                h(world)
            self.config = replace(self.config, scene=scene)
            self.reset_reason = None
            self._clock.restart(world.time)
            self.publish_locked()

    # ------------------------------------------------------------------ stepping
    def advance(self, n: int) -> None:
        """Step ``n`` control ticks now through the hooks (see module doc); the sim thread's
        body, and the deterministic entry of tests (no thread, no wall clock)."""
        hooks = self.hooks
        with self.lock:
            w = self.world
            while self._pending:
                try:
                    self._pending.popleft()(w)
                except Exception as exc:
                    self.last_error = f"command failed: {exc}"
            for h in hooks.before_ticks:
                h(w)
            done = 0
            while done < n:
                chunk = n - done
                for cap_hook in hooks.before_chunk:
                    cap = cap_hook(w, self._clock.ticks)
                    if cap is not None:
                        chunk = min(chunk, cap)
                w.step(chunk)
                self._clock.advance(chunk)
                done += chunk
                for after in hooks.after_chunk:
                    after(w, chunk)
                if self._flag is not None:
                    break

    def recover(self) -> None:
        """After a divergence reset inside ``World.step``: tell the hooks, pick up again."""
        if self._flag is None:  # cheap unlocked check; decided under the lock
            return
        with self.lock:
            reason, self._flag = self._flag, None
            if reason is None:  # an explicit reset() got there first and cleared it
                return
            log.warning("world reset itself: %s", reason)
            for h in list(self.hooks.on_world_reset):
                h(reason)
            self._pending.clear()
            if self.config.pick_up:
                reset_world(self.world, None)
            self.world.set_mode("idle")
            self._flag = None
            self.reset_reason = reason
            self._clock.restart(self.world.time)

    def _on_world_reset(self, reason: str) -> None:
        self._flag = reason

    def _loop(self) -> None:
        cfg = self.config
        publish_every = 1.0 / cfg.publish_hz
        next_publish = time.monotonic()
        budget = max(1, int(cfg.control_hz * publish_every))
        while not self._stop.is_set():
            now = time.monotonic()
            due = self._clock.due_ticks(now)
            if due > 0:
                try:
                    self.advance(min(due, budget))
                except Exception as exc:  # never let the sim thread die
                    log.exception("sim step failed")
                    self.last_error = f"sim error: {exc}"
                    with self.lock:
                        self.world.reset(None)
                    self._flag = f"error: {type(exc).__name__}: {exc}"
            if now >= next_publish:
                with self.lock:
                    frame = self.publish_locked()
                self._fanout(frame)
                next_publish = max(next_publish + publish_every, now)
            self.recover()
            wake = min(next_publish, self._clock.next_tick_wall())
            delay = wake - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

    def _fanout(self, frame: Frame) -> None:
        for cb in self._subs:
            try:
                cb(frame)
            except Exception:
                log.exception("frame subscriber failed")
