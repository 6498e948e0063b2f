"""`Recorder`: samples a `World` at a fixed rate in *sim* time into a `Demo`.

One recorder serves human (space mouse, kinesthetic) and scripted demos. Call `tick` after every
control tick; it samples when the next due time ``t_start + k / rate_hz`` has been reached, so the
sample times do not depend on wall-clock time or on how many ticks each call advanced. A world reset
(divergence or explicit) while recording discards the partial recording.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np

from sim.dataset import DEFAULT_ACTION_BOUNDS, ActionBounds, Demo, reference_actions
from sim.errors import SimError
from sim.observation import DEMO_FIELDS, Observation, observation_layout

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""What ``states`` holds: time, qpos, qvel, act, history, plugin state (``mj_getState`` order)."""


_EPS_SAMPLES = 1e-6
"""Slack on due times, in sample periods, against round-off in the summed sim time."""


class RecorderStateError(SimError, RuntimeError):
    """A recorder call does not fit its state (e.g. stop without start)."""


class RecordableWorld(Protocol):
    """The part of `sim.world.World` the recorder uses."""

    arms: tuple[str, ...]
    model: mujoco.MjModel
    data: mujoco.MjData
    on_reset: list[Callable[[str], None]]

    @property
    def time(self) -> float: ...
    def observe(self) -> Observation: ...
    def success(self) -> bool: ...
    def inserted(self) -> bool: ...


def observation_rows(samples: list[Observation], t_start: float) -> dict[str, np.ndarray]:
    """Every demo obs key's samples as float32, shape (T, D) (``DEMO_FIELDS``, ``phase``,
    ``time``, ``grasped``: (T, 1)), from observations of one world."""
    values = np.stack([obs.values for obs in samples])
    layout = observation_layout(samples[0].n_arms)
    obs = {key: values[:, layout[field][0]] for key, field in DEMO_FIELDS.items()}
    obs["phase"] = np.array([[o.phase_gt] for o in samples])
    obs["time"] = np.array([[o.t - t_start] for o in samples])
    obs["grasped"] = np.array([[float(o.grasped)] for o in samples])
    return {key: v.astype(np.float32) for key, v in obs.items()}


def dominant_mode(changes: list[tuple[float, str]], duration: float) -> str:
    """The input mode held longest over a recording, ignoring ``idle`` when any other mode was
    used (a teleop demo begins and ends idle); ``changes`` are (t [s], mode) in time order."""
    held: dict[str, float] = {}
    ends = [t for t, _ in changes[1:]] + [max(duration, changes[-1][0])]
    for (t, mode), t_end in zip(changes, ends, strict=True):
        held[mode] = held.get(mode, 0.0) + (t_end - t)
    active = {m: d for m, d in held.items() if m != "idle"}
    pool = active or held
    return max(pool, key=lambda m: pool[m])  # ties: the earliest mode (dicts keep order)


