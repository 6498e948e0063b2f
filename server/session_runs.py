"""The session's policy runs: start (from a proper state), stop, and the run's catalogue row.

``RunService`` hosts one ``learning.episode.Episode`` at a time on the ``SimHost``: its
``before_chunk`` hook takes a policy step every ``control_hz / policy_hz`` ticks counted from
the run's start; a world reset ends the run as ``diverged``, an explicit reset or scene change as
``stopped``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

from server.frames import SessionStateError
from server.runs import PolicyRun

if TYPE_CHECKING:
    from learning.episode import EpisodeResult, EpisodeSettings
    from learning.policy import Policy
    from server.catalog import Catalog, RunRecord
    from server.sim_host import SimHost
    from sim.disturbance import Disturbances
    from sim.world import World

log = logging.getLogger("server.session")


class RunService:
    """Policy runs on ``host``; their rows go to ``catalog`` (if any)."""

    def __init__(self, host: SimHost, *, catalog: Catalog | None) -> None:
        self.host = host
        self.catalog = catalog
        self._run: PolicyRun | None = None
        self.on_start: list[Callable[[], None]] = []
        """Called under the lock as a run starts (the inputs are cleared)."""
        self.on_run_end: list[Callable[[int, EpisodeResult], None]] = []
        """Called with (run id, result) as a run ends (on the sim thread or the stopping caller)."""
        host.hooks.before_chunk.append(self._before_chunk)
        host.hooks.on_world_reset.append(self._on_world_reset)
        host.hooks.before_reset.append(self._stop_for)

    @property
    def active(self) -> bool:
        """Whether a run is active."""
        return self._run is not None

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

    @property
    def current(self) -> PolicyRun | None:
        """The active run, or None."""
        return self._run

    @property
    def phase(self) -> tuple[float | None, float | None]:
        """Phase estimate and variance of the active run, None where unknown."""
        run = self._run
        return (None, None) if run is None else run.episode.phase

    @property
    def reference_phase(self) -> float | None:
        """The phase the active run's latest control was read at, None where unknown."""
        run = self._run
        return None if run is None else run.episode.reference

    def check_ready_to_run(self) -> None:
        """Raise ``SessionStateError`` unless a policy can start here: the grippers hold the
        bracket and it is not on the pegs yet (a finished run leaves it seated and released,
        and a new run would end at once as a "success")."""
        w = self.host.world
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
        policy: Policy,
        *,
        run_id: int,
        model_id: int,
        settings: EpisodeSettings | None = None,
        disturbances: Disturbances | None = None,
        seed: int | None = None,
    ) -> None:
        """Hand the sim thread a policy episode; it is stepped at ``policy_hz`` from now.

        ``settings``: the episode's rules resolved for the model (``EpisodeSettings.for_model``;
        default: ``config.run`` for a model of unknown demos); ``disturbances`` are scheduled
        relative to now; ``seed`` seeds the policy (default ``config.seed``)."""
        from learning.episode import Episode

        host = self.host
        cfg = host.config
        if settings is None:
            settings = cfg.run.for_model(demo_durations=None, teleoperated=None)
        every = cfg.policy_every
        with host.lock:
            if self._run is not None:
                raise SessionStateError(f"run {self._run.run_id} is active; stop it first")
            self.check_ready_to_run()
            for h in list(self.on_start):
                h()
            episode = Episode(
                host.world, policy, seed=cfg.seed if seed is None else int(seed),
                settings=settings, policy_dt=every * host.world.control_dt,
                disturbances=disturbances,
            )  # fmt: skip
            self._run = PolicyRun(run_id=run_id, model_id=model_id, episode=episode,
                                  tick0=host.ticks, every=every)  # fmt: skip
            host.last_error = None

    def stop_run(self) -> RunRecord | None:
        """Stop the running policy (mode back to idle); returns the closed run record."""
        return self._end_run("stopped by the user")

    def _stop_for(self, why: str) -> None:
        """``before_reset`` hook: a reset or scene change stops the run."""
        self._end_run(f"stopped: {why}")

    def _end_run(self, detail: str) -> RunRecord | None:
        """Stop the active run (outcome ``stopped``, ``detail`` says why)."""
        with self.host.lock:
            run, self._run = self._run, None
            if run is None:
                return None
            end = run.episode.interrupt("stopped", detail)
        return self._store(run.run_id, end)

    def _before_chunk(self, w: World, ticks: int) -> int | None:
        """Take the policy step if due; cap the chunk at the next one."""
        run = self._run
        if run is None:
            return None
        if run.ticks_to_step(ticks) == 0:
            end = run.episode.step()
            if end is not None:
                log.info("policy run %s ended: %s (%s)", run.run_id, end.outcome, end.detail)
                if end.outcome == "policy_error":
                    self.host.last_error = f"policy failed: {end.detail}"
                self._run = None
                self._store(run.run_id, end)
                return None
        return run.ticks_to_step(ticks) or run.every

    def _on_world_reset(self, reason: str) -> None:
        run, self._run = self._run, None
        if run is not None:
            self._store(run.run_id, run.episode.interrupt("diverged", reason))

    def _store(self, run_id: int, end: EpisodeResult) -> RunRecord | None:
        """Tell the ``on_run_end`` listeners, then write how the run ended into its row."""
        for cb in list(self.on_run_end):
            try:
                cb(run_id, end)
            except Exception:
                log.exception("run-end listener failed")
        if self.catalog is None:
            return None
        return self.catalog.finish_run(
            run_id,
            end.outcome,
            success=end.success,
            duration_s=round(end.duration_s, 4),
            final_phase=end.final_phase,
        )
