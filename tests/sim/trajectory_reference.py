"""Seeded world trajectories for the before/after equivalence test of the control loop (issue 15).

``record_all()`` runs a few short scripted and teleoperated episodes and samples the world every
``EVERY`` control ticks; ``tests/sim/data/reference_trajectory.npz`` holds what the control loop
as it was before the issue-15 speed-up (main at efe6e25; main at 7236165 writes the same
arrays bit for bit) produced, written by::

    PYTHONPATH=. python -m tests.sim.trajectory_reference

``tests/sim/test_trajectory_equivalence.py`` replays the same episodes on the current code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).parent / "data" / "reference_trajectory.npz"
"""The stored reference trajectories (one group of arrays per episode name)."""

EVERY = 10
"""Control ticks between two samples."""

DEMO_EVERY = 4
"""Recorded demo rows (100 Hz) between two kept rows."""

EPISODES = ("bimanual_scripted", "single_scripted_ff", "bimanual_teleop")
"""Episode names, each a key prefix in the fixture."""


def _sampler(rows: dict[str, list[np.ndarray]]):
    count = [0]

    def on_tick(w) -> None:
        count[0] += 1
        if count[0] % EVERY:
            return
        rows["qpos"].append(w.data.qpos.copy())
        rows["qvel"].append(w.data.qvel.copy())
        rows["ctrl"].append(w.data.ctrl.copy())
        rows["cmd_pose"].append(w.admittance.pose.copy())
        rows["ref"].append(w.admittance.ref.copy())
        rows["q_cmd"].append(w.joint_targets())
        rows["f_tcp"].append(w.sensors.f_tcp_w.copy())

    return on_tick


def _empty() -> dict[str, list[np.ndarray]]:
    keys = ("qpos", "qvel", "ctrl", "cmd_pose", "ref", "q_cmd", "f_tcp")
    return {k: [] for k in keys}


def record(name: str) -> dict[str, np.ndarray]:
    """Run episode ``name`` (one of ``EPISODES``) and return its sampled arrays, each (T, ...)."""
    from sim.planner import reset_world, scripted_insertion
    from sim.recorder import Recorder
    from sim.scene import SceneConfig
    from sim.world import World

    rows = _empty()
    on_tick = _sampler(rows)
    extra: dict[str, np.ndarray] = {}
    if name == "bimanual_scripted":
        world = World(SceneConfig(scene="bimanual"))
        reset_world(world, 3, pick_up=True)
        world.add_push("bracket", np.array([0.0, 1.5, 0.0]), world.time + 2.0, world.time + 2.4)
        rec = Recorder(world, rate_hz=100.0)
        rec.start(operator="ref")

        def tick(w) -> None:
            rec.tick()
            on_tick(w)

        ok = scripted_insertion(world, np.random.default_rng(3), duration_s=6.0, on_tick=tick)
        demo = rec.stop()
        extra = {f"demo_{k}": v[::DEMO_EVERY] for k, v in demo.obs.items()}
        extra["success"] = np.array(ok)
    elif name == "single_scripted_ff":
        world = World(SceneConfig(scene="single"), reference_feedforward=True)
        reset_world(world, 5, pick_up=True)
        world.add_push("ur5_gripper", np.array([1.75, 0.0, 0.0]), world.time + 1.5, world.time + 2)
        ok = scripted_insertion(world, np.random.default_rng(5), duration_s=5.0, on_tick=on_tick)
        extra["success"] = np.array(ok)
    elif name == "bimanual_teleop":
        world = World(SceneConfig(scene="bimanual"))
        reset_world(world, 7, pick_up=True)
        world.set_mode("space_mouse")
        for k in range(300):
            twist = np.array([0.05, -0.03, 0.0, 0.0, 0.0, 0.3 if k < 150 else -0.2])
            world.command_twist(twist)
            world.step(1)
            on_tick(world)
        world.command_twist(np.zeros(6))
        for _ in range(50):
            world.step(1)
            on_tick(world)
        world.set_mode("kinesthetic")
        for k in range(300):
            world.apply_user_wrench(np.array([0.0, 0.0, 4.0 if k < 200 else 0.0, 0.3, 0.0, 0.0]))
            world.step(1)
            on_tick(world)
    else:
        raise ValueError(f"expected an episode in {EPISODES}, got {name!r}")
    return {k: np.stack(v) for k, v in rows.items()} | extra


def record_all() -> dict[str, np.ndarray]:
    """All episodes, keys ``<episode>/<array>``."""
    out: dict[str, np.ndarray] = {}
    for name in EPISODES:
        out |= {f"{name}/{k}": v for k, v in record(name).items()}
    return out


if __name__ == "__main__":
    FIXTURE.parent.mkdir(exist_ok=True)
    arrays = record_all()
    tmp = FIXTURE.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(FIXTURE)
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size / 1e3:.0f} kB)")