class Recorder:
    """Fixed-rate sampler of a world into a `Demo`.

    Args:
        world: the world to sample; the recorder registers a reset callback on it.
        rate_hz: sample rate in sim time [Hz].
        action_bounds: nominal action normalisation (see `sim.dataset.reference_actions`).
    """

    def __init__(
        self,
        world: RecordableWorld,
        *,
        rate_hz: float = 100.0,
        action_bounds: ActionBounds = DEFAULT_ACTION_BOUNDS,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive finite number [Hz], got {rate_hz!r}")
        self.world = world
        self.rate_hz = float(rate_hz)
        self.action_bounds = action_bounds
        self.last_discard_reason: str | None = None
        """Why the last recording was dropped without `stop` (e.g. the world reset), or None."""
        self._recording = False
        self._samples: list[Observation] = []
        self._states: list[np.ndarray] = []
        self._attrs: dict[str, object] = {}
        self._t_start = 0.0
        self._k_next = 0
        self._modes: list[tuple[float, str]] = []
        self._state_size = mujoco.mj_stateSize(world.model, STATE_SPEC)
        self._model, self._data = world.model, world.data
        world.on_reset.append(self._on_world_reset)

    @property
    def recording(self) -> bool:
        """True between `start` and `stop`/`discard`."""
        return self._recording

    @property
    def n_samples(self) -> int:
        """Samples taken so far in the current (or last stopped) recording."""
        return len(self._samples)

    @property
    def duration(self) -> float:
        """Time of the latest sample relative to the first [s]; 0 before two samples."""
        return self._samples[-1].t - self._t_start if self._samples else 0.0

    def start(self, **attrs: object) -> None:
        """Begin a recording and take its first sample now.

        Args:
            attrs: stored in the demo's attrs (e.g. ``operator="alice"``); ``mode`` defaults to
                the world's current input mode, ``operator`` to ``""``.
        """
        if self._recording:
            raise RecorderStateError("start() called while already recording; stop() or discard()")
        self._samples, self._states, self._modes = [], [], []
        self._t_start = float(self.world.time)
        self._k_next = 0
        self._attrs = dict(attrs)
        self._recording = True
        self.last_discard_reason = None
        self._sample()

    def tick(self) -> bool:
        """Sample if a sample is due; no-op when not recording. Returns True if it sampled."""
        if not self._recording:
            return False
        elapsed = self._data.time - self._t_start  # (the world's time: its data's)
        if elapsed * self.rate_hz + _EPS_SAMPLES < self._k_next:
            return False
        self._sample()
        return True

    def _sample(self) -> None:
        obs = self.world.observe()
        if not self._modes or self._modes[-1][1] != obs.mode:
            self._modes.append((obs.t - self._t_start, obs.mode))
        self._samples.append(obs)
        state = np.empty(self._state_size)
        mujoco.mj_getState(self._model, self._data, state, STATE_SPEC)
        self._states.append(state)
        elapsed = obs.t - self._t_start
        # the next due sample index strictly after the current time
        self._k_next = math.floor(elapsed * self.rate_hz + _EPS_SAMPLES) + 1

    def stop(self) -> Demo:
        """End the recording and return it as a `Demo` (``success`` read from the world now)."""
        if not self._recording:
            reason = f" (last one discarded: {self.last_discard_reason})"
            raise RecorderStateError(
                "stop() called without a recording in progress"
                + (reason if self.last_discard_reason else "")
            )
        self._recording = False
        obs = observation_rows(self._samples, self._t_start)
        actions, scale, offset = reference_actions(obs["ref_pose"], bounds=self.action_bounds)
        attrs: dict[str, object] = {
            "mode": dominant_mode(self._modes, self.duration),
            "operator": "",
            "success": bool(self.world.success()),
            "inserted": bool(self.world.inserted()),
            "arms": list(self.world.arms),
            "rate_hz": self.rate_hz,
            "t_start": self._t_start,
            "nq": int(self.world.model.nq),
            "nv": int(self.world.model.nv),
            "state_spec": int(STATE_SPEC),
            "action_scale": scale,
            "action_offset": offset,
        }
        if len(self._modes) > 1:
            attrs["mode_changes"] = [[t, m] for t, m in self._modes]
        attrs.update(self._attrs)
        return Demo(obs=obs, actions=actions, states=np.stack(self._states), attrs=attrs)

    def discard(self) -> bool:
        """Drop the current recording; returns whether one was in progress."""
        was = self._recording
        self._recording = False
        self._samples, self._states = [], []
        return was

    def _on_world_reset(self, reason: str) -> None:
        if self._recording:
            self.discard()
            self.last_discard_reason = f"world reset: {reason}"

    def close(self) -> None:
        """Unregister from the world (the recorder is unusable afterwards)."""
        self.discard()
        if self._on_world_reset in self.world.on_reset:
            self.world.on_reset.remove(self._on_world_reset)
