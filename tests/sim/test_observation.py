"""``Observation``: one flat vector whose fields are views, built from arrays or by the world."""

from __future__ import annotations

import numpy as np
import pytest

from sim.observation import Observation, ObservationError, observation_layout, observation_size


def _arrays(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n)
    shapes = {name: shape for name, (_, shape) in observation_layout(n).items()}
    return {name: rng.standard_normal(shape) for name, shape in shapes.items()}


@pytest.mark.parametrize("n_arms", [1, 2])
def test_fields_read_back_what_was_packed(n_arms: int) -> None:
    arrays = _arrays(n_arms)
    obs = Observation.of(t=1.5, mode="policy", grasped=True, phase_gt=0.25, **arrays)
    assert obs.values.shape == (observation_size(n_arms),)
    for name, want in arrays.items():
        np.testing.assert_array_equal(getattr(obs, name), want)
    assert (obs.t, obs.mode, obs.grasped, obs.phase_gt) == (1.5, "policy", True, 0.25)


def test_wrong_shapes_or_missing_fields_are_named() -> None:
    arrays = _arrays(2)
    arrays["tcp"] = np.zeros((2, 6))
    with pytest.raises(ObservationError, match=r"tcp of shape \(2, 7\)"):
        Observation.of(t=0.0, mode="idle", grasped=False, phase_gt=0.0, **arrays)
    arrays = _arrays(2)
    del arrays["bracket"]
    with pytest.raises(ObservationError, match="expected the arrays"):
        Observation.of(t=0.0, mode="idle", grasped=False, phase_gt=0.0, **arrays)


def test_world_observation_is_a_snapshot() -> None:
    from sim.planner import reset_world
    from sim.scene import SceneConfig
    from sim.world import World

    world = World(SceneConfig(scene="single"))
    reset_world(world, 0)
    obs = world.observe()
    q, tcp = obs.q.copy(), obs.tcp.copy()
    np.testing.assert_array_equal(tcp, world.tcp_poses())
    world.set_mode("scripted")
    ref = world.admittance.ref.copy()
    ref[:, 2] += 0.02
    world.set_references(ref)
    world.step(50)
    np.testing.assert_array_equal(obs.q, q)  # later ticks do not reach an earlier snapshot
    assert not np.array_equal(world.observe().q, q)
