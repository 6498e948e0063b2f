"""The predicted-path ghost: a trained EnBIP model's filter following the live world.

While the ghost is on, a ``before_chunk`` hook on the sim thread keeps one ``World.observe()``
copy every ``model.dt`` of sim time (the rate the model's demos were sampled at and its policy
filter is stepped at; at 4 Hz a person's pause read as progress: φ went 0 → 0.48 in 5 s with the
bracket still, at 100 Hz it stayed at 0.13) in a bounded queue — nothing else happens under the
lock. ``GhostService``'s own thread wakes at ``rate_hz`` (a few Hz), steps the model's policy
filter (``learning.policy.EnBIPPolicy``) over the queued observations and turns the ensemble into
the bracket path to the task's end with a ±2σ band (``learning.ghost.GhostPredictor``). The path
goes to the ``sinks`` (the 3D view draws it); None hides it. The filter starts afresh when the
world is reset or replaced, when the grasp is lost and while a policy run drives the world (the
run has its own phase).
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from server.frames import SessionStateError

if TYPE_CHECKING:
    from learning.ghost import GhostPredictor, PredictedPath
    from learning.policy import EnBIPPolicy
    from learning.registry import TrainedModel
    from server.sim_host import SimHost
    from sim.observation import Observation
    from sim.world import World

log = logging.getLogger("server.ghost")
GhostSink = Callable[["PredictedPath | None"], None]
RESTART = None
"""Queue marker: the world was reset or replaced here, the filter starts afresh."""
QUEUE_S = 5.0
"""Sim time of observations the queue holds at most [s] (older ones are dropped if the ghost
thread falls behind; the filter then steps over the gap)."""


class GhostUnavailableError(SessionStateError):
    """The ghost cannot follow this model (no phase filter, no bracket or reference columns)."""


class GhostService:
    """The ghost of one model at a time on ``host``; see the module doc."""

    def __init__(self, host: SimHost, *, rate_hz: float = 4.0, n_points: int = 30) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz: expected > 0, got {rate_hz}")
        self.host = host
        self.period_s = 1.0 / rate_hz
        """Wall time between updates [s]."""
        self.n_points = n_points
        self.sinks: list[GhostSink] = []
        """Called with each new path (None: hide), on the ghost thread."""
        self._lock = threading.Lock()
        self._trained: TrainedModel | None = None
        self._model_id: int | None = None
        self._predictor: GhostPredictor | None = None
        self._policy: EnBIPPolicy | None = None
        self._last_t: float | None = None
        self._queue: deque[Observation | None] = deque(maxlen=1)
        self._sample_dt = 0.01
        self._next_sample_t = -math.inf
        self.path: PredictedPath | None = None
        """The last path drawn (None: hidden)."""
        self.updates = 0
        """Filter steps taken since the ghost was switched on."""
        self.sim_t: float | None = None
        """Sim time of the last observation filtered [s]."""
        self.why_hidden: str | None = "off"
        self.error: str | None = None
        host.hooks.before_chunk.append(self._sample)
        host.hooks.on_world_reset.append(lambda _why: self._mark_restart())
        host.hooks.on_reset.append(self._mark_restart)
        host.hooks.on_world_replaced.append(lambda _w: self._mark_restart())
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ghost", daemon=True)
        self._thread.start()

    @property
    def enabled(self) -> bool:
        return self._trained is not None

    def enable(self, trained: TrainedModel, *, model_id: int) -> None:
        """Follow the world with ``trained``; GhostUnavailableError for a model without a phase."""
        from learning.enbip import EnBIP
        from learning.errors import LearningError
        from learning.ghost import GhostPredictor
        from learning.phase_trace import PhaseTraceError, phase_policy

        try:
            phase_policy(trained)
            assert isinstance(trained.model, EnBIP)
            predictor = GhostPredictor(trained.model, n_points=self.n_points)
        except (PhaseTraceError, LearningError) as exc:
            raise GhostUnavailableError(f"model {model_id}: {exc}") from None
        dt = trained.model.dt
        with self._lock:
            self._trained, self._model_id, self._predictor = trained, int(model_id), predictor
            self._policy, self._last_t, self.updates, self.error = None, None, 0, None
            self.why_hidden = "starting"
            self._sample_dt = dt
            self._queue = deque([RESTART], maxlen=max(2, int(QUEUE_S / dt)))
            self._next_sample_t = -math.inf

    def disable(self) -> None:
        with self._lock:
            self._trained = self._model_id = self._predictor = self._policy = None
            self._queue.clear()
            self.why_hidden = "off"
            self._publish(None)

    def status(self) -> dict[str, object]:
        """JSON-ready state for ``GET /api/ghost``."""
        path = self.path
        return {
            "enabled": self.enabled,
            "model_id": self._model_id,
            "updates": self.updates,
            "sim_t": None if self.sim_t is None else round(self.sim_t, 4),
            "hidden": self.why_hidden,
            "error": self.error,
            "rate_hz": round(1.0 / self.period_s, 3),
            "path": None if path is None else path.to_json(),
        }

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _mark_restart(self) -> None:
        self._queue.append(RESTART)
        self._next_sample_t = -math.inf  # the new world's clock may start anywhere

    def _sample(self, w: World, _ticks: int) -> int | None:
        """``before_chunk`` hook: queue an observation when one is due; cap the chunk there."""
        if self._trained is None:
            return None
        if w.time >= self._next_sample_t - 1e-9:
            self._queue.append(w.observe())
            self._next_sample_t = max(self._next_sample_t + self._sample_dt, w.time)
        return max(1, math.ceil((self._next_sample_t - w.time) / w.control_dt - 1e-9))

    def update(self) -> PredictedPath | None:
        """Filter the queued observations and redraw (the thread's body; tests call it)."""
        from learning.ghost import grasp_offsets

        with self._lock:
            if self._trained is None or self._predictor is None:
                return None
            last: Observation | None = None
            stepped = False
            while self._queue:
                obs = self._queue.popleft()
                if obs is RESTART:
                    self._policy, self._last_t = None, None
                    continue
                last = obs
                stepped |= self._step(obs)
            if last is None:
                return self.path
            if self.why_hidden is not None:
                path = None
            elif not stepped:
                return self.path
            else:
                assert self._policy is not None
                p_tb = grasp_offsets(last.tcp, last.bracket)
                path = self._predictor.predict(self._policy.ensemble(), p_tb)
            self._publish(path)  # under the lock: a ``disable`` cannot be overtaken by a path
        return path

    def _step(self, obs: Observation) -> bool:
        """Filter one observation (under ``self._lock``); False when none was taken."""
        from learning.features import observation_vector
        from learning.phase_trace import phase_policy

        running = obs.mode == "policy"
        if not obs.grasped or running:
            self._policy, self._last_t = None, None
            self.why_hidden = "a policy run drives" if running else "the bracket is not held"
            return False
        assert self._trained is not None
        if self._policy is None:
            self._policy = phase_policy(self._trained)
        last = self._last_t
        if last is not None and obs.t <= last:
            return False
        policy = self._policy
        dt = policy.model.dt if last is None else obs.t - last
        policy.act(observation_vector(obs, policy.inputs), dt)
        self._last_t = self.sim_t = float(obs.t)
        self.updates += 1
        self.why_hidden = None
        return True

    def _publish(self, path: PredictedPath | None) -> None:
        self.path = path
        for sink in list(self.sinks):
            try:
                sink(path)
            except Exception:
                log.exception("ghost sink failed")

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            if self._trained is None:
                continue
            try:
                self.update()
                self.error = None
            except Exception as exc:  # a bad step must not kill the thread: say it, go on
                log.exception("ghost update failed")
                self.error = f"{type(exc).__name__}: {exc}"
                with self._lock:
                    self._policy = None
