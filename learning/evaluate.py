"""Evaluation harness (``bimanual eval``): trials of trained policies in the simulator.

Trains the requested models on a demo file (or on freshly generated scripted demos), runs
``trials`` closed-loop insertions per model in parallel processes (one ``World`` per process),
and writes ``results.json``, ``results.csv`` and the paper-style phase-progression figures
(every trial grey, mean red, ±1 standard-deviation band blue). The push is the paper's: a
constant horizontal force between 4.5 and 7.5 s whose magnitude is drawn from N(1.75 N, 0.5)
— 0.5 read as the *variance* [N²] as the paper says, i.e. standard deviation √0.5 ≈ 0.71 N.
With ``push_trigger="over_pegs"`` the same push starts instead at the first moment after the
window's start that the bracket is over the pegs (``sim.disturbance.over_pegs``), and lasts the
window's length: the paper's 4.5 s met the descent of its short demos, which a fixed time does
not on demos two to five times longer.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from learning.episode import POLICY_HZ, EpisodeSettings, demos_teleoperated
from learning.errors import ConfigError
from learning.kinds import MODEL_KINDS, ModelKind, ObserveGroup
from learning.registry import TrainedModel, load_model, train
from learning.rollout import RolloutConfig, run_model
from sim.atomic_write import write_file_atomic
from sim.backends import BACKENDS, BackendConfig, BackendKind, map_unordered
from sim.disturbance import DisturbanceError, PushSpec
from sim.vocabulary import (
    LAYOUT_PUSH_DIRECTIONS,
    TOLERANCE_MM,
    LayoutPushDirection,
    PushTarget,
    PushTrigger,
    SceneKind,
)

if TYPE_CHECKING:
    from sim.world import World

Disturbance = Literal["none", "push"]
DISTURBANCES: tuple[Disturbance, ...] = get_args(Disturbance)


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """One evaluation condition for several models."""

    scene: SceneKind = "single"
    """Scene of the trials (and of generated training demos)."""
    models: tuple[ModelKind, ...] = ("enbip", "promp")
    """Model kinds to evaluate."""
    trials: int = 30
    """Trials per model (paper: 30)."""
    seed: int = 0
    """Master seed: trial i uses world/policy seed 1000·seed + i and one push for all models."""
    tolerance_mm: float | None = None
    """Test bracket clearance [mm]; None → the scene default (5 mm single, 6 mm bimanual)."""
    disturbance: Disturbance = "none"
    """"push": the paper's push between 4.5 and 7.5 s."""
    push_mean_n: float = 1.75
    """Mean push magnitude [N]."""
    push_var_n2: float = 0.5
    """Variance of the push magnitude [N²] (paper: "variance of 0.5")."""
    push_target: PushTarget = "ur5_gripper"
    """Body pushed."""
    push_start_s: float = 4.5
    """Push start [s] after the policy run begins (paper: 4.5 s)."""
    push_end_s: float = 7.5
    """Push end [s] after the policy run begins (paper: 7.5 s)."""
    push_direction: LayoutPushDirection = "backwards"
    """Horizontal push direction: backwards along the approach (paper) or perpendicular to it."""
    push_trigger: PushTrigger = "time"
    """"time": the push starts at the window's start; "over_pegs": at the first moment after it
    that the bracket is aligned over the pegs, for the window's length (the paper's push met the
    descent of its short demos; on slower demos a fixed time falls in the approach)."""
    varied_start: bool = False
    """Bracket start varied within ±3 cm instead of ±1 cm."""
    observe: tuple[ObserveGroup, ...] = ("joints", "ft")
    """Observation groups of the models."""
    train_path: str | None = None
    """Demo HDF5 to train on; None → generate ``n_demos`` scripted ones at demo_tolerance_mm."""
    n_demos: int = 30
    """Scripted demos to generate when no training file is given."""
    demo_tolerance_mm: float = 1.0
    """Clearance of generated training demos [mm] (paper: trained on the 1 mm bracket)."""
    n_basis: int = 10
    """Basis functions per dimension."""
    workers: int | None = None
    """Worker processes (None → all cores); with the Ray backend and no address, the CPUs of
    the local Ray instance."""
    backend: BackendKind = "local"
    """Where trials (and generated training demos) run: ``local`` processes or ``ray`` tasks
    (``sim.backends``); results do not depend on it."""
    ray_address: str | None = None
    """Ray cluster to join (``auto``, ``HOST:6379``, ``ray://HOST:10001``); None → a local
    Ray instance."""
    policy_hz: float = POLICY_HZ
    """Policy rate [Hz]."""
    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    """Timeout, release phase, settle time and feed-forward of every trial (the app's rules:
    ``learning.episode``)."""
    policy_overrides: dict[str, Any] = field(default_factory=dict)
    """Extra :class:`learning.registry.PolicySettings` fields (e.g. lookahead)."""

    def __post_init__(self) -> None:
        bad = [m for m in self.models if m not in MODEL_KINDS]
        if bad or not self.models:
            raise ConfigError(f"models: expected a non-empty subset of {MODEL_KINDS}, got {bad}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend: expected one of {BACKENDS}, got {self.backend!r}")
        if self.ray_address is not None and self.backend != "ray":
            raise ConfigError(f"ray_address: expected backend 'ray', got {self.backend!r}")
        if self.trials < 1:
            raise ConfigError(f"trials: expected >= 1, got {self.trials}")
        if self.disturbance not in DISTURBANCES:
            raise ConfigError(
                f"disturbance: expected one of {DISTURBANCES}, got {self.disturbance!r}"
            )
        if self.tolerance_mm is not None and self.tolerance_mm not in TOLERANCE_MM:
            raise ConfigError(f"tolerance_mm: expected in {TOLERANCE_MM}, got {self.tolerance_mm}")
        if self.push_var_n2 < 0:
            raise ConfigError(f"push_var_n2: expected >= 0 N², got {self.push_var_n2}")
        if self.push_direction not in LAYOUT_PUSH_DIRECTIONS:
            names = " or ".join(map(repr, LAYOUT_PUSH_DIRECTIONS))
            raise ConfigError(f"push_direction: expected {names}, got {self.push_direction!r}")
        try:
            self.push_spec(self.push_mean_n)
        except DisturbanceError as exc:
            raise ConfigError(str(exc)) from exc

    def push_spec(self, magnitude_n: float) -> PushSpec:
        """The push of a trial with ``magnitude_n`` [N]."""
        return PushSpec(
            target=self.push_target, magnitude_n=max(0.0, float(magnitude_n)),
            t_start=self.push_start_s, t_end=self.push_end_s, direction=self.push_direction,
            trigger=self.push_trigger,
        )  # fmt: skip


