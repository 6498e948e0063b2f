"""Evaluation throughput of the job backends: trials per minute, local processes vs Ray.

    python bench/backends.py [--trials 8] [--workers 2] [--train DEMOS.hdf5] [--out DIR]

Trains once on ``--train`` (default: 4 generated scripted single-arm demos), then runs the same
``bimanual eval`` condition (single arm, 5 mm, EnBIP + ProMP) on each backend and prints wall
time of the trials and trials/minute; Ray's start-up is timed separately (once per command, or
none on a running cluster). Per-trial outcomes are compared: the backends must agree.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from learning.evaluate import EvalConfig, evaluate
from sim.backends import BackendConfig, backend_session
from sim.dataset import save_demos
from sim.generate import GenerateConfig, generate_demos


def _train_file(out: Path, workers: int) -> Path:
    gen = GenerateConfig(scene="single", tolerance_mm=1.0, n=4, seed=9, max_attempts=1)
    demos, _ = generate_demos(gen, backend=BackendConfig(workers=workers))
    (out / "train").mkdir(parents=True, exist_ok=True)
    env_kwargs = {"scene": "single", "tolerance_mm": 1.0}
    return save_demos(out / "train" / "demos.hdf5", demos, env_kwargs=env_kwargs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8, help="trials per model")
    ap.add_argument("--workers", type=int, default=2, help="processes / local Ray CPUs")
    ap.add_argument("--train", default=None, metavar="DEMOS.hdf5")
    ap.add_argument("--ray-address", default=None, metavar="ADDR")
    ap.add_argument("--out", default=None, metavar="DIR")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench-backends-"))
    train = Path(args.train) if args.train else _train_file(out, args.workers)
    rows = {}
    outcomes = {}
    for kind in ("local", "ray"):
        backend = BackendConfig(
            kind=kind, workers=args.workers, ray_address=args.ray_address if kind == "ray" else None
        )
        t0 = time.perf_counter()
        with backend_session(backend):
            t_start = time.perf_counter() - t0
            cfg = EvalConfig(
                scene="single",
                models=("enbip", "promp"),
                trials=args.trials,
                seed=5,
                tolerance_mm=5.0,
                train_path=str(train),
                workers=args.workers,
                backend=kind,
                ray_address=backend.ray_address,
            )
            t1 = time.perf_counter()
            res = evaluate(cfg, out / kind, progress=False)
            wall = time.perf_counter() - t1 - sum(res["train_s"].values())
        n = len(res["trials"])
        rows[kind] = (n, wall, 60.0 * n / wall, t_start)
        outcomes[kind] = [
            (r["model"], r["trial"], r["outcome"], r["duration_s"]) for r in res["trials"]
        ]
    print(f"{'backend':<8} {'trials':>6} {'wall [s]':>9} {'trials/min':>11} {'start-up [s]':>13}")
    for kind, (n, wall, rate, start) in rows.items():
        print(f"{kind:<8} {n:>6} {wall:>9.1f} {rate:>11.2f} {start:>13.1f}")
    print(f"ray / local throughput: {rows['ray'][2] / rows['local'][2]:.2f}")
    print("per-trial outcomes identical:", outcomes["local"] == outcomes["ray"])


if __name__ == "__main__":
    main()
