"""The session's recording: start, stop (save), discard, and the stops that happen by themselves
(``server.autostop``: the driver left, the maximum length). ``RecordingService`` samples the
``SimHost``'s world through its chunk hooks and follows the driver seat.
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING

from server.autostop import RecordingGuard
from server.frames import SessionStateError
from server.recording import demo_states, scene_attrs, store_demo
from server.storage import StorageFullError
from sim.recorder import Recorder
from sim.trim import trim_idle

if TYPE_CHECKING:
    import numpy as np

    from server.catalog import Catalog, DemoRecord
    from server.driver import DriverSeat
    from server.sim_host import SimHost
    from sim.dataset import Demo
    from sim.world import World

log = logging.getLogger("server.session")


class RecordingService:
    """Demo recording on ``host``, stored in ``catalog``; stops when ``seat`` changes hands."""

    def __init__(self, host: SimHost, *, seat: DriverSeat, catalog: Catalog | None) -> None:
        self.host = host
        self.seat = seat
        self.catalog = catalog
        self.lock = host.lock
        self.recorder = Recorder(host.world, rate_hz=host.config.record_hz)
        self.guard = RecordingGuard(host.config.max_recording_s)
        self._rec_ticks = 0
        self._unsaved: Demo | None = None  # a stopped recording whose save failed (kept)
        self._save_lock = threading.Lock()
        seat.on_change.append(self._on_seat_change)
        host.hooks.before_chunk.append(self._before_chunk)
        host.hooks.after_chunk.append(self._after_chunk)
        host.hooks.on_reset.append(self._discard_for_reset)
        host.hooks.on_world_replaced.append(self._on_world_replaced)

    def _before_chunk(self, w: World, ticks: int) -> int | None:
        """Cap the chunk at the next recording sample."""
        if not self.recorder.recording:
            return None
        every = max(1, round(self.host.config.control_hz / self.host.config.record_hz))
        return every - self._rec_ticks % every

    def _after_chunk(self, w: World, n: int) -> None:
        rec = self.recorder
        if not rec.recording:
            return
        self._rec_ticks += n
        rec.tick()
        why = self.guard.too_long(rec.duration)
        if why is None and self.guard.stop_on_success:
            why = self.guard.succeeded(w.success(), rec.duration)
        if why is not None:
            self._auto_stop_locked(why)

    def _discard_for_reset(self) -> None:
        self.recorder.discard()

    def _on_world_replaced(self, world: World) -> None:
        self.recorder.close()
        self.recorder = Recorder(world, rate_hz=self.host.config.record_hz)

    def start_recording(
        self, operator: str | None = None, *, stop_on_success: bool = False
    ) -> None:
        """Start sampling the world at ``record_hz``; ``stop_on_success``: stop and save by itself
        once the bracket stays seated and released (``server.autostop``)."""
        with self.lock:
            if self.recorder.recording:
                raise SessionStateError("already recording; stop or discard first")
            if self._unsaved is not None:
                raise SessionStateError(self._unsaved_message())
            self.recorder.start(operator=operator or "", **scene_attrs(self.host.config.scene))
            self._rec_ticks = 0
            self.guard.started(self.seat.holder, stop_on_success=stop_on_success)
            self.guard.notice = None

    def discard_recording(self) -> None:
        """Drop the current recording (or the stopped one that could not be saved)."""
        with self.lock:
            if self.recorder.discard():
                return
            if self._unsaved is not None:
                self._unsaved = None
                return
            raise SessionStateError(self._not_recording())

    def _unsaved_message(self) -> str:
        n = 0 if self._unsaved is None else self._unsaved.n_samples
        return (
            f"an unsaved recording ({n} samples) is kept in memory: POST /api/recording/stop"
            " to save it again, or POST /api/recording/discard to drop it"
        )

    def _not_recording(self) -> str:
        why, notice = self.recorder.last_discard_reason, self.guard.notice
        if notice:
            return f"not recording ({notice})"
        return "not recording" + (f" (last recording discarded: {why})" if why else "")

    def _on_seat_change(self, holder: str | None) -> None:
        """A recording whose driver leaves stops and is saved (``server.autostop``)."""
        with self.lock:
            if not self.recorder.recording:
                return
            reason = self.guard.driver_changed(holder)
            if reason is not None:
                self._auto_stop_locked(reason)

    def stop_recording(self) -> DemoRecord:
        """Stop, write the demo atomically under ``DATA/demos/`` and catalogue it.

        If the save fails (e.g. the disk is full) the demo stays in memory and the error says
        so; calling this again saves it (nothing else can be recorded until then).
        """
        if self.catalog is None:
            raise SessionStateError("this session has no catalogue to store demos in")
        with self._save_lock:
            with self.lock:
                if self._unsaved is None:
                    if not self.recorder.recording:
                        raise SessionStateError(self._not_recording())
                    if self.recorder.n_samples < 2:
                        self.recorder.discard()
                        raise SessionStateError(
                            "recording too short to store (< 2 samples); discarded"
                        )
                    self._unsaved = trim_idle(self.recorder.stop(), self.host.config.trim)
                demo = self._unsaved
            try:
                record = store_demo(self.catalog, demo)
            except StorageFullError as exc:
                raise StorageFullError(f"{exc}. {self._unsaved_message()}") from exc
            except Exception as exc:
                raise SessionStateError(
                    f"could not save the demo ({exc}); {self._unsaved_message()}"
                ) from exc
            with self.lock:
                self._unsaved = None
            return record

    def load_demo_states(self, demo_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,), qpos (N, nq)) of a catalogued demo, for replay."""
        if self.catalog is None:
            raise SessionStateError("this session has no catalogue")
        record = self.catalog.get_demo(demo_id)
        return demo_states(self.catalog.path_of(record.file), self.host.model)

    def _auto_stop_locked(self, reason: str) -> None:
        """Stop the recording (under the lock) because of ``reason``; a thread saves it."""
        rec = self.recorder
        if rec.n_samples < 2 or self.catalog is None:
            rec.discard()
            rec.last_discard_reason = reason
            self.guard.notice = f"recording discarded: {reason}"
            return
        demo = trim_idle(rec.stop(), self.host.config.trim)
        self.guard.notice = f"recording stopped: {reason}; saving it"
        log.info("recording stopped: %s", reason)
        threading.Thread(
            target=self._store_stopped, args=(demo, reason), name="bimanual-save", daemon=True
        ).start()

    def _store_stopped(self, demo: Demo, reason: str) -> None:
        assert self.catalog is not None
        try:
            record = store_demo(self.catalog, demo)
        except Exception as exc:
            log.exception("saving a stopped recording failed")
            self.guard.notice = f"recording stopped: {reason}; saving it failed: {exc}"
            return
        self.guard.notice = f"recording stopped: {reason}; saved as demo {record.id}"