def push_magnitudes(config: EvalConfig) -> np.ndarray:
    """Push magnitude per trial [N], shape (trials,): N(mean, variance) clipped at 0."""
    rng = np.random.default_rng([config.seed, 0xB0B])
    return np.maximum(
        rng.normal(config.push_mean_n, math.sqrt(config.push_var_n2), config.trials), 0.0
    )


def trial_seed(config: EvalConfig, i: int) -> int:
    return 1000 * config.seed + i


# --- worker side -----------------------------------------------------------------------------
_MODELS: dict[tuple[str, str], TrainedModel] = {}


def cached_model(path: str | Path) -> TrainedModel:
    """The model saved at ``path``, loaded once per file content (path, SHA-256): a model saved
    again into the same folder is read anew, even within the file system's timestamp grain."""
    data = Path(path).read_bytes()
    key = (os.path.abspath(path), hashlib.sha256(data).hexdigest())
    if key not in _MODELS:
        for old in [k for k in _MODELS if k[0] == key[0]]:
            del _MODELS[old]
        _MODELS[key] = load_model(path)
    return _MODELS[key]


def _world(scene: SceneKind, tolerance_mm: float | None, margin: float) -> World:
    """A freshly built world for one trial (≈0.1 s): a trial's outcome then cannot depend on
    which trials the worker ran before."""
    from sim.scene import SceneConfig
    from sim.world import World

    return World(SceneConfig(scene=scene, tolerance_mm=tolerance_mm, start_margin_m=margin))


