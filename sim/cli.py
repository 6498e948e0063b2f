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
from sim.config_flags import ConfigFlags
from sim.errors import SimError
from sim.generate import GenerateConfig, generate_demos, record_scripted_demo
from sim.operator_params import APP_RECORD_HZ
from sim.vocabulary import SCENE_KINDS, SceneKind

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


_GENERATE_FLAGS = ConfigFlags(
    GenerateConfig,
    ("scene", "tolerance_mm", "n", "seed", "duration_s", "duration_jitter", "approach_end",
     "descent_start", "start_margin_m", "max_attempts", "operator", "operators", "modality",
     "assign"),
)  # fmt: skip
"""``bimanual demos generate``'s flags of `GenerateConfig` (``--rate-hz`` is explicit: its
default depends on ``--operator``)."""


def _cmd_generate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim.dataset import save_demos

    human = args.operator == "human"
    rate_hz = args.rate_hz if args.rate_hz is not None else (APP_RECORD_HZ if human else 100.0)
    try:
        config = _GENERATE_FLAGS.build(args, rate_hz=rate_hz)
        backend = backend_from_args(args, workers=args.workers)
    except BackendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SimError as exc:
        print(f"error: {_GENERATE_FLAGS.explain(str(exc))}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(
        total=config.n, desc="demos", unit="demo", file=sys.stderr, disable=args.no_progress
    ) as bar:
        try:
            demos, attempts = generate_demos(
                config, backend=backend, on_done=lambda _d: bar.update()
            )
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
    gen_help = "record demos: scripted Bézier insertions or synthetic human operators"
    gen = demos_sub.add_parser("generate", help=gen_help)
    _GENERATE_FLAGS.add_to(gen)
    gen.add_argument(
        "--rate-hz", type=float, default=None,
        help=f"recording rate [Hz] (default 100; the app's {APP_RECORD_HZ:g} for --operator human)",
    )  # fmt: skip
    gen.add_argument("--out", required=True, metavar="DIR", help="writes DIR/demos.hdf5")
    gen.add_argument("--workers", type=int, default=1, help="worker processes")
    gen.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(gen)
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
