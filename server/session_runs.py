"""The session's policy runs: start (from a proper state), stop, and the run's catalogue row.
``RunsMixin`` is a mixin of ``server.session.Session`` and uses its world, lock and inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

from server.frames import SessionStateError
from server.runs import PolicyLike, PolicyRun

if TYPE_CHECKING:
    import threading

    from server.catalog import RunRecord
    from server.inputs import OperatorInputs
    from server.runs import RunEnd
    from server.settings import SessionConfig
    from sim.world import World


class RunsMixin:
    """Run commands; the attributes below are set by ``Session.__init__``."""

    config: SessionConfig
    lock: threading.Lock
    world: World
    _inputs: OperatorInputs
    _run: PolicyRun | None
    _last_error: str | None

    if TYPE_CHECKING:  # provided by server.session_loop.SimLoop

        def _store_run_end(self, run_id: int, end: RunEnd) -> RunRecord | None: ...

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
