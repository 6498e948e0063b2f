"""Speed of the full insertion loop (``bimanual sim bench``, ``bench/sim_speed.py``).

Physics + admittance controllers + IK + recording, headless, timed in CPU time of one thread.
The headline ratio (issue 15) is the loop's CPU time per in-contact tick over the bare physics:
each in-contact tick's ``mj_step`` is replayed, in the same run, from the state and inputs it
started from (``mj_getState``/``mj_setState`` of ``mjSTATE_INTEGRATION``; the replay must
reproduce the tick's ``qpos`` exactly), so the ratio holds on a loaded or different machine.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.vocabulary import SceneKind

if TYPE_CHECKING:
    from sim.world import World

_PARTS = ("physics", "sensors", "admittance", "ik", "recorder", "other")
_clock = time.thread_time
"""CPU time of this thread [s]: the figure stays meaningful on a machine shared with others."""


@dataclass(frozen=True, kw_only=True)
class BenchResult:
    """Speed of the full insertion loop on one core, headless."""

    rtf_contact: float
    """Real-time factor (sim time / CPU time) over ticks with the bracket touching the pegs or
    fixture: the headline figure [-]."""
    rtf: float
    """Real-time factor over the whole scripted insertion (approach to retreat) [-]."""
    rtf_contact_wall: float
    """As `rtf_contact` but against wall time (lower when the machine is shared) [-]."""
    sim_s: float
    """Simulated insertion time [s]."""
    contact_ticks: int
    """Control ticks with the bracket in contact."""
    ticks: int
    """All control ticks measured."""
    physics_us: float
    """Bare physics per in-contact tick [µs CPU]: ``mj_step`` alone, replayed from the same
    model, state and inputs in the same run as the loop time."""
    loop_over_physics: float
    """Full loop time over bare physics per in-contact tick (issue 15's target: ≤ 2) [-]."""
    us_per_tick: dict[str, float]
    """Mean CPU cost per in-contact tick [µs]: physics, sensors (wrist F/T to the admittance
    input), admittance, ik, recorder, other, total
    (instrumented run; its total is a little above the plain run's)."""


class _Timed:
    """Wraps a callable and adds its CPU time [s] to ``acc[key]``."""

    def __init__(self, fn: Callable[..., object], acc: dict[str, float], key: str) -> None:
        self.fn, self.acc, self.key = fn, acc, key

    def __call__(self, *args: object, **kwargs: object) -> object:
        t0 = _clock()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.acc[self.key] += _clock() - t0


class _MujocoProxy:
    """Stands in for the ``mujoco`` module inside ``sim.world`` to time ``mj_step``."""

    def __init__(self, module: object, acc: dict[str, float]) -> None:
        self._module = module
        self.mj_step = _Timed(module.mj_step, acc, "physics")  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self._module, name)


def _run_insertion(
    world: World, seed: int, rate_hz: float, duration_s: float, instrument: bool
) -> dict[str, Any]:
    """One recorded scripted insertion; per-tick costs split by bracket contact."""
    import mujoco

    import sim.world as world_module
    from sim.planner import reset_world, scripted_insertion
    from sim.recorder import Recorder

    reset_world(world, seed)
    m = world.model
    fixture = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "fixture")
    is_bracket = m.geom_bodyid == world.scene.bracket_body
    is_env = m.geom_bodyid == fixture
    acc = dict.fromkeys(_PARTS, 0.0)
    seen = dict(acc)
    res: dict[str, Any] = {"ticks": 0, "contact_ticks": 0, "cpu": 0.0, "wall": 0.0}
    res["contact_cpu"] = 0.0
    res["dt"] = world.control_dt
    res |= {"contact_wall": 0.0, "parts": dict(acc), "bare": 0.0}
    recorder = Recorder(world, rate_hz=rate_hz)
    original = world_module.mujoco  # type: ignore[attr-defined]
    if instrument:
        world_module.mujoco = _MujocoProxy(original, acc)  # type: ignore[attr-defined]
        world.sensors.read = _Timed(world.sensors.read, acc, "sensors")  # type: ignore[method-assign, assignment]
        world.admittance.update = _Timed(world.admittance.update, acc, "admittance")  # type: ignore[method-assign, assignment]
        world.ik.step_unchecked = _Timed(world.ik.step_unchecked, acc, "ik")  # type: ignore[method-assign, assignment]
        world.admittance.set_readout = _Timed(world.admittance.set_readout, acc, "ik")  # type: ignore[method-assign, assignment]
    last = [0.0, 0.0]
    spec_all = mujoco.mjtState.mjSTATE_INTEGRATION  # physics, warm start and all inputs
    spec_in = mujoco.mjtState.mjSTATE_USER  # inputs: ctrl, applied forces, eq_active, mocap
    before, after = (np.empty(mujoco.mj_stateSize(m, spec_all)) for _ in range(2))
    inputs = np.empty(mujoco.mj_stateSize(m, spec_in))
    d = world.data
    mujoco.mj_getState(m, d, before, spec_all)

    def bare_physics() -> float:
        """CPU time [s] of this tick's ``mj_step`` replayed from the state before it."""
        mujoco.mj_getState(m, d, after, spec_all)
        mujoco.mj_getState(m, d, inputs, spec_in)
        qpos = d.qpos.copy()
        mujoco.mj_setState(m, d, before, spec_all)
        mujoco.mj_setState(m, d, inputs, spec_in)
        t0 = _clock()
        mujoco.mj_step(m, d, world.n_substeps)  # as ``World._tick`` calls it
        dt_cpu = _clock() - t0
        if not np.array_equal(d.qpos, qpos):
            raise RuntimeError("bench replay of mj_step did not reproduce the tick's state")
        mujoco.mj_setState(m, d, after, spec_all)  # derived quantities are the tick's own too
        return dt_cpu

    def on_tick(w: World) -> None:
        t0 = _clock() if instrument else 0.0  # (a clock read costs ~1 µs: only when needed)
        recorder.tick()
        cpu, wall = _clock(), time.perf_counter()
        acc["recorder"] += cpu - t0
        d_cpu, d_wall = cpu - last[0], wall - last[1]
        geoms = w.data.contact.geom[: w.data.ncon]
        touching = bool(
            np.any(is_bracket[geoms[:, 0]] & is_env[geoms[:, 1]])
            or np.any(is_bracket[geoms[:, 1]] & is_env[geoms[:, 0]])
        )
        res["ticks"] += 1
        res["cpu"] += d_cpu
        res["wall"] += d_wall
        if touching:
            res["contact_ticks"] += 1
            res["contact_cpu"] += d_cpu
            res["contact_wall"] += d_wall
            for k in _PARTS:
                res["parts"][k] += acc[k] - seen[k]
            if not instrument:
                res["bare"] += bare_physics()
        if not instrument:
            mujoco.mj_getState(m, d, before, spec_all)
        seen.update(acc)
        last[1] = time.perf_counter()
        last[0] = _clock()  # last: the CPU interval starts after the wall clock read

    try:
        world.set_mode("scripted")
        recorder.start(operator="bench")
        last[:] = _clock(), time.perf_counter()
        rng = np.random.default_rng(seed)
        scripted_insertion(world, rng, duration_s=duration_s, on_tick=on_tick)
        recorder.discard()
    finally:
        world_module.mujoco = original  # type: ignore[attr-defined]
        timed = (
            (world.sensors, "read"),
            (world.admittance, "update"),
            (world.ik, "step_unchecked"),
            (world.admittance, "set_readout"),
        )
        for obj, name in timed:
            obj.__dict__.pop(name, None)
        recorder.close()
    return res