def run_trial(task: dict[str, Any]) -> dict[str, Any]:
    """Run one trial (in a worker process or in-process); returns a JSON-ready record."""
    from sim.disturbance import Disturbances

    tm = cached_model(task["model_path"])
    world = _world(task["scene"], task["tolerance_mm"], task["margin"])
    config: EvalConfig = task["config"]
    pushes = () if task["push_n"] is None else (config.push_spec(task["push_n"]),)
    cfg = RolloutConfig(
        policy_hz=config.policy_hz, episode=config.episode,
        disturbances=Disturbances(pushes=pushes),
    )  # fmt: skip
    t0 = time.perf_counter()
    r = run_model(world, tm, seed=task["seed"], config=cfg, overrides=config.policy_overrides)
    keep = slice(None, None, max(1, round(config.policy_hz / 20)))  # traces at ~20 Hz
    return {
        "model": task["model"],
        "trial": task["trial"],
        "seed": task["seed"],
        "outcome": r.outcome,
        "success": r.success,
        "inserted": r.inserted,
        "duration_s": r.duration_s,
        "release_t": r.release_t,
        "push_n": task["push_n"],
        "push_t": r.push_started_t[0] if r.push_started_t else None,
        "error": r.detail,
        "wall_s": time.perf_counter() - t0,
        "t": r.t[keep].round(3).tolist(),
        "phase_mean": [None if math.isnan(v) else round(v, 4) for v in r.phase_mean[keep]],
        "phase_var": [None if math.isnan(v) else float(f"{v:.3g}") for v in r.phase_var[keep]],
    }


# --- driver side -----------------------------------------------------------------------------
def backend_of(config: EvalConfig) -> BackendConfig:
    """The job backend of ``config`` (``workers`` None → all cores)."""
    workers = config.workers or os.cpu_count() or 1
    return BackendConfig(kind=config.backend, workers=workers, ray_address=config.ray_address)


def training_demos(config: EvalConfig, out: Path, workers: int) -> list[Any]:
    """Demos from ``config.train_path`` (successful ones) or generated scripted ones (cached)."""
    from sim.dataset import load_demos, save_demos

    if config.train_path is not None:
        f = load_demos(config.train_path)
        demos = [d for d in f if bool(d.attrs.get("success", True))]
        if len(demos) < 2:
            raise ConfigError(
                f"{config.train_path}: expected >= 2 successful demos, got {len(demos)}"
            )
        return demos
    cache = out / f"demos_{config.scene}_{config.demo_tolerance_mm:g}mm_{config.n_demos}.hdf5"
    if cache.is_file():
        return [d for d in load_demos(cache) if bool(d.attrs.get("success", True))]
    from sim.cli import GenerateConfig, generate_demos

    gen = GenerateConfig(scene=config.scene, tolerance_mm=config.demo_tolerance_mm,
                         n=config.n_demos, seed=config.seed)  # fmt: skip
    print(
        f"generating {gen.n} scripted {gen.scene} demos at {gen.tolerance_mm:g} mm …",
        file=sys.stderr,
    )
    demos, _ = generate_demos(gen, backend=replace(backend_of(config), workers=workers))
    save_demos(cache, demos, env_kwargs={"scene": gen.scene, "tolerance_mm": gen.tolerance_mm})
    return [d for d in demos if bool(d.attrs["success"])]


