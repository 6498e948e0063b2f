"""Headless closed loop: the host of a ``learning.episode.Episode`` outside the app.

``run_policy`` resets the world (with pick-up), starts the episode and alternates one policy
step with k control ticks (k = control_hz / policy_hz) until it ends; a world reset inside
``World.step`` (divergence) ends it as ``diverged``. ``run_model`` does the same for a trained
model, with the model's episode rules (timeout, feed-forward) applied. ``bimanual eval`` runs its
trials through ``run_model``; the app's sim thread hosts the same ``Episode``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from learning.episode import POLICY_HZ, Episode, EpisodeResult, EpisodeSettings
from learning.errors import ConfigError

if TYPE_CHECKING:
    from learning.policy import Policy
    from learning.registry import TrainedModel
    from sim.disturbance import Disturbances
    from sim.world import World

RolloutResult = EpisodeResult
"""The result of a headless run is the episode's."""


@dataclass(frozen=True, kw_only=True)
class RolloutConfig:
    """How a headless policy run is executed."""

    policy_hz: float = POLICY_HZ
    """Policy rate [Hz]; the world's control ticks between policy steps hold the references."""
    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    """End conditions and feed-forward (``run_policy`` needs the feed-forward resolved)."""
    disturbances: Disturbances | None = None
    """Pushes and obstruction, times relative to the run start."""


def run_policy(
    world: World,
    policy: Policy,
    *,
    seed: int,
    config: RolloutConfig,
    reset: bool = True,
) -> EpisodeResult:
    """Run ``policy`` on ``world`` (reset with pick-up unless ``reset=False``) to its end."""
    if not config.policy_hz > 0:
        raise ConfigError(f"rollout: expected a positive policy_hz [Hz], got {config.policy_hz}")
    if reset:
        from sim.planner import reset_world  # sim is driven, never imported, at module level

        reset_world(world, seed)
    resets: list[str] = []
    world.on_reset.append(resets.append)
    k = max(1, round(1.0 / (config.policy_hz * world.control_dt)))
    try:
        episode = Episode(
            world, policy, seed=seed, settings=config.episode, policy_dt=k * world.control_dt,
            disturbances=config.disturbances,
        )  # fmt: skip
        while (result := episode.step()) is None:
            world.step(k)
            if resets:
                result = episode.interrupt("diverged", resets[0])
                break
    finally:
        world.on_reset.remove(resets.append)
    return result


def run_model(
    world: World,
    model: TrainedModel,
    *,
    seed: int,
    config: RolloutConfig | None = None,
    overrides: dict[str, Any] | None = None,
    reset: bool = True,
) -> EpisodeResult:
    """A fresh policy of ``model`` (seeded, ``overrides`` of its ``PolicySettings``) run by
    :func:`run_policy` with ``config.episode`` resolved for the model."""
    config = config or RolloutConfig()
    settings = config.episode.for_model(
        demo_durations=model.demo_durations, teleoperated=model.teleoperated
    )
    policy = model.make_policy(seed=seed, **(overrides or {}))
    cfg = RolloutConfig(policy_hz=config.policy_hz, episode=settings,
                        disturbances=config.disturbances)  # fmt: skip
    return run_policy(world, policy, seed=seed, config=cfg, reset=reset)
