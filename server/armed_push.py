"""A push armed to start when the bracket is over the pegs (the page's "when over the pegs").

``bimanual eval --push-trigger over_pegs`` starts its push at the first policy step with the
bracket aligned over the pegs and about to go onto them (``sim.disturbance.over_pegs``): the
moment of the task where a fixed-phase policy cannot tell a push from progress. The page arms
the same push for whatever drives the session (a policy run, an operator): :class:`ArmedPush`
keeps one ``sim.disturbance.DisturbanceSchedule`` of a single ``PushSpec(trigger="over_pegs")``
and updates it every ``control_hz / policy_hz`` ticks until it starts. While a policy runs, the
checks fall on the run's own policy steps, just before the episode steps (this hook goes first),
so a run with a push armed behaves as the episode with that push in its plan, i.e. as eval's
trial (``tests/learning/test_eval_parity.py``). A reset, the world resetting itself, a scene
change or :meth:`ArmedPush.cancel_locked` disarms it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from sim.disturbance import Disturbances, DisturbanceSchedule, PushSpec

if TYPE_CHECKING:
    from server.runs import PolicyRun
    from server.sim_host import SimHost
    from sim.world import World


class ArmedPush:
    """At most one armed push on ``host``'s world (all methods ending ``_locked``: caller holds
    the host's lock; the hooks run under it)."""

    def __init__(self, host: SimHost, *, active_run: Callable[[], PolicyRun | None]) -> None:
        """``active_run()``: the policy run whose steps the checks fall on (None: no run)."""
        self.host = host
        self._active_run = active_run
        self._schedule: DisturbanceSchedule | None = None
        self._tick0 = 0
        self.started_t: float | None = None
        """Sim time [s] at which the last armed push started (None: none started yet)."""
        h = host.hooks
        h.before_chunk.insert(0, self._before_chunk)  # before a policy step of the same tick
        h.on_reset.append(self._disarm)
        h.on_world_reset.append(lambda _reason: self._disarm())
        h.on_world_replaced.append(lambda _w: self._disarm())

    @property
    def armed(self) -> bool:
        """True while a push waits for the bracket to be over the pegs."""
        return self._schedule is not None

    def arm_locked(self, w: World, spec: PushSpec) -> None:
        """Arm ``spec`` (``trigger="over_pegs"``; its window counts from now) on ``w``,
        replacing an armed push; it is checked from the next chunk on."""
        if spec.trigger != "over_pegs":
            raise ValueError(f"armed push: expected trigger 'over_pegs', got {spec.trigger!r}")
        self._schedule = DisturbanceSchedule(w, Disturbances(pushes=(spec,)), t0=w.time)
        self._tick0 = self.host.ticks

    def cancel_locked(self) -> bool:
        """Disarm; True if a push was armed."""
        was, self._schedule = self._schedule is not None, None
        return was

    def _disarm(self) -> None:
        self._schedule = None

    def _before_chunk(self, w: World, ticks: int) -> int | None:
        """Check the trigger every policy step (the active run's, else every
        ``SessionConfig.policy_every`` ticks from arming); cap the chunk at the next check."""
        schedule = self._schedule
        if schedule is None:
            return None
        if schedule.world is not w:  # the world was replaced under it
            self._schedule = None
            return None
        run = self._active_run()
        every = self.host.config.policy_every if run is None else run.every
        to_check = -(ticks - self._tick0) % every if run is None else run.ticks_to_step(ticks)
        if to_check == 0:
            schedule.update(w.time - schedule.t0)
            started = schedule.started_t[0]
            if started is not None:
                self.started_t = schedule.t0 + started
                self._schedule = None
                return None
        return to_check or every
