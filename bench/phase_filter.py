"""Benchmark of the EnBIP phase filter: per-step latency, phase MAE, training time.

Two sizes: the synthetic task (4 dims, 2 observed, 10 Gaussian bases, 20 demos, E = 50) and the
bimanual size (38 dims: 12 joints + 12 F/T observed, 14 reference-pose dims latent, 10 bases,
30 demos, E = 60). Prints figures and the targets (≤ 0.05 ms/step small, ≤ 0.3 ms bimanual,
training ≤ 1 s on 30 demos).

    python bench/phase_filter.py [--repeats 5] [--held-out 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from learning.enbip import EnBIP
from learning.fake_demos import fake_demos
from learning.features import demo_matrix
from learning.synthetic import SyntheticTask


def run_filter(
    model: EnBIP, observed: list[str], Y: np.ndarray, obs_idx: np.ndarray, E: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Filter one demo; returns (per-step wall times [s] shape (T,), phase means shape (T,))."""
    f = model.filter(observed=observed, ensemble_size=E, seed=seed)
    Yo = np.ascontiguousarray(Y[:, obs_idx])
    times = np.empty(len(Y))
    phases = np.empty(len(Y))
    clock = time.perf_counter
    for k in range(len(Y)):
        t0 = clock()
        est = f.step(Yo[k])
        times[k] = clock() - t0
        phases[k] = est.phase_mean
    return times, phases


def bench_case(
    name: str,
    demos: list[np.ndarray],
    phases: list[np.ndarray],
    names: list[str],
    observed: list[str],
    *,
    n_train: int,
    E: int,
    dt: float,
    repeats: int,
    held_out: int,
    target_ms: float,
) -> dict[str, float]:
    t0 = time.perf_counter()
    model = EnBIP.fit(demos[:n_train], dim_names=names, n_basis=10, dt=dt)
    t_fit = time.perf_counter() - t0
    idx = model.index(observed)
    all_t, maes = [], []
    for r in range(repeats):
        for j in range(held_out):
            Y, truth = demos[n_train + j], phases[n_train + j]
            ts, ph = run_filter(model, observed, Y, idx, E, seed=r * 100 + j)
            all_t.append(ts)
            maes.append(float(np.mean(np.abs(ph - truth))))
    t = np.concatenate(all_t) * 1e3
    per_run_mean = [float(np.mean(x)) * 1e3 for x in all_t]
    res = {
        "median_ms": float(np.median(t)),
        "mean_ms": float(np.mean(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "best_run_mean_ms": min(per_run_mean),
        "phase_mae": float(np.mean(maes)),
        "fit_s": t_fit,
    }
    ok = "OK" if res["median_ms"] <= target_ms else "MISSED"
    print(
        f"{name:>10}: D={len(names)} m={len(observed)} E={E} N={n_train} | step median "
        f"{res['median_ms']:.4f} ms, mean {res['mean_ms']:.4f}, p99 {res['p99_ms']:.4f}, best-run "
        f"mean {res['best_run_mean_ms']:.4f} (target <= {target_ms} ms: {ok}) | phase MAE "
        f"{res['phase_mae']:.4f} | fit {res['fit_s'] * 1e3:.1f} ms"
    )
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="filter passes per held-out demo")
    ap.add_argument("--held-out", type=int, default=5, help="held-out demos per case")
    args = ap.parse_args(argv)

    task = SyntheticTask(n_dims=4, seed=0)
    demos, phases = task.sample(20 + args.held_out, np.random.default_rng(1))
    small_obs = ["y[0]", "y[1]"]
    bench_case("small", demos, phases, task.dim_names(), small_obs, n_train=20, E=50, dt=task.dt,
               repeats=args.repeats, held_out=args.held_out, target_ms=0.05)  # fmt: skip

    fdemos, fphases = fake_demos(30 + args.held_out, n_arms=2, seed=0)
    keys = ["joint_pos", "ft", "ref_pose"]
    mats = [demo_matrix(d, keys)[0] for d in fdemos]
    names = demo_matrix(fdemos[0], keys)[1]
    observed = [n for n in names if not n.startswith("ref_pose")]
    res = bench_case("bimanual", mats, fphases, names, observed, n_train=30, E=60, dt=0.01,
                     repeats=args.repeats, held_out=args.held_out, target_ms=0.3)  # fmt: skip
    t0 = time.perf_counter()
    for _ in range(3):
        EnBIP.fit(mats[:30], dim_names=names, n_basis=10, dt=0.01)
    t_fit = (time.perf_counter() - t0) / 3
    T = int(np.mean([len(m) for m in mats[:30]]))
    ok = "OK" if t_fit <= 1.0 else "MISSED"
    print(f"  training: 30 demos x {T} samples x 38 dims: {t_fit:.3f} s (target <= 1 s: {ok}); "
          f"first fit {res['fit_s']:.3f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
