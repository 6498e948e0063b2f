"""Which closed-loop setting costs open-loop phase MAE against the textbook EnKF.

Cases (a)-(c) of ``bench/phase_filter.py`` (same task, held-out demos and filters) run with the
run-time :class:`learning.registry.PolicySettings` (constant velocity, no bound, the deterministic
update since session 14) and with each option that was once a run-time default put back: the
paper's perturbed update, velocity reversion, the velocity bound, all three (session 13's
run-time settings), a learned reversion rate; each line is the bench's ``compare`` (ours vs the
textbook filter at the same E, R and q). Sessions 8 and 14 ran it on task seeds 7 and 8
(docs/results.md), seeds no default was chosen on.

    python -m bench.runtime_ablation [--task-seeds 7,8] [--held-out 10] [--repeats 2]
"""

from __future__ import annotations

import argparse
import dataclasses

from bench.phase_filter import Settings, compare, runtime_settings, standard_task
from learning.enbip import EnBIP


def variants() -> dict[str, Settings]:
    """The run-time settings and what each closed-loop option would cost open loop."""
    rt = runtime_settings()
    return {
        "run-time": rt,
        "perturbed update": dataclasses.replace(rt, update="perturbed"),
        "+ reversion (τ = demos)": dataclasses.replace(rt, velocity_reversion_s="demos"),
        "+ bound (-1, 1.5)": dataclasses.replace(rt, velocity_range=(-1.0, 1.5)),
        "session 13 (perturbed, both)": dataclasses.replace(
            rt, update="perturbed", velocity_reversion_s="demos", velocity_range=(-1.0, 1.5)
        ),
        "+ learned rate": dataclasses.replace(rt, velocity_reversion_s="demos", learned_rate=True),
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
