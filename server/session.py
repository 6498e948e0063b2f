"""The running session: a ``SimHost`` (world, lock, sim thread, clock, command queue,
subscribers) and the services that register on it — teleop inputs and the driver seat
(``server.session_teleop``), recording (``server.session_recording``), policy runs
(``server.session_runs``) and the telemetry frames built here. The web layers never step the
sim; they enqueue commands and read published ``Frame``s.

``Session`` is the host with its services attached, the one object the routes, websockets and
the 3D view are handed; each service method it exposes is bound to its one owner (``teleop``,
``recording``, ``runs``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from server.armed_push import ArmedPush
from server.frames import (
    Frame,
    InvalidCommandError,
    NotDriverError,
    SessionStateError,
    build_frame,
)
from server.run_traces import RunTraceError, RunTraces
from server.session_recording import RecordingService
from server.session_runs import RunService
from server.session_teleop import TeleopService
from server.settings import SessionConfig
from server.sim_host import SimHost

if TYPE_CHECKING:
    from server.catalog import Catalog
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


class Session(SimHost):
    """The host plus its services; see docs/architecture.md, "Server ⇄ web contract"."""

    def __init__(
        self,
        config: SessionConfig,
        *,
        catalog: Catalog | None = None,
        world_factory: Callable[[SceneConfig, float], World] | None = None,
    ) -> None:
        super().__init__(config, world_factory=world_factory)
        self.catalog = catalog
        self.runs = r = RunService(self, catalog=catalog)
        armed = ArmedPush(self, active_run=lambda: r.current)
        self.teleop = t = TeleopService(self, run_active=lambda: r.active, armed=armed)
        self.recording = rec = RecordingService(self, seat=t.seat, catalog=catalog)
        r.on_start.append(t.inputs.clear)
        self.run_traces = None if catalog is None else RunTraces(self, r, catalog)
        self.frame_factory = self._make_frame
        with self.lock:
            self.publish_locked()
        # The services' public API, one owner each.
        self.seat = t.seat
        self.on_driver_change = t.seat.on_change
        self.claim_driver, self.release_driver = t.claim_driver, t.release_driver
        self.take_driver = t.take_driver
        self.set_mode, self.command_twist = t.set_mode, t.command_twist
        self.set_drag_target, self.set_gripper = t.set_drag_target, t.set_gripper
        self.push, self.set_obstruction = t.push, t.set_obstruction
        self.cancel_armed_push = t.cancel_armed_push
        self.start_recording, self.stop_recording = rec.start_recording, rec.stop_recording
        self.discard_recording, self.load_demo_states = rec.discard_recording, rec.load_demo_states
        self.start_run, self.stop_run = r.start_run, r.stop_run
        self.check_ready_to_run, self.on_run_end = r.check_ready_to_run, r.on_run_end

    def _make_frame(self) -> Frame:
        rec = self.recording
        return build_frame(
            self.world,
            seq=self.seq,
            driver=self.teleop.seat.holder,
            recorder=rec.recorder,
            phase=self.runs.phase,
            phase_ref=self.runs.reference_phase,
            run_id=self.runs.run_id,
            rtf=self.rtf,
            last_reset_reason=self.reset_reason,
            last_error=self.last_error,
            rec_notice=rec.guard.notice,
            push_armed=self.teleop.armed.armed,
        )

    def load_run_states(self, run_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) [s], qpos (N, nq)) of a finished run, for replay (``server.run_traces``)."""
        if self.run_traces is None:
            raise RunTraceError("this session has no catalogue")
        return self.run_traces.states(run_id)

    @property
    def arms(self) -> tuple[str, ...]:
        """Arm names in ``World.arms`` order."""
        return tuple(self.world.arms)

    @property
    def driver(self) -> str | None:
        """Client id of the driver, or None."""
        return self.teleop.driver

    @property
    def run_id(self) -> int | None:
        """Catalogue id of the active run, or None."""
        return self.runs.run_id

    @property
    def run_model_id(self) -> int | None:
        """Model id of the active run, or None."""
        return self.runs.run_model_id