def summarise(
    records: Sequence[dict[str, Any]], models: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """Per model: n, successes, success rate [%], outcome counts, mean duration of successes."""
    out = {}
    for m in models:
        rs = [r for r in records if r["model"] == m]
        ok = [r for r in rs if r["success"]]
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        out[m] = {
            "n": len(rs),
            "successes": len(ok),
            "success_rate": 100.0 * len(ok) / max(len(rs), 1),
            "outcomes": outcomes,
            "mean_duration_s": float(np.mean([r["duration_s"] for r in ok])) if ok else None,
        }
    return out


def format_table(summary: dict[str, dict[str, Any]], config: EvalConfig) -> str:
    tol = config.tolerance_mm if config.tolerance_mm is not None else (
        5.0 if config.scene == "single" else 6.0)  # fmt: skip
    lines = [
        f"{'model':<10} {'tolerance':>9} {'disturb.':>9} {'success':>8} {'n':>4}  outcomes",
    ]
    for m, s in summary.items():
        oc = ", ".join(f"{k}={v}" for k, v in sorted(s["outcomes"].items()))
        rate = f"{s['success_rate']:>7.1f}%"
        lines.append(f"{m:<10} {tol:>7g}mm {config.disturbance:>9} {rate} {s['n']:>4}  {oc}")
    return "\n".join(lines)


def phase_figure(records: Sequence[dict[str, Any]], model: str, path: Path, title: str) -> None:
    """Phase over time of all trials (grey), their mean (red) and ±1 std band (blue)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rs = [r for r in records if r["model"] == model and r["t"]]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    if rs:
        t_end = max(r["t"][-1] for r in rs)
        grid = np.linspace(0.0, t_end, 200)
        P = []
        for r in rs:
            ph = np.array([np.nan if v is None else v for v in r["phase_mean"]], dtype=float)
            if np.all(np.isnan(ph)):
                continue
            ax.plot(r["t"], ph, color="0.6", lw=0.7)
            tr = np.asarray(r["t"])
            P.append(np.where(grid <= tr[-1], np.interp(grid, tr, ph), ph[-1]))
        if P:
            mu, sd = np.nanmean(np.array(P), 0), np.nanstd(np.array(P), 0)
            ax.fill_between(grid, mu - sd, mu + sd, color="tab:blue", alpha=0.3, label="±1 std")
            ax.plot(grid, mu, color="tab:red", lw=1.8, label="mean")
            ax.legend(loc="lower right")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("phase φ")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def evaluate(config: EvalConfig, out: str | Path, *, progress: bool = True) -> dict[str, Any]:
    """Train, run all trials in parallel, write results and figures into ``out``; returns the
    results dictionary (also written to ``out/results.json``)."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = config.workers or os.cpu_count() or 1
    demos = training_demos(config, out, workers)
    model_dir = out / "models"
    paths: dict[str, str] = {}
    t_train = {}
    settings: dict[str, dict[str, Any]] = {}
    for kind in config.models:
        t0 = time.perf_counter()
        tm = train(kind, demos, observe=config.observe, seed=config.seed, n_basis=config.n_basis)
        t_train[kind] = time.perf_counter() - t0
        paths[kind] = str(tm.save(model_dir / f"{kind}.npz"))
        settings[kind] = asdict(tm.policy_settings(**config.policy_overrides))
    feedforward = config.episode.for_model(
        demo_durations=None, teleoperated=demos_teleoperated(demos)
    ).reference_feedforward  # what each trial's ``run_model`` resolves for these demos
    pushes = push_magnitudes(config) if config.disturbance == "push" else None
    margin = 0.03 if config.varied_start else 0.01
    tasks = [
        {
            "model": kind,
            "trial": i,
            "seed": trial_seed(config, i),
            "model_path": paths[kind],
            "scene": config.scene,
            "tolerance_mm": config.tolerance_mm,
            "margin": margin,
            "push_n": None if pushes is None else float(pushes[i]),
            "config": config,
        }
        for i in range(config.trials)
        for kind in config.models
    ]
    records: list[dict[str, Any]] = []
    bar = tqdm(total=len(tasks), desc="trials", unit="trial", file=sys.stderr, disable=not progress)
    with bar:
        for _, record in map_unordered(run_trial, tasks, config=backend_of(config)):
            records.append(record)
            bar.update()
    records.sort(key=lambda r: (config.models.index(r["model"]), r["trial"]))
    summary = summarise(records, config.models)
    cfg = asdict(config)
    result = {"config": cfg, "n_demos": len(demos), "train_s": t_train, "summary": summary,
              "feedforward": feedforward, "policy_settings": settings,
              "trials": records}  # fmt: skip
    with (out / "results.csv").open("w", newline="") as fh:
        cols = ["model", "trial", "seed", "outcome", "success", "inserted", "duration_s",
                "release_t", "push_n", "push_t", "wall_s", "error"]  # fmt: skip
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(records)
    for kind in config.models:
        tol = config.tolerance_mm if config.tolerance_mm is not None else "default"
        title = f"{kind}: {config.scene}, {tol} mm, disturbance={config.disturbance}"
        phase_figure(records, kind, out / f"phase_{kind}.png", title)
    # Last and atomically: a results.json on disk means the whole evaluation (figures included)
    # finished, which `bimanual reproduce --resume` relies on.
    write_file_atomic(out / "results.json", json.dumps(result, indent=1).encode())
    print(format_table(summary, config))
    return result
