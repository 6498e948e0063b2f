"""``bimanual demos generate`` (scripted Bézier demos or synthetic operators) and
``bimanual sim bench`` (speed).

The work lives in `sim.generate` and `sim.bench`; this module parses arguments and prints.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sim.backends import BackendError, add_backend_arguments, backend_from_args
from sim.bench import BenchResult, bench_insertion, format_bench
from sim.generate import GenerateConfig, generate_demos, record_scripted_demo
from sim.operator_params import APP_RECORD_HZ
from sim.vocabulary import SCENE_KINDS, START_MARGIN_M, TOLERANCE_MM, SceneKind

__all__ = [
    "BenchResult",
    "GenerateConfig",
    "SceneKind",
    "bench_insertion",
    "format_bench",
    "generate_demos",
    "record_scripted_demo",
    "register",
]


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
    if not 0.0 < args.descent_start <= args.approach_end < 1.0:
        print(
            "error: expected 0 < --descent-start <= --approach-end < 1, "
            f"got {args.descent_start} and {args.approach_end}",
            file=sys.stderr,
        )
        return 2
    if args.start_margin not in START_MARGIN_M:
        print(
            f"error: --start-margin must be in {START_MARGIN_M}, got {args.start_margin}",
            file=sys.stderr,
        )
        return 2
    if args.duration * (1.0 - args.duration_jitter) < 3.0:
        print("error: the shortest --duration (with jitter) must be >= 3 s", file=sys.stderr)
        return 2
    problem = _scene_problem(args.scene, args.tolerance, args.start_margin)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    human = args.operator == "human"
    if human and args.operators < 1:
        print(f"error: --operators must be >= 1, got {args.operators}", file=sys.stderr)
        return 2
    rate_hz = args.rate_hz if args.rate_hz is not None else (APP_RECORD_HZ if human else 100.0)
    config = GenerateConfig(
        scene=args.scene,
        tolerance_mm=args.tolerance,
        n=args.n,
        seed=args.seed,
        duration_s=args.duration,
        duration_jitter=args.duration_jitter,
        start_margin_m=args.start_margin,
        approach_end=args.approach_end,
        descent_start=args.descent_start,
        rate_hz=rate_hz,
        max_attempts=args.max_attempts,
        operator=args.operator,
        operators=args.operators,
        modality=args.modality,
        assign=args.assign,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=config.n, desc="demos", unit="demo", file=sys.stderr) as bar:
        try:
            demos, attempts = generate_demos(
                config, backend=backend_from_args(args, workers=args.workers),
                on_done=lambda _d: bar.update(),
            )  # fmt: skip
        except BackendError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    n_ok = sum(bool(d.attrs["success"]) for d in demos)
    if not demos:
        print(f"error: all {attempts} attempts diverged; nothing written", file=sys.stderr)
        return 1
    env_kwargs: dict[str, object] = {
        "scene": config.scene,
        "tolerance_mm": config.tolerance_mm,
        "start_margin_m": float(config.start_margin_m),  # every demo's attrs carry it too
        "rate_hz": config.rate_hz,
    }
    if human:
        env_kwargs |= {"operator": "human", "modality": config.modality}
        env_kwargs |= {"operators": config.operators, "assign": config.assign}
    path = save_demos(out / "demos.hdf5", demos, env_kwargs=env_kwargs)
    print(f"successful: {n_ok}/{config.n} demos ({attempts} attempts), written to {path}")
    if human:
        lengths = np.array([float(d.obs["time"][-1, 0]) for d in demos])
        print(f"demo length: mean {lengths.mean():.1f} s, std {lengths.std():.1f} s, "
              f"min {lengths.min():.1f} s, max {lengths.max():.1f} s")  # fmt: skip
    return 0 if n_ok == config.n else 1


def _cmd_export(args: argparse.Namespace) -> int:
    from sim.dataset import DemoFileError, load_demos
    from sim.lerobot_export import ExportError, export_lerobot

    try:
        demo_file = load_demos(args.demos)
        demos = list(demo_file) if args.include_failed else list(demo_file.subset("successful"))
        images = None
        if args.camera:
            from sim.overhead_camera import CameraError, render_demos

            try:
                images = render_demos(demos, workers=args.workers)
            except CameraError as exc:
                print(f"error: --camera: {exc}", file=sys.stderr)
                return 2
        done = export_lerobot(demos, args.out, images=images)
    except (DemoFileError, ExportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"LeRobot dataset: {done.episodes} episodes, {done.frames} frames at {done.fps} Hz "
          f"→ {done.root}")  # fmt: skip
    return 0


def _scene_problem(scene: str, tolerance_mm: float, start_margin_m: float) -> str | None:
    """What is wrong with the scene options, named as flags (before any work starts)."""
    from sim.scene import SceneConfig, SceneConfigError

    config = SceneConfig(scene=scene, tolerance_mm=tolerance_mm, start_margin_m=start_margin_m)  # type: ignore[arg-type]
    try:
        config.validate()
    except SceneConfigError as exc:
        text = str(exc).replace("tolerance_mm", "--tolerance [mm]")
        return text.replace("start_margin_m", "--start-margin")
    return None


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.repeat < 1:
        print(f"error: --repeat must be >= 1, got {args.repeat}", file=sys.stderr)
        return 2
    result = bench_insertion(
        scene=args.scene, seed=args.seed, repeat=args.repeat, duration_s=args.duration
    )
    print(json.dumps(asdict(result)) if args.json else format_bench(result))
    return 0


_SCENE_HELP = "bimanual (UR5 + UR10 carry the bracket) or single (UR5 alone); default bimanual"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``demos generate`` and ``sim bench`` to the ``bimanual`` parser."""
    demos = sub.add_parser("demos", help="demonstrations (robomimic HDF5): generate, export")
    demos_sub = demos.add_subparsers(dest="demos_command", required=True, metavar="ACTION")
    gen = demos_sub.add_parser("generate", help="record scripted Bézier insertions")
    gen.add_argument("--scene", choices=SCENE_KINDS, default="bimanual", help=_SCENE_HELP)
    gen.add_argument(
        "--tolerance", type=float, default=1.0, metavar="MM",
        help=f"diametral grommet/peg clearance [mm], in {TOLERANCE_MM} (default 1)",
    )  # fmt: skip
    gen.add_argument("--n", type=int, default=30, help="number of demos")
    gen.add_argument("--seed", type=int, default=0, help="master seed of start poses (default 0)")
    gen.add_argument("--out", required=True, metavar="DIR", help="writes DIR/demos.hdf5")
    gen.add_argument("--workers", type=int, default=1, help="worker processes")
    add_backend_arguments(gen)
    gen.add_argument("--duration", type=float, default=9.0, help="insertion duration [s]")
    gen.add_argument(
        "--duration-jitter", type=float, default=0.0, help="duration spread, fraction [-]"
    )
    gen.add_argument(
        "--approach-end", type=float, default=0.85, metavar="F",
        help="fraction of the approach + descent time at which the Bézier approach ends",
    )  # fmt: skip
    gen.add_argument(
        "--descent-start", type=float, default=0.7, metavar="F",
        help="fraction at which the descent starts (< --approach-end: they overlap)",
    )  # fmt: skip
    gen.add_argument(
        "--start-margin", type=float, default=0.01, metavar="M",
        help="bracket start randomised within ± this [m] (0.03: Table I's extended dataset)",
    )  # fmt: skip
    gen.add_argument(
        "--rate-hz", type=float, default=None,
        help=f"recording rate [Hz] (default 100; the app's {APP_RECORD_HZ:g} for --operator human)",
    )  # fmt: skip
    gen.add_argument("--max-attempts", type=int, default=3, help="tries per demo")
    gen.add_argument(
        "--operator", choices=("scripted", "human"), default="scripted",
        help="scripted Bézier demos, or synthetic people through the page's inputs (sim.operator)",
    )  # fmt: skip
    gen.add_argument("--operators", type=int, default=8, help="people (--operator human)")
    gen.add_argument(
        "--modality", choices=("space_mouse", "kinesthetic"), default="space_mouse",
        help="their input device (--operator human)",
    )  # fmt: skip
    gen.add_argument(
        "--assign", choices=("round_robin", "blocks"), default="round_robin",
        help="how demos are shared among the people (--operator human)",
    )  # fmt: skip
    gen.set_defaults(func=_cmd_generate)
    exp = demos_sub.add_parser("export", help="write demos in another dataset format")
    exp.add_argument("--demos", required=True, metavar="DEMOS.hdf5", help="robomimic demo file")
    fmt_help = "lerobot: LeRobot's v3.0 folder, LeRobotDataset(repo_id, root=DIR)"
    exp.add_argument("--format", choices=("lerobot",), default="lerobot", help=fmt_help)
    exp.add_argument("--out", required=True, metavar="DIR", help="new dataset folder")
    cam_help = "add an overhead camera stream rendered offscreen (MUJOCO_GL, default egl)"
    exp.add_argument("--camera", action="store_true", help=cam_help)
    exp.add_argument("--workers", type=int, default=1, help="rendering processes (--camera)")
    exp.add_argument("--include-failed", action="store_true",
                     help="export every demo, not only mask/successful")  # fmt: skip
    exp.set_defaults(func=_cmd_export)
    sim = sub.add_parser("sim", help="simulator tools")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, metavar="ACTION")
    bench = sim_sub.add_parser("bench", help="real-time factor of the insertion loop")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument("--scene", choices=SCENE_KINDS, default="bimanual", help=_SCENE_HELP)
    bench.add_argument("--seed", type=int, default=0, help="start-pose seed (default 0)")
    bench.add_argument("--repeat", type=int, default=3, help="runs; the fastest counts")
    bench.add_argument("--duration", type=float, default=9.0, help="insertion duration [s]")
    bench.set_defaults(func=_cmd_bench)
