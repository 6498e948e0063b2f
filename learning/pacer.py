"""The reference phase a closed-loop policy commands, paced apart from the phase it estimates.

The filter answers *where the robot is* in the task (φ_e, its phase estimate); the controller has
to say *where it goes next*. Reading the reference at φ_e itself couples the two: the robot moves
only as fast as the estimate does, and the estimate only as fast as the robot moves. In a stretch
where the demonstrations dwell (the operators' stop-and-align above the pegs, smeared over phase in
the mean) that loop has no drive: the robot nearly stops, the observations correctly say nothing
moves, φ̇ decays and the run stalls (docs/results.md, session 13). Pulling φ̇ back to the demos'
rate inside the filter (velocity reversion) drives the loop but biases the estimate of any
execution off the demos' pace (the open-loop bench, issue 10).

:class:`ReferencePacer` keeps the estimate unbiased and puts the drive in the reference phase φ_r
(extension of the paper's controller, after the phase-stopping clock of dynamic movement
primitives, Ijspeert et al. 2013, eq. 2.21):

    φ_r ← clip(φ_r + s · v̄ · Δt, φ_e, min(φ_e + Δ, 1)),  Δ = v̄ · T_lead,

with v̄ the demonstrations' mean phase rate [1/s], s ∈ (0, 1] the tracking hold
(:mod:`learning.tracking`: 1 unless the robot is further from its reference than the demos ever
were) and T_lead [s] the most the reference may run ahead of the estimate. So the reference runs at
the demonstrated pace through dwells, stops while the robot is pushed or obstructed, never falls
behind the estimate (a robot ahead of its reference is followed at once) and never leads a held-back
robot by more than T_lead of the demonstrated pace.
"""

from __future__ import annotations

from learning.errors import ConfigError


class ReferencePacer:
    """Reference phase φ_r ∈ [0, 1] paced at the demonstrated rate, tethered to the estimate.

    ``rate`` v̄ [1/s]: the demonstrations' mean phase rate (mean of 1 / duration); ``lead_s``
    T_lead [s]: how far, in time at that rate, φ_r may run ahead of the phase estimate.
    """

    def __init__(self, *, rate: float, lead_s: float) -> None:
        try:
            rate, lead_s = float(rate), float(lead_s)
        except (TypeError, ValueError):
            raise ConfigError(
                f"pacer: expected numbers for rate [1/s] and reference_lead_s [s], got "
                f"{rate!r} and {lead_s!r}"
            ) from None
        if not rate > 0:
            raise ConfigError(f"pacer rate: expected a positive phase rate [1/s], got {rate!r}")
        if not lead_s > 0:
            raise ConfigError(f"reference_lead_s: expected a positive lead [s], got {lead_s!r}")
        self.rate, self.lead_s = rate, lead_s
        self._lead = self.rate * self.lead_s
        self.phase: float | None = None
        """The last reference phase φ_r; None before the first step."""

    def reset(self) -> None:
        """Forget φ_r: the next step starts it at the estimate."""
        self.phase = None

    def step(self, phase_estimate: float, dt: float, *, hold: float = 1.0) -> float:
        """Advance φ_r over dt [s] with hold s ∈ (0, 1] and tether it to φ_e; returns φ_r."""
        lo = min(max(phase_estimate, 0.0), 1.0)
        phi = lo if self.phase is None else self.phase + hold * self.rate * dt
        phi = min(max(phi, lo), lo + self._lead, 1.0)
        self.phase = phi
        return phi
