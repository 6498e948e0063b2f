"""Ablations behind the phase-MAE comparison of bench/phase_filter.py (one change at a time).

Each variant changes one thing in how our filter (:class:`learning.enkf.PhaseEnKF`) is set up or
run on cases (a)–(c) of ``bench/phase_filter.py`` and prints its open-loop phase MAE and the
paired difference to the baseline (same demos, same seeds; ± one standard error).

    python -m bench.phase_filter_diagnose [--repeats 3] [--held-out 20] [--only NAME ...] \
        [--task-seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
from collections.abc import Callable
from typing import Literal, TypedDict

import numpy as np

from bench.phase_filter import Settings, runtime_settings, standard_task, textbook_filter
from learning.basis import fit_weights
from learning.enbip import EnBIP
from learning.enkf import PhaseEnKF, Update
from learning.registry import reversion_time_s

OBS = ["y[0]", "y[1]"]


class Variant(TypedDict, total=False):
    """Options of one variant (each absent key: as our filter does it)."""

    E: int
    q_scale: float
    resolution: int
    R_true: float
    R_scale: float
    no_offset: bool
    clip: bool
    phi0: Literal["plus_dt", "intprim"]
    vel: Literal["intprim"]
    cls: Literal["f64", "explicit", "std_R"]
    """Perturbed-observation variants of the step (these run with ``update="perturbed"``)."""
    extra: Literal["textbook"]
    update: Update


class SettingsOverrides(TypedDict, total=False):
    """Fields of :class:`Settings` a run-time variant replaces."""

    E: int | None
    noise_scale: float
    phase_noise_scale: float
    velocity_reversion_s: float | Literal["demos"] | None
    velocity_range: tuple[float, float] | None


class Float64NoiseEnKF(PhaseEnKF):
    """PhaseEnKF drawing its noise in float64 (ours draws float32 and converts)."""

    def _draw(self) -> tuple[np.ndarray, np.ndarray]:
        if self._k >= self._noise_x.shape[0]:
            z = self._rng.standard_normal((self._block, self.E, 2 + self.m))
            self._noise_x = z[..., :2] @ self._L.T
            self._noise_y = z[..., 2:] * self._sqrtR
            self._k = 0
        self._k += 1
        return self._noise_x[self._k - 1], self._noise_y[self._k - 1]


class StdREnKF(PhaseEnKF):
    """PhaseEnKF perturbing the observations with standard deviation R (intprim's quirk: it
    passes the variance R to ``np.random.normal`` as the scale) instead of √R."""

    def _draw(self) -> tuple[np.ndarray, np.ndarray]:
        eps_x, eps_y = super()._draw()
        if self._k == 1:  # a fresh block: rescale its observation part once
            self._noise_y *= np.sqrt(self.R)
        return eps_x, eps_y


class ExplicitGainEnKF(PhaseEnKF):
    """PhaseEnKF with the update written as x_j + K (y + ε_j − h(x_j)), K = P_xh (P_hh + R)⁻¹,
    on the same pre-drawn noise (isolates the (G X) form)."""

    def step(  # type: ignore[override]
        self, y: np.ndarray, dt: float | None = None
    ) -> tuple[float, float, np.ndarray]:
        X = self.X
        eps_x, eps_y = self._draw()
        if self._first:  # X0 is the state at the first observation (as PhaseEnKF.step)
            self._first = False
        else:
            X[:, 0] += self._dt * X[:, 1]
            X[:, :2] += eps_x
        HX = np.einsum("emb,eb->em", self._W_obs, self.cached_basis(X[:, 0]))
        A, HA = X - X.mean(0), HX - HX.mean(0)
        S = HA.T @ HA / (self.E - 1) + np.diag(self.R)
        K = np.linalg.solve(S, (A.T @ HA / (self.E - 1)).T).T
        X += (y + eps_y - HX) @ K.T
        if self.clip_phase:
            np.clip(X[:, 0], 0.0, 1.0, out=X[:, 0])
        if self.velocity_bounds is not None:
            np.clip(X[:, 1], *self.velocity_bounds, out=X[:, 1])
        mean = X.mean(0)
        return float(mean[0]), float(X[:, 0].var(ddof=1)), mean


def no_offset(model: EnBIP, train: list[np.ndarray]) -> EnBIP:
    """The model refitted on the raw demos (no per-dimension offset removed)."""
    W = np.stack([fit_weights(Y, model.spec).W for Y in train])
    return dataclasses.replace(model, weights=W, offset=np.zeros_like(model.offset))


def run_variant(model: EnBIP, Y: np.ndarray, seed: int, s: Settings, v: Variant) -> np.ndarray:
    """Phase estimates of our filter on one demo under variant options ``v``."""
    idx = model.index(OBS)
    rng = np.random.default_rng(seed)
    E = v.get("E", s.E if s.E is not None else model.n_demos)
    X0 = model.initial_ensemble(E, rng)
    v_bar = float(np.mean(1.0 / model.durations))
    if v.get("phi0") == "plus_dt":  # the old convention: predict before the first update
        X0[:, 0] = model.dt * X0[:, 1]
    elif v.get("phi0") == "intprim":  # intprim: φ ~ N(0, 1e-4)
        X0[:, 0] = rng.normal(0.0, 1e-2, E)
    if v.get("vel") == "intprim":  # intprim: φ̇ ~ N(mean, var) independent of the weights
        rate = 1.0 / model.durations
        X0[:, 1] = rng.normal(rate.mean(), rate.std(), E)
    if v.get("extra") == "textbook" and model.n_demos < E:
        N = model.n_demos
        P = model.prior_states()[:, 1:]
        X0[N:, 1:] = rng.multivariate_normal(P.mean(0), np.cov(P, rowvar=False), E - N,
                                             method="eigh")  # fmt: skip
    R = model.R[idx] * s.noise_scale * v.get("R_scale", 1.0)
    if "R_true" in v:
        R = np.full(len(idx), v["R_true"] ** 2) * s.noise_scale
    classes: dict[str | None, type[PhaseEnKF]] = {
        "f64": Float64NoiseEnKF,
        "explicit": ExplicitGainEnKF,
        "std_R": StdREnKF,
    }
    cls = classes.get(v.get("cls"), PhaseEnKF)
    vr = s.velocity_range
    enkf = cls(
        X0, spec=model.spec, observed=idx, R=R,
        q=model.phase_noise * s.phase_noise_scale * v.get("q_scale", 1.0), dt=model.dt, rng=rng,
        clip_phase=v.get("clip", True), resolution=v.get("resolution", 10_000),
        velocity_bounds=None if vr is None else (vr[0] * v_bar, vr[1] * v_bar),
        velocity_reversion_s=reversion_time_s(s.velocity_reversion_s, model.durations),
        update="perturbed" if "cls" in v else v.get("update", s.update),
    )  # fmt: skip
    off = model.offset[idx]
    return np.array([enkf.step(y - off)[0] for y in Y[:, idx]])


VARIANTS: dict[str, Variant] = {
    "baseline": {},
    "q x0.1": {"q_scale": 0.1},
    "q x0.3": {"q_scale": 0.3},
    "q x3": {"q_scale": 3.0},
    "q x10": {"q_scale": 10.0},
    "resolution 1e3": {"resolution": 1_000},
    "resolution 1e6": {"resolution": 1_000_000},
    "R = true noise 0.02^2": {"R_true": 0.02},
    "R x0.5": {"R_scale": 0.5},
    "R x2": {"R_scale": 2.0},
    "no offset removal": {"no_offset": True},
    "no clip_phase": {"clip": False},
    "predict before 1st update (old)": {"phi0": "plus_dt"},
    "phi0 ~ N(0,1e-4) (intprim)": {"phi0": "intprim"},
    "phidot ~ N(mean,var) (intprim)": {"vel": "intprim"},
    "float64 noise": {"cls": "f64"},
    "E 60 (40 Gaussian extras)": {"E": 60},
    "E 60, textbook extras": {"E": 60, "extra": "textbook"},
    "perturbation std R (intprim)": {"cls": "std_R"},
    "intprim init + std R": {"phi0": "intprim", "vel": "intprim", "cls": "std_R"},
    "explicit-gain update": {"cls": "explicit"},
    "perturbed update (paper)": {"update": "perturbed"},
}
# name: (Settings overrides, variant options)
RUNTIME_VARIANTS: dict[str, tuple[SettingsOverrides, Variant]] = {
    "run-time baseline": ({}, {}),
    "  E 20 (not 60)": ({"E": 20}, {}),
    "  textbook extra members": ({}, {"extra": "textbook"}),
    "  noise_scale 1 (not 1000)": ({"noise_scale": 1.0}, {}),
    "  phase_noise_scale 1 (not 300)": ({"phase_noise_scale": 1.0}, {}),
    "  no velocity reversion": ({"velocity_reversion_s": None}, {}),
    "  no velocity bounds": ({"velocity_range": None}, {}),
    "  only noise_scale 1000": (
        {"E": 20, "phase_noise_scale": 1.0, "velocity_reversion_s": None, "velocity_range": None},
        {},
    ),
    "  only phase_noise_scale 300": (
        {"E": 20, "noise_scale": 1.0, "velocity_reversion_s": None, "velocity_range": None},
        {},
    ),
}


def textbook_run(model: EnBIP, Y: np.ndarray, seed: int, s: Settings) -> np.ndarray:
    """Phase estimates of the textbook EnKF (same E, R, q) on one demo."""
    step = textbook_filter(model, OBS, s, seed)
    return np.array([step(y) for y in Y[:, model.index(OBS)]])


def maes(
    fn: Callable[[np.ndarray, int], np.ndarray],
    tests: list[np.ndarray],
    truths: list[np.ndarray],
    repeats: int,
) -> np.ndarray:
    return np.array([
        np.mean(np.abs(fn(Y, r * 100 + j) - t))
        for r in range(repeats) for j, (Y, t) in enumerate(zip(tests, truths, strict=True))
    ])  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--held-out", type=int, default=20)
    ap.add_argument("--only", nargs="*", help="variant names to run (default all)")
    ap.add_argument("--task-seed", type=int, default=0, help="seed of the synthetic task")
    ap.add_argument("--runtime", action="store_true", help="run the run-time-settings ablation")
    args = ap.parse_args(argv)
    cases = (("(a)", 1.0), ("(b) 1.5x", 1.5), ("(c) 0.6x", 0.6))
    for label, speed in cases:
        task, train, tests, truths = standard_task(speed, args.held_out, seed=args.task_seed)
        model = EnBIP.fit(train, dim_names=task.dim_names(), n_basis=10, dt=task.dt)
        raw = no_offset(model, train)
        rows: list[tuple[str, Settings, Variant]] = []
        if args.runtime:
            rt = runtime_settings()
            rows = [(n, dataclasses.replace(rt, **o), v) for n, (o, v) in RUNTIME_VARIANTS.items()]
        else:
            rows = [(n, Settings(E=20), v) for n, v in VARIANTS.items()]
        rows = [r for r in rows if not args.only or r[0].strip() in args.only or "baseline" in r[0]]
        s0 = rows[0][1]
        tb = maes(functools.partial(textbook_run, model, s=s0), tests, truths, args.repeats)
        print(f"{label}: textbook {tb.mean():.4f}  (E={s0.E})")
        base = None
        for name, s, v in rows:
            m = raw if v.get("no_offset") else model
            e = maes(functools.partial(run_variant, m, s=s, v=v), tests, truths, args.repeats)
            base = e if base is None else base
            d = e - base
            print(
                f"  {name:<32} MAE {e.mean():.4f}  vs baseline {d.mean():+.4f} ± "
                f"{d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0:.4f}  "
                f"ours/textbook {e.mean() / tb.mean():.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