def bench_insertion(
    *,
    scene: SceneKind = "bimanual",
    seed: int = 0,
    rate_hz: float = 100.0,
    repeat: int = 3,
    duration_s: float = 9.0,
) -> BenchResult:
    """Time the same scripted insertion ``repeat`` times plain (figures: the fastest run) and
    ``repeat`` times instrumented (breakdown: the fastest run)."""
    from sim.scene import SceneConfig
    from sim.world import World

    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")

    def run(instrument: bool) -> dict[str, Any]:
        world = World(SceneConfig(scene=scene))  # fresh: every run simulates the same motion
        return _run_insertion(world, seed, rate_hz, duration_s, instrument=instrument)

    plain = min((run(False) for _ in range(repeat)), key=lambda r: r["contact_cpu"])
    timed = min((run(True) for _ in range(repeat)), key=lambda r: r["contact_cpu"])
    unseen = [
        k
        for k in ("physics", "sensors", "admittance", "ik")
        if timed["contact_ticks"] and not timed["parts"][k]
    ]
    if unseen:
        raise RuntimeError(f"bench instrumentation saw no {unseen} calls: World._tick changed")
    dt = plain["dt"]
    n_timed = max(1, timed["contact_ticks"])
    us = {k: 1e6 * v / n_timed for k, v in timed["parts"].items()}
    us["total"] = 1e6 * timed["contact_cpu"] / n_timed
    us["other"] = us["total"] - sum(us[k] for k in _PARTS if k != "other")
    sim_contact = plain["contact_ticks"] * dt
    return BenchResult(
        rtf_contact=sim_contact / max(plain["contact_cpu"], 1e-12),
        rtf=plain["ticks"] * dt / max(plain["cpu"], 1e-12),
        rtf_contact_wall=sim_contact / max(plain["contact_wall"], 1e-12),
        physics_us=1e6 * plain["bare"] / max(1, plain["contact_ticks"]),
        loop_over_physics=plain["contact_cpu"] / max(plain["bare"], 1e-12),
        sim_s=plain["ticks"] * dt,
        contact_ticks=plain["contact_ticks"],
        ticks=plain["ticks"],
        us_per_tick=us,
    )


def format_bench(result: BenchResult) -> str:
    """Human-readable report of a `BenchResult`."""
    lines = [
        f"loop / bare physics, bracket in contact: {result.loop_over_physics:.2f}"
        f" (bare mj_step {result.physics_us:.1f} µs CPU per tick, same run)",
        f"real-time factor, bracket in contact: {result.rtf_contact:.2f}x CPU time"
        f" ({result.rtf_contact_wall:.2f}x wall), {result.contact_ticks} of {result.ticks} ticks",
        f"real-time factor, whole insertion ({result.sim_s:.2f} s sim): {result.rtf:.2f}x",
        "per in-contact tick [µs CPU]:",
    ]
    lines += [f"  {k:<10} {v:8.1f}" for k, v in result.us_per_tick.items()]
    return "\n".join(lines)
