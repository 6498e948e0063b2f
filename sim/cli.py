"""``bimanual demos generate`` (scripted Bézier demos) and ``bimanual sim bench`` (speed).

Generation follows the paper's "Data Collection": each demo is a waypoint pick-up (not recorded)
followed by the planner's randomised Bézier approach + insertion + release, driven through both
admittance controllers and IK, and recorded at a fixed sim-time rate. Every demo index has its own
seed (``SeedSequence([seed, index, attempt])``), so the output does not depend on ``--workers``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    from sim.dataset import Demo
    from sim.world import World

SceneKind = Literal["bimanual", "single"]


@dataclass(frozen=True, kw_only=True)
class GenerateConfig:
    """What ``bimanual demos generate`` produces."""

    scene: SceneKind = "bimanual"
    """Scene to record in."""
    tolerance_mm: float = 1.0
    """Diametral clearance [mm]; the paper trains on the 1 mm bracket."""
    n: int = 30
    """Number of demos (paper: 30)."""
    seed: int = 0
    """Master seed; demo i, attempt a uses ``SeedSequence([seed, i, a])``."""
    duration_s: float = 9.0
    """Scripted approach + insertion + release duration [s] (sim time)."""
    duration_jitter: float = 0.0
    """Per-demo duration drawn uniformly in ``duration_s · (1 ± jitter)`` [-] (0: the paper's
    curvature-only randomisation)."""
    rate_hz: float = 100.0
    """Recording rate [Hz] (sim time)."""
    max_attempts: int = 3
    """Attempts per demo before keeping a failed one (marked ``success=False``)."""


def _world(scene: SceneKind, tolerance_mm: float) -> World:
    """A freshly built world (≈0.1 s): ``World.reset(seed)`` alone is not history-free (the IK
    seed of the pre-grasp pose carries over), and demos must not depend on generation order."""
    from sim.scene import SceneConfig
    from sim.world import World

    return World(SceneConfig(scene=scene, tolerance_mm=tolerance_mm))


def record_scripted_demo(config: GenerateConfig, index: int, attempt: int = 0) -> Demo | None:
    """Pick up, then record one scripted insertion; ``attrs["success"]`` tells the outcome.

    Returns None when the world reset itself (divergence) during the demo.
    """
    from sim.planner import scripted_insertion
    from sim.recorder import Recorder

    world = _world(config.scene, config.tolerance_mm)
    seq = np.random.SeedSequence([config.seed, index, attempt])
    reset_seed = int(seq.generate_state(1)[0] & 0x7FFFFFFF)
    world.reset(reset_seed, pick_up=True)
    world.set_mode("scripted")
    world.phase_gt = 0.0
    recorder = Recorder(world, rate_hz=config.rate_hz)
    try:
        recorder.start(
            operator="scripted",
            scene=config.scene,
            tolerance_mm=float(config.tolerance_mm),
            start_margin_m=float(world.config.start_margin_m),
            seed=reset_seed,
            demo_index=index,
            attempt=attempt,
        )
        rng = np.random.default_rng(seq)
        stretch = 1.0 + config.duration_jitter * rng.uniform(-1.0, 1.0)
        ok = scripted_insertion(
            world,
            rng,
            duration_s=config.duration_s * stretch,
            on_tick=lambda _w: recorder.tick(),
        )
        if not recorder.recording:  # the world reset itself (divergence) mid-demo
            return None
        demo = recorder.stop()
    finally:
        recorder.close()
    demo.attrs["success"] = bool(ok and demo.attrs["success"])
    return demo


def _generate_one(config: GenerateConfig, index: int) -> tuple[int, Demo | None, int]:
    """Demo ``index`` after up to ``max_attempts`` tries: (index, demo or None, attempts used).

    Keeps the first successful attempt, else the last failed one that finished.
    """
    kept: Demo | None = None
    for attempt in range(config.max_attempts):
        demo = record_scripted_demo(config, index, attempt)
        kept = demo if demo is not None else kept
        if demo is not None and demo.attrs["success"]:
            break
    return index, kept, attempt + 1


def generate_demos(
    config: GenerateConfig,
    *,
    workers: int = 1,
    on_done: Callable[[Demo | None], None] | None = None,
) -> tuple[list[Demo], int]:
    """The demos in index order (one per index unless every attempt diverged) and the total
    number of attempts; ``on_done`` is called once per index (with None for a lost index)."""
    results: dict[int, tuple[Demo | None, int]] = {}

    def collect(index: int, demo: Demo | None, attempts: int) -> None:
        results[index] = (demo, attempts)
        if on_done is not None:
            on_done(demo)

    if workers <= 1:
        for i in range(config.n):
            collect(*_generate_one(config, i))
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_generate_one, config, i) for i in range(config.n)]
            for future in as_completed(futures):
                collect(*future.result())
    demos = [d for i in range(config.n) if (d := results[i][0]) is not None]
    return demos, sum(results[i][1] for i in range(config.n))


def _cmd_generate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim.dataset import save_demos

    if args.n < 1 or args.workers < 1 or args.max_attempts < 1:
        print("error: --n, --workers and --max-attempts must be >= 1", file=sys.stderr)
        return 2
    if not 0.0 <= args.duration_jitter < 0.5:
        print(
            f"error: --duration-jitter must be in [0, 0.5), got {args.duration_jitter}",
            file=sys.stderr,
        )
        return 2
    if args.duration * (1.0 - args.duration_jitter) < 3.0:
        print("error: the shortest --duration (with jitter) must be >= 3 s", file=sys.stderr)
        return 2
    config = GenerateConfig(
        scene=args.scene,
        tolerance_mm=args.tolerance,
        n=args.n,
        seed=args.seed,
        duration_s=args.duration,
        duration_jitter=args.duration_jitter,
        rate_hz=args.rate_hz,
        max_attempts=args.max_attempts,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=config.n, desc="demos", unit="demo", file=sys.stderr) as bar:
        demos, attempts = generate_demos(
            config, workers=args.workers, on_done=lambda _d: bar.update()
        )
    n_ok = sum(bool(d.attrs["success"]) for d in demos)
    if not demos:
        print(f"error: all {attempts} attempts diverged; nothing written", file=sys.stderr)
        return 1
    env_kwargs = {
        "scene": config.scene,
        "tolerance_mm": config.tolerance_mm,
        "start_margin_m": float(demos[0].attrs["start_margin_m"]),
        "rate_hz": config.rate_hz,
    }
    path = save_demos(out / "demos.hdf5", demos, env_kwargs=env_kwargs)
    print(f"successful: {n_ok}/{config.n} demos ({attempts} attempts), written to {path}")
    return 0 if n_ok == config.n else 1


# --- benchmark -----------------------------------------------------------------------------------

_PARTS = ("physics", "admittance", "ik", "recorder", "other")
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
    us_per_tick: dict[str, float]
    """Mean CPU cost per in-contact tick [µs]: physics, admittance, ik, recorder, other, total
    (instrumented run; its total is a little above the plain run's)."""


class _Timed:
    """Wraps a callable and adds its CPU time [s] to ``acc[key]``."""

    def __init__(self, fn: Callable, acc: dict[str, float], key: str) -> None:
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
) -> dict:
    """One recorded scripted insertion; per-tick costs split by bracket contact."""
    import mujoco

    import sim.world as world_module
    from sim.planner import scripted_insertion
    from sim.recorder import Recorder

    world.reset(seed, pick_up=True)
    m = world.model
    fixture = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "fixture")
    is_bracket = m.geom_bodyid == world.scene.bracket_body
    is_env = m.geom_bodyid == fixture
    acc = dict.fromkeys(_PARTS, 0.0)
    seen = dict(acc)
    res = {"ticks": 0, "contact_ticks": 0, "cpu": 0.0, "wall": 0.0, "contact_cpu": 0.0}
    res["dt"] = world.control_dt
    res |= {"contact_wall": 0.0, "parts": dict(acc)}
    recorder = Recorder(world, rate_hz=rate_hz)
    original = world_module.mujoco
    if instrument:
        world_module.mujoco = _MujocoProxy(original, acc)  # type: ignore[assignment]
        world.admittance.update = _Timed(world.admittance.update, acc, "admittance")  # type: ignore[method-assign]
        world.ik.step_unchecked = _Timed(world.ik.step_unchecked, acc, "ik")  # type: ignore[method-assign]
    last = [0.0, 0.0]

    def on_tick(w: World) -> None:
        t0 = _clock()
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
        seen.update(acc)
        last[:] = _clock(), time.perf_counter()

    try:
        world.set_mode("scripted")
        recorder.start(operator="bench")
        last[:] = _clock(), time.perf_counter()
        rng = np.random.default_rng(seed)
        scripted_insertion(world, rng, duration_s=duration_s, on_tick=on_tick)
        recorder.discard()
    finally:
        world_module.mujoco = original  # type: ignore[assignment]
        for obj, name in ((world.admittance, "update"), (world.ik, "step_unchecked")):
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

    def run(instrument: bool) -> dict:
        world = World(SceneConfig(scene=scene))  # fresh: every run simulates the same motion
        return _run_insertion(world, seed, rate_hz, duration_s, instrument=instrument)

    plain = min((run(False) for _ in range(repeat)), key=lambda r: r["contact_cpu"])
    timed = min((run(True) for _ in range(repeat)), key=lambda r: r["contact_cpu"])
    unseen = [
        k
        for k in ("physics", "admittance", "ik")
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
        sim_s=plain["ticks"] * dt,
        contact_ticks=plain["contact_ticks"],
        ticks=plain["ticks"],
        us_per_tick=us,
    )


