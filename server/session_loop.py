"""The session's real-time sim thread: advance the world, query the policy, record, publish.

``SimLoop`` is a mixin of ``server.session.Session``; it uses the session's world, lock,
recorder, inputs, clock and catalogue and never runs outside that class.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from server.frames import Frame, build_frame
from sim.planner import reset_world

if TYPE_CHECKING:
    import threading

    import numpy as np

    from server.autostop import RecordingGuard
    from server.catalog import Catalog, RunRecord
    from server.driver import DriverSeat
    from server.inputs import OperatorInputs
    from server.runs import PolicyRun, RunEnd
    from server.settings import SessionConfig
    from server.simloop import RealTimeClock
    from sim.recorder import Recorder
    from sim.world import World

log = logging.getLogger("server.session")


class SimLoop:
    """The sim thread's body; the attributes below are set by ``Session.__init__``."""

    config: SessionConfig
    catalog: Catalog | None
    lock: threading.Lock
    world: World
    seat: DriverSeat
    _recorder: Recorder
    _guard: RecordingGuard
    _rec_ticks: int
    _subs: list[Callable[[Frame], None]]
    _pending: deque[Callable[[World], None]]
    _inputs: OperatorInputs
    _run: PolicyRun | None
    _reset_reason: str | None
    _world_reset_flag: str | None
    _last_error: str | None
    _rng: np.random.Generator
    _clock: RealTimeClock
    _seq: int
    _stop: threading.Event
    _latest: Frame

    if TYPE_CHECKING:  # provided by server.session_recording.RecordingMixin

        def _auto_stop_locked(self, reason: str) -> None: ...

    def _store_run_end(self, run_id: int, end: RunEnd) -> RunRecord | None:
        """Write how a run ended into its catalogue row."""
        if self.catalog is None:
            return None
        return self.catalog.finish_run(
            run_id,
            end.outcome,
            success=end.success,
            duration_s=end.duration_s,
            final_phase=end.final_phase,
        )

    def _on_world_reset(self, reason: str) -> None:
        self._world_reset_flag = reason

    def _loop(self) -> None:
        cfg = self.config
        publish_every = 1.0 / cfg.publish_hz
        next_publish = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            due = self._clock.due_ticks(now)
            budget = max(1, int(cfg.control_hz * publish_every))
            if due > 0:
                try:
                    self._advance(min(due, budget))
                except Exception as exc:  # never let the sim thread die
                    log.exception("sim step failed")
                    self._last_error = f"sim error: {exc}"
                    with self.lock:
                        self.world.reset(None)
                    self._world_reset_flag = f"error: {type(exc).__name__}: {exc}"
            if now >= next_publish:
                with self.lock:
                    frame = self._publish_locked()
                self._fanout(frame)
                next_publish = max(next_publish + publish_every, now)
            self._after_reset()
            wake = min(next_publish, self._clock.next_tick_wall())
            delay = wake - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

    def _advance(self, n: int) -> None:
        cfg = self.config
        pol_every = max(1, round(cfg.control_hz / cfg.policy_hz))
        rec_every = max(1, round(cfg.control_hz / cfg.record_hz))
        rec = self._recorder
        with self.lock:
            w = self.world
            while self._pending:
                try:
                    self._pending.popleft()(w)
                except Exception as exc:
                    self._last_error = f"command failed: {exc}"
            inputs = self._inputs
            inputs.apply_twist(w, cfg)
            done = 0
            while done < n:
                chunk = n - done
                if self._run is not None:
                    k = self._clock.ticks % pol_every
                    if k == 0:
                        self._policy_tick(w, 1.0 / cfg.policy_hz)
                    chunk = min(chunk, pol_every - k)
                cap = inputs.apply_drag(w, cfg)
                if cap is not None:
                    chunk = min(chunk, cap)
                if rec.recording:
                    chunk = min(chunk, rec_every - self._rec_ticks % rec_every)
                w.step(chunk)
                self._clock.advance(chunk)
                done += chunk
                if rec.recording:
                    self._rec_ticks += chunk
                    rec.tick()
                    too_long = self._guard.too_long(rec.duration)
                    if too_long is not None:
                        self._auto_stop_locked(too_long)
                if self._world_reset_flag is not None:
                    break

    def _policy_tick(self, w: World, dt: float) -> None:
        run = self._run
        assert run is not None
        try:
            run.tick(w, dt)
            end = run.check_end(w)
        except Exception as exc:  # a failing policy ends its run, never the sim thread
            log.warning("policy run %s failed: %s", run.run_id, exc)
            self._last_error = f"policy failed: {exc}"
            end = run.end(w, f"error: {exc}")
        if end is None:
            return
        log.info("policy run %s ended: %s", run.run_id, end.outcome)
        self._run = None
        w.set_mode("idle")
        self._store_run_end(run.run_id, end)

    def _after_reset(self) -> None:
        """After a divergence reset inside ``World.step``: pick the bracket up again, keep why."""
        if self._world_reset_flag is None:  # cheap unlocked check; decided under the lock
            return
        with self.lock:
            reason, self._world_reset_flag = self._world_reset_flag, None
            if reason is None:  # an explicit reset() got there first and cleared it
                return
            log.warning("world reset itself: %s", reason)
            run, self._run = self._run, None
            end = None if run is None else run.end(self.world, f"reset: {reason}")
            self._inputs.clear()
            self._pending.clear()
            if self.config.pick_up:
                reset_world(self.world, None)
            self.world.set_mode("idle")
            self._world_reset_flag = None
            self._reset_reason = reason
            self._clock.restart(self.world.time)
        if run is not None and end is not None:
            self._store_run_end(run.run_id, end)

    def _publish_locked(self) -> Frame:
        self._seq += 1
        self._latest = self._make_frame()
        return self._latest

    def _fanout(self, frame: Frame) -> None:
        for cb in self._subs:
            try:
                cb(frame)
            except Exception:
                log.exception("frame subscriber failed")

    def _make_frame(self) -> Frame:
        run, rec = self._run, self._recorder
        return build_frame(
            self.world,
            seq=self._seq,
            driver=self.seat.holder,
            recorder=rec,
            phase=(None, None) if run is None else (run.phase_mean, run.phase_var),
            run_id=None if run is None else run.run_id,
            rtf=self._clock.rtf,
            last_reset_reason=self._reset_reason,
            last_error=self._last_error,
            rec_notice=self._guard.notice,
        )
