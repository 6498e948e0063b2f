"""Which closed-loop setting costs open-loop phase MAE against the textbook EnKF.

Cases (a)-(c) of ``bench/phase_filter.py`` (same task, held-out demos and filters) run with the
run-time :class:`learning.registry.PolicySettings` and with its velocity reversion, its velocity
bound, or both left out; each line is the bench's ``compare`` (ours vs the textbook filter at the
same E, R and q). Session 8 ran it on task seeds 7 and 8 (docs/results.md), seeds no default
was chosen on.

    python -m bench.runtime_ablation [--task-seeds 7,8] [--held-out 10] [--repeats 2]
"""

from __future__ import annotations

import argparse
import dataclasses

from bench.phase_filter import Settings, compare, runtime_settings, standard_task
from learning.enbip import EnBIP


def variants() -> dict[str, Settings]:
    """The run-time settings and the three ablations of reversion and bound."""
    rt = runtime_settings()
    return {
        "run-time": rt,
        "no reversion": dataclasses.replace(rt, velocity_reversion_s=None),
        "no bound": dataclasses.replace(rt, velocity_range=None),
        "neither": dataclasses.replace(rt, velocity_reversion_s=None, velocity_range=None),
        "learned rate": dataclasses.replace(rt, learned_rate=True),
        "learned, no bound": dataclasses.replace(rt, learned_rate=True, velocity_range=None),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task-seeds", default="7,8", help="comma-separated synthetic task seeds")
    ap.add_argument("--held-out", type=int, default=10, help="held-out demos per case")
    ap.add_argument("--repeats", type=int, default=2, help="filter seeds per held-out demo")
    args = ap.parse_args(argv)
    for seed in (int(s) for s in args.task_seeds.split(",")):
        for label, speed in (("(a)", 1.0), ("(b) 1.5x", 1.5), ("(c) 0.6x", 0.6)):
            task, train, tests, truths = standard_task(speed, args.held_out, seed=seed)
            model = EnBIP.fit(train, dim_names=task.dim_names(), n_basis=10, dt=task.dt)
            for name, s in variants().items():
                compare(f"s{seed} {label} {name}", model, ["y[0]", "y[1]"], tests, truths, s,
                        args.repeats)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
