"""The one policy episode: what ``bimanual eval`` and the app's runs both execute.

An :class:`Episode` is stepped by a host once per policy step (every k-th control tick):
disturbances due now start (``sim.disturbance``), the policy reads the observation and its next
references go to ``World.set_references``; the host then advances the world k ticks. It ends

- once the phase estimate reaches ``release_phase``: the grasp is released, the policy is no
  longer queried (its last references are held) and after ``settle_s`` the outcome is read —
  ``success`` (seated and released) or ``released_not_seated``;
- at ``timeout_s`` of run time before a release (``timeout``);
- when the policy raises or returns a malformed control (``policy_error``);
- when the host reports a world reset (divergence, ``diverged``) or stops it (``stopped``).

:class:`EpisodeSettings` is the single home of those numbers and of the reference feed-forward
rule; :meth:`EpisodeSettings.for_model` applies both rules of a trained model (timeout raised for
slow demos, feed-forward as its demos were tracked). The headless host is
``learning.rollout.run_policy``; the app's is the session's sim thread
(``server.session_runs.RunService`` on ``server.sim_host.SimHost``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from learning.errors import ConfigError, ShapeError
from learning.features import observation_vector
from sim.vocabulary import MODALITIES

if TYPE_CHECKING:
    from learning.policy import Policy
    from sim.disturbance import Disturbances
    from sim.world import World

Outcome = Literal[
    "success", "released_not_seated", "timeout", "diverged", "policy_error", "stopped"
]
"""How an episode ended (the app's catalogue stores the same words)."""
OUTCOMES: tuple[str, ...] = get_args(Outcome)

RUN_TIMEOUT_PER_DEMO = 2.5
"""A run of a model of slow demos times out after this many × its longest demo at the earliest."""

TELEOP_MODES = MODALITIES
"""Demo modes recorded through the page's inputs (the reference led by the operator's command)."""
POLICY_HZ = 100.0
"""Rate at which a running policy is queried, in `bimanual eval` and the app alike [Hz]
(its control is held between queries; every published figure was measured at it)."""


class EpisodeSettingsError(ConfigError):
    """An episode setting is out of range."""


def run_timeout(timeout_s: float, durations: np.ndarray | None) -> float:
    """``timeout_s`` [s], raised to RUN_TIMEOUT_PER_DEMO × the longest training demo [s]."""
    if durations is None or len(durations) == 0:
        return float(timeout_s)
    return max(float(timeout_s), RUN_TIMEOUT_PER_DEMO * float(np.max(durations)))


def demos_teleoperated(demos: Sequence[Any]) -> bool:
    """Whether most demos were made through the page's inputs (``attrs["mode"]``)."""
    n = sum(str(getattr(d, "attrs", {}).get("mode", "")) in TELEOP_MODES for d in demos)
    return 2 * n > len(demos)


@dataclass(frozen=True, kw_only=True)
class EpisodeSettings:
    """When an episode ends and how its references are tracked (eval and app alike)."""

    timeout_s: float = 25.0
    """Give up after this much run time [s] (sim time) before a release; raised for a model of
    slow demos by :meth:`for_model`."""
    release_phase: float = 0.98
    """Release the grasp once the phase estimate reaches this [-] (models with a phase)."""
    settle_s: float = 0.8
    """Sim time after the release before the outcome is read [s]."""
    reference_feedforward: bool | None = None
    """Feed the policy references' velocity forward to the admittance (``sim/reference_ff.py``).
    None: as the model's training demos were tracked — on for demos made through the page's
    inputs (mode space_mouse or kinesthetic: the operator's command is fed forward, the hand
    leads), off for scripted ones (static targets, the paper's ṗ_d = 0). A policy that tracks its
    references better or worse than its demos did reads the difference as progress
    (docs/phase_robustness.md)."""

    def __post_init__(self) -> None:
        for name in ("timeout_s", "settle_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise EpisodeSettingsError(f"{name}: expected a positive time [s], got {value}")
        if not (math.isfinite(self.release_phase) and 0.0 < self.release_phase <= 1.0):
            raise EpisodeSettingsError(
                f"release_phase: expected a phase in (0, 1], got {self.release_phase}"
            )

    def for_model(
        self, *, demo_durations: np.ndarray | None, teleoperated: bool | None
    ) -> EpisodeSettings:
        """These settings for a model: timeout raised to ``run_timeout``, feed-forward resolved
        (``teleoperated`` None, a model file older than the flag: on, as the app ran those)."""
        ff = self.reference_feedforward
        if ff is None:
            ff = True if teleoperated is None else bool(teleoperated)
        return replace(
            self,
            timeout_s=run_timeout(self.timeout_s, demo_durations),
            reference_feedforward=ff,
        )


@dataclass
class EpisodeResult:
    """Outcome and traces of one episode (times relative to its start)."""

    outcome: Outcome
    success: bool
    inserted: bool
    """All grommets seated at the end (the grasp may still hold)."""
    duration_s: float
    """Run time at the end [s]."""
    release_t: float | None
    """When the grasp was released [s], None if never."""
    final_phase: float | None
    """The last phase estimate, None for phase-less models."""
    detail: str | None = None
    """Why a ``policy_error``, ``diverged`` or ``stopped`` episode ended."""
    t: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """Times of the policy queries [s], shape (n,)."""
    phase_mean: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """Phase estimates, shape (n,) (nan for phase-less models)."""
    phase_var: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """Phase variances, shape (n,)."""
    bracket: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)), repr=False)
    """Bracket poses at the policy queries, shape (n, 7)."""
    push_forces_w: tuple[np.ndarray | None, ...] = ()
    """World force (3,) [N] of each planned push, None for one that never started."""
    push_started_t: tuple[float | None, ...] = ()
    """Run time [s] at which each planned push started, None for one that never started."""


