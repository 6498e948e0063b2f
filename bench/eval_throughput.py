"""Evaluation throughput: one 30-trial row of ``bimanual eval``, timed (issue 15: ≤ 60 s on 2
workers). Runs the CLI exactly as a user would, into a temporary folder, and prints the row's
wall time, trials per minute, and trials per minute per core (trials over the workers' summed
CPU time, so it holds on a shared machine), with the machine's cores and load beside them.

    python bench/eval_throughput.py --train DEMOS.hdf5 [--model enbip] [--trials 30] \
        [--workers 2] [--scene single] [--seed 0] [--tolerance 5] [--push]

Make ``DEMOS.hdf5`` with ``bimanual demos generate --scene single --tolerance 1 --n 30 --seed 0
--max-attempts 1 --workers 2 --out DIR`` (docs/results.md, Table II).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from server.cli import main as cli_main


def _children_cpu_s() -> float:
    """User + system CPU time of all waited-for child processes so far [s]."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", required=True, help="training demos (hdf5)")
    ap.add_argument("--model", default="enbip", help="model kind (default enbip)")
    ap.add_argument("--trials", type=int, default=30, help="trials in the row (default 30)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--scene", default="single", help="scene (default single)")
    ap.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    ap.add_argument("--tolerance", default="5", help="test bracket clearance [mm] (default 5)")
    ap.add_argument("--push", action="store_true", help="the paper's push disturbance")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="eval_throughput_") as tmp:
        opts = {"--scene": args.scene, "--models": args.model, "--trials": args.trials,
                "--seed": args.seed, "--train": args.train, "--workers": args.workers,
                "--tolerance": args.tolerance, "--out": tmp}  # fmt: skip
        cmd = ["eval", "--no-progress", *(str(x) for kv in opts.items() for x in kv)]
        if args.push:
            cmd += ["--disturbance", "push"]
        cpu0, self0, t0 = _children_cpu_s(), time.process_time(), time.perf_counter()
        rc = cli_main(cmd)
        wall = time.perf_counter() - t0
        cpu = _children_cpu_s() - cpu0 + time.process_time() - self0
        if rc:
            return rc
        summary = json.loads((Path(tmp) / "results.json").read_text())["summary"]
    load1 = os.getloadavg()[0]
    n = args.trials
    print(f"machine: {os.cpu_count()} cores, load average {load0:.1f} → {load1:.1f}")
    print(f"row: {n} trials of {args.model}, {args.workers} workers: {wall:.1f} s wall "
          f"(target <= 60 s on 2 workers: {'OK' if wall <= 60 else 'MISSED'})")  # fmt: skip
    print(f"throughput: {60 * n / wall:.1f} trials/min; {60 * n / cpu:.1f} trials/min per core "
          f"(trials over {cpu:.1f} s CPU of the driver and its workers)")  # fmt: skip
    print(f"summary: {json.dumps(summary.get(args.model, summary))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
