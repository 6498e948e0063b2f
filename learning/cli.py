"""Sub-commands of this package for the ``bimanual`` command line.

``bimanual eval``: train models and run closed-loop trials (see :mod:`learning.evaluate`);
``bimanual model train``: fit one model on a demo file and save it (npz + JSON).
"""

from __future__ import annotations

import argparse
import sys
from functools import cache
from typing import TYPE_CHECKING, Any

from learning.episode import EpisodeSettings
from learning.kinds import MODEL_KINDS, OBSERVE_GROUP_NAMES
from sim.backends import BackendError, add_backend_arguments
from sim.config_flags import ConfigFlags, comma_list

if TYPE_CHECKING:
    from learning.evaluate import EvalConfig
    from learning.registry import PolicySettings
    from learning.reproduce import ReproduceConfig

_OBSERVE_HELP = (
    "observed modalities, a comma-separated subset of joints,ft,bracket"
    " (e.g. joints or joints,ft; default joints,ft)"
)
_BASIS_HELP = "basis functions per dimension (default 10)"


@cache
def _eval_flags() -> tuple[
    ConfigFlags[EvalConfig], ConfigFlags[EpisodeSettings], ConfigFlags[PolicySettings]
]:
    """``bimanual eval``'s flags: `EvalConfig` fields, its `EpisodeSettings` and the
    `PolicySettings` overrides (given ones only)."""
    from learning.evaluate import EvalConfig
    from learning.registry import PolicySettings

    config = ConfigFlags(
        EvalConfig,
        ("scene", "models", "trials", "seed", "tolerance_mm", "disturbance", "push_mean_n",
         "push_var_n2", "push_direction", "push_trigger", "varied_start", "observe", "train_path",
         "n_demos", "n_basis", "workers", "backend", "ray_address", "policy_hz"),
        rename={"train_path": "--train"},
        metavars={"train_path": "DEMOS.hdf5", "ray_address": "ADDR"},
    )  # fmt: skip
    episode = ConfigFlags(
        EpisodeSettings, ("timeout_s", "reference_feedforward"),
        rename={"reference_feedforward": "--feedforward"},
    )  # fmt: skip
    policy = ConfigFlags(
        PolicySettings,
        ("lookahead", "noise_scale", "phase_noise_scale", "velocity_reversion_s",
         "learned_rate", "ensemble_size", "velocity_range", "reference_lead_s"),
        notes={"velocity_reversion_s": "0: constant velocity; demos: their mean duration"},
        metavars={"velocity_range": "LO,HI"},
        optional=True,
    )  # fmt: skip
    return config, episode, policy


def _window(text: str) -> tuple[float, float]:
    """``START,END`` [s] (`EvalConfig` checks the window)."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START,END in seconds, e.g. 4.5,7.5, got {text!r}"
        ) from None
    return lo, hi


def _explain(message: str, *flag_sets: ConfigFlags[Any]) -> str:
    for flags in flag_sets:
        message = flags.explain(message)
    return message


def _cmd_eval(args: argparse.Namespace) -> int:
    from learning.errors import LearningError
    from learning.evaluate import evaluate

    config_flags, episode_flags, policy_flags = _eval_flags()
    overrides = policy_flags.values(args)
    if overrides.get("velocity_reversion_s") == 0:
        overrides["velocity_reversion_s"] = None  # constant φ̇
    try:
        config = config_flags.build(
            args,
            push_start_s=args.push_window[0],
            push_end_s=args.push_window[1],
            policy_overrides=overrides,
            episode=episode_flags.build(args),
        )
        if args.push_sweep is not None:
            from learning.sweep import parse_starts, push_sweep

            sweep = push_sweep(config, parse_starts(args.push_sweep), args.out)
            print(f"sweep written to {args.out}/sweep.json, sweep.md")
            return 0 if sweep["windows"] else 1
        result = evaluate(config, args.out, progress=not args.no_progress)
    except (LearningError, BackendError) as exc:
        print(f"error: {_explain(str(exc), config_flags, episode_flags)}", file=sys.stderr)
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


@cache
def _reproduce_flags() -> ConfigFlags[ReproduceConfig]:
    from learning.reproduce import ReproduceConfig

    fields = ("trials", "n_demos", "seed", "eval_seed", "collections", "tables", "timeout_s")
    return ConfigFlags(ReproduceConfig, (*fields, "progress", "resume"))


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from learning.errors import LearningError
    from learning.reproduce import reproduce
    from sim.backends import backend_from_args

    flags = _reproduce_flags()
    try:
        config = flags.build(args, backend=backend_from_args(args, workers=args.workers))
        reproduce(config, args.out)
    except (LearningError, BackendError) as exc:
        print(f"error: {flags.explain(str(exc))}", file=sys.stderr)
        return 2
    print(f"report written to {args.out}/report.md")
    return 0


def _register_reproduce(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    import os

    p = sub.add_parser("reproduce", help="the paper's Tables I and II into one markdown report")
    p.add_argument("--out", required=True, metavar="DIR", help="datasets, runs and report.md")
    _reproduce_flags().add_to(p)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="processes (default: all cores)")  # fmt: skip
    add_backend_arguments(p)
    p.set_defaults(func=_cmd_reproduce)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add this package's sub-commands to the ``bimanual`` parser."""
    from learning.evaluate import EvalConfig

    p = sub.add_parser("eval", help="evaluate learned policies in closed loop (paper Table II)")
    config_flags, episode_flags, policy_flags = _eval_flags()
    config_flags.add_to(p)
    default = (EvalConfig.push_start_s, EvalConfig.push_end_s)
    p.add_argument("--push-window", type=_window, default=default, metavar="START,END",
                   help="push start and end [s] after the run begins (paper: 4.5,7.5)")  # fmt: skip
    episode_flags.add_to(p)
    policy_flags.add_to(p.add_argument_group("policy settings (default: the model's)"))
    sweep_help = "evaluate with the push window moved to each START [s] (START:STOP:STEP or a,b,c)"
    p.add_argument("--push-sweep", default=None, metavar="STARTS", help=sweep_help)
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
    observed = comma_list(str, OBSERVE_GROUP_NAMES, None)
    t.add_argument("--observe", type=observed, default=("joints", "ft"), help=_OBSERVE_HELP)
    t.add_argument("--n-basis", type=int, default=10, help=_BASIS_HELP)
    t.add_argument("--seed", type=int, default=0, help="seed of the model's ensemble")
    t.add_argument("--out", required=True, metavar="MODEL.npz", help="model file (npz + JSON)")
    t.set_defaults(func=_cmd_train)
