"""Sub-commands of this package for the ``bimanual`` command line.

``bimanual eval``: train models and run closed-loop trials (see :mod:`learning.evaluate`);
``bimanual model train``: fit one model on a demo file and save it (npz + JSON).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from learning.episode import POLICY_HZ, EpisodeSettings
from learning.kinds import MODEL_KINDS, OBSERVE_GROUP_NAMES
from sim.backends import BackendError, add_backend_arguments
from sim.vocabulary import LAYOUT_PUSH_DIRECTIONS, SCENE_KINDS

_OBSERVE_HELP = (
    "observed modalities, a comma-separated subset of joints,ft,bracket"
    " (e.g. joints or joints,ft; default joints,ft)"
)
_TIMEOUT_HELP = "per-trial timeout [s], raised to 2.5 × the longest training demo"
_BASIS_HELP = "basis functions per dimension (default 10)"


def _csv(choices: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    def parse(text: str) -> tuple[str, ...]:
        items = tuple(s.strip() for s in text.split(",") if s.strip())
        bad = [s for s in items if s not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated subset of {','.join(choices)}, got {text!r}"
            )
        return items

    return parse


_OBSERVED = _csv(OBSERVE_GROUP_NAMES)


def _window(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START,END in seconds, e.g. 4.5,7.5, got {text!r}"
        ) from None
    if not 0 <= lo < hi:
        raise argparse.ArgumentTypeError(f"expected 0 <= START < END, got {text!r}")
    return lo, hi


def _cmd_eval(args: argparse.Namespace) -> int:
    from learning.errors import LearningError
    from learning.evaluate import EvalConfig, evaluate

    overrides = {}
    if args.lookahead is not None:
        overrides["lookahead"] = args.lookahead
    if args.noise_scale is not None:
        overrides["noise_scale"] = args.noise_scale
    if args.phase_noise_scale is not None:
        overrides["phase_noise_scale"] = args.phase_noise_scale
    if args.velocity_reversion is not None:
        overrides["velocity_reversion_s"] = args.velocity_reversion or None  # 0: constant φ̇
    if args.ensemble_size is not None:
        overrides["ensemble_size"] = args.ensemble_size
    if args.velocity_range is not None:
        lo, hi = (float(v) for v in args.velocity_range.split(","))
        overrides["velocity_range"] = (lo, hi)
    try:
        config = EvalConfig(
            scene=args.scene, models=args.models, trials=args.trials, seed=args.seed,
            tolerance_mm=args.tolerance, disturbance=args.disturbance,
            push_mean_n=args.push_mean, push_var_n2=args.push_var,
            push_start_s=args.push_window[0], push_end_s=args.push_window[1],
            push_direction=args.push_direction,
            varied_start=args.varied_start, observe=args.observe, train_path=args.train,
            n_demos=args.n_demos, n_basis=args.n_basis, workers=args.workers,
            policy_hz=args.policy_hz, policy_overrides=overrides,
            backend=args.backend, ray_address=args.ray_address,
            episode=EpisodeSettings(timeout_s=args.timeout, reference_feedforward=args.feedforward),
        )  # fmt: skip
        if args.push_sweep is not None:
            from learning.sweep import parse_starts, push_sweep

            sweep = push_sweep(config, parse_starts(args.push_sweep), args.out)
            print(f"sweep written to {args.out}/sweep.json, sweep.md")
            return 0 if sweep["windows"] else 1
        result = evaluate(config, args.out, progress=not args.no_progress)
    except (LearningError, BackendError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"results written to {args.out}/results.json, results.csv, phase_*.png")
    return 0 if result["trials"] else 1


def _cmd_train(args: argparse.Namespace) -> int:
    from learning.errors import LearningError
    from learning.registry import train
    from sim.dataset import DemoFileError, load_demos

    try:
        demos = [d for d in load_demos(args.demos) if bool(d.attrs.get("success", True))]
        tm = train(args.kind, demos, observe=args.observe, seed=args.seed, n_basis=args.n_basis)
        path = tm.save(args.out)
    except (LearningError, DemoFileError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.kind} model on {len(demos)} demos, observing {len(tm.observed)} dims → {path}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from learning.errors import LearningError
    from learning.reproduce import ReproduceConfig, reproduce
    from sim.backends import backend_from_args

    try:
        config = ReproduceConfig(
            trials=args.trials, n_demos=args.n_demos, seed=args.seed, eval_seed=args.eval_seed,
            collections=args.collections, tables=args.tables, timeout_s=args.timeout,
            backend=backend_from_args(args, workers=args.workers), progress=not args.no_progress,
            resume=args.resume,
        )  # fmt: skip
        reproduce(config, args.out)
    except (LearningError, BackendError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {args.out}/report.md")
    return 0


def _tables(text: str) -> tuple[int, ...]:
    return tuple(int(t) for t in _csv(("1", "2"))(text))


def _register_reproduce(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    import os

    from learning.reproduce import COLLECTIONS

    p = sub.add_parser("reproduce", help="the paper's Tables I and II into one markdown report")
    p.add_argument("--out", required=True, metavar="DIR", help="datasets, runs and report.md")
    p.add_argument("--trials", type=int, default=30, help="trials per model and row (paper: 30)")
    p.add_argument("--n-demos", type=int, default=30, help="demos per training dataset")
    p.add_argument("--seed", type=int, default=21, help="dataset seed (default 21, held out)")
    p.add_argument("--eval-seed", type=int, default=31, help="evaluation seed (default 31)")
    p.add_argument("--collections", type=_csv(COLLECTIONS), default=COLLECTIONS,
                   help="demo collections, a subset of " + ",".join(COLLECTIONS))  # fmt: skip
    p.add_argument("--tables", type=_tables, default=(1, 2), help="paper tables: 1,2 (default)")
    p.add_argument("--timeout", type=float, default=EpisodeSettings.timeout_s, help=_TIMEOUT_HELP)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="processes (default: all cores)")  # fmt: skip
    add_backend_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse conditions evaluated into DIR with the same settings",
    )
    p.set_defaults(func=_cmd_reproduce)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add this package's sub-commands to the ``bimanual`` parser."""
    p = sub.add_parser("eval", help="evaluate learned policies in closed loop (paper Table II)")
    p.add_argument("--scene", choices=SCENE_KINDS, default="single",
                   help="bimanual (UR5 + UR10) or single (UR5 alone); default single")  # fmt: skip
    p.add_argument("--models", type=_csv(MODEL_KINDS), default=("enbip", "promp"),
                   help="comma-separated model kinds")  # fmt: skip
    p.add_argument("--trials", type=int, default=30, help="closed-loop trials per model")
    p.add_argument("--seed", type=int, default=0, help="seed of start poses and pushes")
    p.add_argument("--tolerance", type=float, default=None, metavar="MM",
                   help="test bracket clearance [mm] (default: 5 single, 6 bimanual)")  # fmt: skip
    p.add_argument("--disturbance", choices=("none", "push"), default="none",
                   help="push: the paper's push on the gripper (default none)")  # fmt: skip
    p.add_argument("--push-mean", type=float, default=1.75, metavar="N", help="mean push [N]")
    p.add_argument("--push-var", type=float, default=0.5, metavar="N2",
                   help="variance of the push magnitude [N²] (paper: 0.5)")  # fmt: skip
    p.add_argument("--push-window", type=_window, default=(4.5, 7.5), metavar="START,END",
                   help="push start and end [s] after the run begins (paper: 4.5,7.5)")  # fmt: skip
    dir_help = "horizontal push direction: against the approach (paper) or across it"
    p.add_argument("--push-direction", choices=LAYOUT_PUSH_DIRECTIONS, default="backwards",
                   help=dir_help)  # fmt: skip
    p.add_argument("--varied-start", action="store_true", help="bracket start within ±3 cm")
    p.add_argument(
        "--observe", type=_csv(OBSERVE_GROUP_NAMES), default=("joints", "ft"), help=_OBSERVE_HELP
    )
    train_help = "demos to train on (default: 30 generated scripted 1 mm demos)"
    p.add_argument("--train", default=None, metavar="DEMOS.hdf5", help=train_help)
    p.add_argument("--n-demos", type=int, default=30, help="scripted demos without --train")
    p.add_argument("--n-basis", type=int, default=10, help=_BASIS_HELP)
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    add_backend_arguments(p)
    p.add_argument("--policy-hz", type=float, default=POLICY_HZ, help="policy query rate [Hz]")
    p.add_argument("--timeout", type=float, default=EpisodeSettings.timeout_s, help=_TIMEOUT_HELP)
    p.add_argument("--lookahead", type=float, default=None, help="control lookahead [s]")
    p.add_argument("--noise-scale", type=float, default=None, help="multiplier of R")
    pn_help = "EnBIP: multiplier of the phase process noise q fitted from the demos"
    p.add_argument("--phase-noise-scale", type=float, default=None, help=pn_help)
    vrev_help = "EnBIP: phase-velocity reversion time constant [s] (0: constant velocity)"
    p.add_argument("--velocity-reversion", type=float, default=None, metavar="S", help=vrev_help)
    p.add_argument("--ensemble-size", type=int, default=None, help="EnBIP ensemble size E")
    vr_help = "EnBIP phase-velocity bounds, multiples of the mean demo velocity"
    p.add_argument("--velocity-range", default=None, metavar="LO,HI", help=vr_help)
    sweep_help = "evaluate with the push window moved to each START [s] (START:STOP:STEP or a,b,c)"
    p.add_argument("--push-sweep", default=None, metavar="STARTS", help=sweep_help)
    ff_help = (
        "feed the references' velocity forward to the admittance, as the app does "
        "(default: on for demos made through the page's inputs, off for scripted ones)"
    )
    p.add_argument("--feedforward", action=argparse.BooleanOptionalAction, default=None,
                   help=ff_help)  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, metavar="DIR", help="results.json, results.csv, plots")
    p.set_defaults(func=_cmd_eval)
    _register_reproduce(sub)

    m = sub.add_parser("model", help="learned models")
    msub = m.add_subparsers(dest="model_command", required=True, metavar="ACTION")
    t = msub.add_parser("train", help="fit a model on a demo file and save it (npz + JSON)")
    t.add_argument("--kind", choices=MODEL_KINDS, default="enbip",
                   help="enbip, promp (fixed phase), promp_dtw or bc (default enbip)")  # fmt: skip
    t.add_argument("--demos", required=True, metavar="DEMOS.hdf5",
                   help="robomimic demo file; its successful demos (≥ 2) are used")  # fmt: skip
    t.add_argument(
        "--observe", type=_csv(OBSERVE_GROUP_NAMES), default=("joints", "ft"), help=_OBSERVE_HELP
    )
    t.add_argument("--n-basis", type=int, default=10, help=_BASIS_HELP)
    t.add_argument("--seed", type=int, default=0, help="seed of the model's ensemble")
    t.add_argument("--out", required=True, metavar="MODEL.npz", help="model file (npz + JSON)")
    t.set_defaults(func=_cmd_train)