def single_thread_blas() -> Any:
    """Limit BLAS to one thread until the returned limiter's ``restore_original_limits()``.

    The filter's products are small (≤ 60 × 400); multi-threaded OpenBLAS spends more time waking
    and spinning threads than computing, and on a loaded 2-core machine a single step then took
    ~70 ms instead of ~0.2 ms (measured). The limit is process-wide while it lasts
    (threadpoolctl), so an episode holds it only for its own duration; entering costs ≈1 ms.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class Episode:
    """One policy episode on ``world``, advanced by its host one policy step at a time.

    Construction starts it: the policy is reset with ``seed``, the world goes to mode ``policy``
    with the settings' feed-forward and BLAS runs single-threaded (:func:`single_thread_blas`)
    until the end. ``policy_dt`` [s] is the host's policy step (k control ticks).
    ``settings.reference_feedforward`` must be resolved (:meth:`EpisodeSettings.for_model`).
    """

    def __init__(
        self,
        world: World,
        policy: Policy,
        *,
        seed: int,
        settings: EpisodeSettings,
        policy_dt: float,
        disturbances: Disturbances | None = None,
    ) -> None:
        from sim.disturbance import Disturbances, DisturbanceSchedule

        if settings.reference_feedforward is None:
            raise EpisodeSettingsError(
                "reference_feedforward: expected True or False (EpisodeSettings.for_model), "
                "got None"
            )
        if not (math.isfinite(policy_dt) and policy_dt > 0):
            raise EpisodeSettingsError(f"policy_dt: expected a positive step [s], got {policy_dt}")
        self.world, self.policy, self.settings = world, policy, settings
        self.seed = int(seed)
        self.policy_dt = float(policy_dt)
        self._n_arms = len(world.arms)
        self._eps = 0.5 * world.control_dt
        policy.reset(seed=self.seed)
        self._ff_before = world.reference_feedforward
        world.set_reference_feedforward(settings.reference_feedforward)
        world.set_mode("policy")
        self.t0 = world.time
        """World time at the start [s]."""
        self.schedule = DisturbanceSchedule(world, disturbances or Disturbances(), t0=self.t0)
        self.phase_mean: float = math.nan
        """The latest phase estimate (nan before the first query or without a phase)."""
        self.phase_var: float = math.nan
        self.reference_phase: float = math.nan
        """The phase the latest control was read at (nan without one, :class:`PolicyOutput`)."""
        self.release_t: float | None = None
        """Run time of the release [s], None before it."""
        self.result: EpisodeResult | None = None
        """Set once the episode has ended."""
        self._t_last = 0.0
        self._ts: list[float] = []
        self._pm: list[float] = []
        self._pv: list[float] = []
        self._br: list[np.ndarray] = []
        self._blas = single_thread_blas()  # last: nothing above may leave it applied

    @property
    def phase(self) -> tuple[float | None, float | None]:
        """The latest phase estimate and variance, None where unknown."""
        return _finite_or_none(self.phase_mean), _finite_or_none(self.phase_var)

    @property
    def reference(self) -> float | None:
        """The phase the latest control was read at, None where unknown."""
        return _finite_or_none(self.reference_phase)

    @property
    def t(self) -> float:
        """Run time now [s]."""
        return self.world.time - self.t0

    def step(self) -> EpisodeResult | None:
        """One policy step at the world's current time; the result once the episode ends."""
        if self.result is not None:
            return self.result
        w, s = self.world, self.settings
        t = self.t
        self._t_last = t
        self.schedule.update(t)
        if self.release_t is None:
            obs = w.observe()
            try:
                out = self.policy.act(observation_vector(obs, self.policy.inputs), self.policy_dt)
                w.set_references(self._control(out.control))
            except Exception as exc:  # a failing policy ends the episode, never its host
                return self._end("policy_error", f"{type(exc).__name__}: {exc}")
            self.phase_mean, self.phase_var = float(out.phase_mean), float(out.phase_var)
            # (an output without one, e.g. a user's own dataclass: no reference phase)
            self.reference_phase = float(getattr(out, "reference_phase", math.nan))
            self._ts.append(t)
            self._pm.append(self.phase_mean)
            self._pv.append(self.phase_var)
            self._br.append(obs.bracket)
            if self.phase_mean >= s.release_phase:
                w.release()
                self.release_t = t
            elif t + self._eps >= s.timeout_s:
                return self._end("timeout")
        if self.release_t is not None and t - self.release_t + self._eps >= s.settle_s:
            return self._end("success" if w.success() else "released_not_seated")
        return None

    def interrupt(self, outcome: Literal["diverged", "stopped"], detail: str) -> EpisodeResult:
        """End now from outside: the world reset itself (``diverged``) or the host stopped it."""
        if self.result is not None:
            return self.result
        return self._end(outcome, detail)

    def _control(self, control: object) -> np.ndarray:
        n = self._n_arms
        c = np.asarray(control, dtype=float).ravel()
        if c.shape != (7 * n,):
            raise ShapeError(f"policy controls: expected {7 * n} reference values, got {c.size}")
        if not np.all(np.isfinite(c)):
            raise ShapeError("policy controls: expected finite references, got NaN/inf")
        return c.reshape(n, 7)

    def _end(self, outcome: Outcome, detail: str | None = None) -> EpisodeResult:
        w = self.world
        diverged = outcome == "diverged"
        duration = self._t_last if diverged else max(0.0, self.t)
        self.schedule.finish()
        self._blas.restore_original_limits()
        w.set_mode("idle")
        w.set_reference_feedforward(self._ff_before)
        self.result = EpisodeResult(
            outcome=outcome,
            success=outcome == "success",
            inserted=not diverged and bool(w.inserted()),
            duration_s=float(duration),
            release_t=self.release_t,
            final_phase=_finite_or_none(self.phase_mean),
            detail=detail,
            t=np.asarray(self._ts, dtype=float),
            phase_mean=np.asarray(self._pm, dtype=float),
            phase_var=np.asarray(self._pv, dtype=float),
            bracket=np.asarray(self._br, dtype=float).reshape(-1, 7),
            push_forces_w=tuple(self.schedule.forces_w),
            push_started_t=tuple(self.schedule.started_t),
        )
        return self.result