def format_bench(result: BenchResult) -> str:
    """Human-readable report of a `BenchResult`."""
    lines = [
        f"real-time factor, bracket in contact: {result.rtf_contact:.2f}x CPU time"
        f" ({result.rtf_contact_wall:.2f}x wall), {result.contact_ticks} of {result.ticks} ticks",
        f"real-time factor, whole insertion ({result.sim_s:.2f} s sim): {result.rtf:.2f}x",
        "per in-contact tick [µs CPU]:",
    ]
    lines += [f"  {k:<10} {v:8.1f}" for k, v in result.us_per_tick.items()]
    return "\n".join(lines)


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.repeat < 1:
        print(f"error: --repeat must be >= 1, got {args.repeat}", file=sys.stderr)
        return 2
    result = bench_insertion(
        scene=args.scene, seed=args.seed, repeat=args.repeat, duration_s=args.duration
    )
    print(json.dumps(asdict(result)) if args.json else format_bench(result))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demos generate`` and ``sim bench`` to the ``bimanual`` parser."""
    demos = sub.add_parser("demos", help="scripted demonstrations (robomimic HDF5)")
    demos_sub = demos.add_subparsers(dest="demos_command", required=True, metavar="ACTION")
    gen = demos_sub.add_parser("generate", help="record scripted Bézier insertions")
    gen.add_argument("--scene", choices=("single", "bimanual"), default="bimanual")
    gen.add_argument("--tolerance", type=float, default=1.0, metavar="MM", help="clearance [mm]")
    gen.add_argument("--n", type=int, default=30, help="number of demos")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--out", required=True, metavar="DIR", help="writes DIR/demos.hdf5")
    gen.add_argument("--workers", type=int, default=1, help="worker processes")
    gen.add_argument("--duration", type=float, default=9.0, help="insertion duration [s]")
    gen.add_argument(
        "--duration-jitter", type=float, default=0.0, help="duration spread, fraction [-]"
    )
    gen.add_argument("--rate-hz", type=float, default=100.0, help="recording rate [Hz]")
    gen.add_argument("--max-attempts", type=int, default=3, help="tries per demo")
    gen.set_defaults(func=_cmd_generate)
    sim = sub.add_parser("sim", help="simulator tools")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, metavar="ACTION")
    bench = sim_sub.add_parser("bench", help="real-time factor of the insertion loop")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument("--scene", choices=("single", "bimanual"), default="bimanual")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--repeat", type=int, default=3, help="runs; the fastest counts")
    bench.add_argument("--duration", type=float, default=9.0, help="insertion duration [s]")
    bench.set_defaults(func=_cmd_bench)
