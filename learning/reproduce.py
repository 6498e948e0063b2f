"""``bimanual reproduce``: the paper's Tables I and II from one command.

Generates the training datasets (scripted Bézier demos and synthetic people through the page's
inputs, ``sim.operator``), trains and evaluates every condition of the paper's Table II
(single arm: ProMP and EnBIP at 5 mm, 5 mm + push, 1 mm) and Table I (both arms, EnBIP: standard
or extended dataset, with or without F/T, fixed or perturbed start), and writes ``report.md``
with our numbers beside the paper's and links to every condition's phase figures.

Datasets use ``seed``; evaluations ``eval_seed`` (both held out from every tuning run,
docs/results.md). All jobs run on one backend (``sim.backends``), Ray connected once.
"""

from __future__ import annotations

import datetime
import json
import subprocess
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from learning.episode import EpisodeSettings
from learning.errors import ConfigError
from learning.evaluate import EvalConfig, evaluate
from learning.registry import PolicySettings
from sim.backends import BackendConfig, backend_session
from sim.vocabulary import Modality

Collection = Literal["scripted", Modality]
COLLECTIONS: tuple[Collection, ...] = ("scripted", *get_args(Modality))
"""How training demos are made: the planner's Bézier insertions or synthetic people."""

PAPER_TABLE_II: dict[tuple[str, str], float] = {
    ("promp", "5mm"): 100.0,
    ("promp", "5mm_push"): 0.0,
    ("promp", "5mm_push_pegs"): 0.0,
    ("promp", "1mm"): 33.33,
    ("enbip", "5mm"): 100.0,
    ("enbip", "5mm_push"): 100.0,
    ("enbip", "5mm_push_pegs"): 100.0,
    ("enbip", "1mm"): 90.0,
}
"""Paper's Table II ("Results in simulated experiments"): success [%] by (model, condition).
The paper has one push; both of ours are read against it."""
TABLE_II_CONDITIONS: dict[str, dict[str, Any]] = {
    "5mm": {"tolerance_mm": 5.0},
    "5mm_push": {"tolerance_mm": 5.0, "disturbance": "push"},
    "5mm_push_pegs": {"tolerance_mm": 5.0, "disturbance": "push", "push_trigger": "over_pegs"},
    "1mm": {"tolerance_mm": 1.0},
}
"""Table II conditions as `EvalConfig` fields (single arm, trained on 1 mm demos): the paper's
push at its 4.5–7.5 s, and the same push started when the bracket is over the pegs (the point of
the task the paper's window met in its short demos; ``sim.disturbance.over_pegs``)."""
TABLE_II_LABELS: dict[str, str] = {
    "5mm": "5mm",
    "5mm_push": "5mm + push",
    "5mm_push_pegs": "5mm + push at the pegs",
    "1mm": "1mm",
}
"""How the report names each Table II condition."""
PAPER_TABLE_I: dict[tuple[str, bool, bool, bool], float] = {
    ("space_mouse", False, False, False): 100.0,
    ("space_mouse", False, False, True): 13.33,
    ("space_mouse", False, True, False): 90.0,
    ("space_mouse", False, True, True): 20.0,
    ("space_mouse", True, False, False): 100.0,
    ("space_mouse", True, False, True): 70.0,
    ("space_mouse", True, True, False): 93.3,
    ("space_mouse", True, True, True): 90.0,
    ("kinesthetic", False, False, False): 100.0,
    ("kinesthetic", False, False, True): 0.0,
    ("kinesthetic", True, False, False): 100.0,
    ("kinesthetic", True, False, True): 73.33,
}
"""Paper's Table I (real bimanual robot, EnBIP): success [%] by (collection, extended dataset,
with F/T data, perturbed start). Kinesthetic rows have no F/T (the paper's sensor read the
teacher's hands)."""


@dataclass(frozen=True, kw_only=True)
class ReproduceConfig:
    """What ``bimanual reproduce`` runs."""

    trials: int = 30
    """Trials per model and condition (paper: 30)."""
    n_demos: int = 30
    """Demos per training dataset (paper: 30)."""
    seed: int = 21
    """Dataset seed."""
    eval_seed: int = 31
    """Evaluation seed (start poses, pushes)."""
    collections: tuple[Collection, ...] = COLLECTIONS
    """Demo collections to train on."""
    tables: tuple[int, ...] = (1, 2)
    """Paper tables to run."""
    backend: BackendConfig = field(default_factory=BackendConfig)
    """Where demos and trials run."""
    timeout_s: float = EpisodeSettings.timeout_s
    """Per-trial timeout [s] (raised to 2.5 × the longest demo, as ``bimanual eval``)."""
    progress: bool = True
    """Progress bars on stderr."""
    resume: bool = False
    """Reuse every condition whose ``results.json`` in the output folder was written with the
    same evaluation settings (execution settings such as workers and backend aside), so a run
    cut short goes on where it stopped. Datasets found in the folder are always reused."""

    def __post_init__(self) -> None:
        if self.trials < 1 or self.n_demos < 2:
            raise ConfigError(
                f"expected trials >= 1 and n_demos >= 2, got {self.trials}, {self.n_demos}"
            )
        bad = [c for c in self.collections if c not in COLLECTIONS] + [
            t for t in self.tables if t not in (1, 2)
        ]
        if bad or not self.collections or not self.tables:
            raise ConfigError(
                f"expected collections in {COLLECTIONS} and tables in (1, 2), "
                f"got {self.collections}, {self.tables}"
            )


def table_one_rows(collection: Collection) -> list[tuple[bool, bool, bool]]:
    """(extended, F/T, perturbed) rows of Table I for a collection (scripted: all eight)."""
    rows = [(e, f, p) for e in (False, True) for f in (False, True) for p in (False, True)]
    return [r for r in rows if collection != "kinesthetic" or not r[1]]


def dataset(
    config: ReproduceConfig, out: Path, collection: Collection, scene: str, margin_m: float
) -> Path:
    """Generate (or reuse) one training dataset; returns its HDF5 path."""
    from sim.dataset import save_demos
    from sim.generate import GenerateConfig, generate_demos
    from sim.operator_params import APP_RECORD_HZ

    human = collection != "scripted"
    spread = "extended" if margin_m > 0.01 else "standard"
    name = f"{collection}_{scene}_{spread}_{config.n_demos}_seed{config.seed}"
    path = out / "datasets" / name / "demos.hdf5"
    if path.is_file():
        return path
    gen = GenerateConfig(
        scene=scene,  # type: ignore[arg-type]
        tolerance_mm=1.0,
        n=config.n_demos,
        seed=config.seed,
        start_margin_m=margin_m,
        operator="human" if human else "scripted",
        rate_hz=APP_RECORD_HZ if human else 100.0,
        **({"modality": collection} if human else {}),  # type: ignore[arg-type]
    )
    from tqdm import tqdm

    with tqdm(
        total=gen.n, desc=name, unit="demo", file=sys.stderr, disable=not config.progress
    ) as bar:
        demos, _ = generate_demos(gen, backend=config.backend, on_done=lambda _d: bar.update())
    env_kwargs = {
        "scene": scene,
        "tolerance_mm": 1.0,
        "start_margin_m": margin_m,
        "rate_hz": gen.rate_hz,
    }
    if human:
        env_kwargs |= {"operator": "human", "modality": gen.modality}
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_demos(path, demos, env_kwargs=env_kwargs)


EXECUTION_FIELDS = frozenset({"workers", "backend", "ray_address"})
"""`EvalConfig` fields that say where trials run, not what they measure (ignored by resume)."""


def _settings(config: dict[str, Any]) -> dict[str, Any]:
    """What an evaluation measures, as JSON would store it (tuples as lists)."""
    plain: dict[str, Any] = json.loads(json.dumps(config))
    return {k: v for k, v in plain.items() if k not in EXECUTION_FIELDS}


def _policy_settings(cfg: EvalConfig) -> dict[str, dict[str, Any]]:
    """The settings each model of ``cfg`` runs with: the defaults a freshly trained model gets
    (:class:`learning.registry.PolicySettings`) and the config's overrides."""
    s = asdict(PolicySettings(**cfg.policy_overrides))
    return {kind: s for kind in cfg.models}


def _finished(out: Path, cfg: EvalConfig) -> dict[str, Any] | None:
    """The results of an earlier evaluation in ``out`` with ``cfg``'s settings, if any."""
    try:
        earlier = json.loads((out / "results.json").read_text())
        same = _settings(earlier["config"]) == _settings(asdict(cfg))
        # ... and with the policy settings of today's defaults (which the config does not hold)
        same = same and earlier["policy_settings"] == _settings(_policy_settings(cfg))
    except (OSError, ValueError, KeyError, TypeError):
        return None  # none, unreadable or from another version: evaluate again
    return earlier if same else None


def _eval(config: ReproduceConfig, out: Path, reused: list[str], **fields: Any) -> dict[str, Any]:
    b = config.backend
    cfg = EvalConfig(
        trials=config.trials,
        seed=config.eval_seed,
        episode=EpisodeSettings(timeout_s=config.timeout_s),
        workers=b.workers,
        backend=b.kind,
        ray_address=b.ray_address,
        **fields,
    )
    if config.resume and (earlier := _finished(out, cfg)) is not None:
        reused.append(str(out))
        return earlier
    return evaluate(cfg, out, progress=config.progress)


def reproduce(config: ReproduceConfig, out: str | Path) -> dict[str, Any]:
    """Run every requested condition into ``out``; writes and returns the report's content."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"table2": {}, "table1": {}, "reused": []}
    with backend_session(config.backend):
        for c in config.collections:
            if 2 in config.tables:
                train = dataset(config, out, c, "single", 0.01)
                for cond, fields in TABLE_II_CONDITIONS.items():
                    res = _eval(
                        config,
                        out / "table2" / c / cond,
                        results["reused"],
                        scene="single",
                        models=("promp", "enbip"),
                        train_path=str(train),
                        **fields,
                    )
                    results["table2"][(c, cond)] = res["summary"]
                    save_report(config, results, out)
            if 1 in config.tables:
                for extended, ft, perturbed in table_one_rows(c):
                    train = dataset(config, out, c, "bimanual", 0.03 if extended else 0.01)
                    name = "_".join(
                        (
                            ("standard", "extended")[extended],
                            ("joints", "ft")[ft],
                            ("fixed", "varied")[perturbed],
                        )
                    )
                    res = _eval(
                        config,
                        out / "table1" / c / name,
                        results["reused"],
                        scene="bimanual",
                        models=("enbip",),
                        train_path=str(train),
                        varied_start=perturbed,
                        observe=("joints", "ft") if ft else ("joints",),
                    )
                    results["table1"][(c, extended, ft, perturbed)] = res["summary"]["enbip"]
                    save_report(config, results, out)
    save_report(config, results, out, complete=True)
    return results


def save_report(
    config: ReproduceConfig, results: dict[str, Any], out: Path, *, complete: bool = False
) -> None:
    """(Re)write ``out/report.md`` atomically; written after every condition, so a run cut short
    reports what it finished and lists the rest as pending."""
    from sim.atomic_write import write_file_atomic

    text = format_report(config, results, command=command_line(config, out), complete=complete)
    write_file_atomic(out / "report.md", text.encode())


def command_line(config: ReproduceConfig, out: Path) -> str:
    """The ``bimanual reproduce`` command that runs ``config`` into ``out``."""
    b = config.backend
    parts = [
        f"bimanual reproduce --out {out} --trials {config.trials} --n-demos {config.n_demos}",
        f"--seed {config.seed} --eval-seed {config.eval_seed}",
        f"--collections {','.join(config.collections)}",
        f"--tables {','.join(map(str, config.tables))}",
        f"--timeout {config.timeout_s:g} --workers {b.workers} --backend {b.kind}",
    ]
    if b.ray_address is not None:
        parts.append(f"--ray-address {b.ray_address}")
    if config.resume:
        parts.append("--resume")
    return " ".join(parts)


def _pct(summary: dict[str, Any]) -> str:
    return f"{summary['success_rate']:.1f} % ({summary['successes']}/{summary['n']})"


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def format_report(
    config: ReproduceConfig, results: dict[str, Any], *, command: str, complete: bool = True
) -> str:
    """The markdown report: our success rates beside the paper's, and the phase figures.
    ``complete=False``: the run is still going (or was cut short); conditions not evaluated yet
    read "pending" and the report says so at its top."""
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    b = config.backend
    lines = [
        "# Reproduction of the paper's Tables I and II",
        "",
        f"Command: `{command}`  ",
        f"Date: {now}, commit `{_commit()}`, backend `{b.kind}` "
        f"({b.ray_address or f'{b.workers} workers'}).  ",
        f"{config.n_demos} demos per dataset (seed {config.seed}), {config.trials} trials per "
        f"row (evaluation seed {config.eval_seed}), {config.timeout_s:g} s timeout.  ",
        "Policy settings (`learning.registry.PolicySettings` defaults of this commit; each "
        "condition's results.json records the settings it ran with): "
        + ", ".join(f"{k} = {v}" for k, v in asdict(PolicySettings()).items())
        + ".",
        "",
    ]
    if not complete:
        lines += [
            "**Incomplete:** the run had not finished when this report was written; rows marked "
            "pending were not evaluated yet (`--resume` into the same folder goes on from here).",
            "",
        ]
    if results.get("reused"):
        lines += [
            f"Resumed: {len(results['reused'])} conditions were evaluated by an earlier run into "
            "this folder with the same settings and reused (their results.json keeps that run's "
            "timings).",
            "",
        ]
    if 2 in config.tables:
        cols = list(config.collections)
        lines += [
            "## Table II: simulated single-arm insertion (trained on 1 mm demos)",
            "",
            "| model | condition | " + " | ".join(cols) + " | paper |",
            "| --- | --- | " + " | ".join("---" for _ in cols) + " | --- |",
        ]
        for model in ("promp", "enbip"):
            for cond in TABLE_II_CONDITIONS:
                cells = [
                    _pct(results["table2"][(c, cond)][model])
                    if (c, cond) in results["table2"]
                    else "pending"
                    for c in cols
                ]
                paper = f"{PAPER_TABLE_II[(model, cond)]:.1f} %"
                label = TABLE_II_LABELS[cond]
                lines.append(f"| {model} | {label} | " + " | ".join(cells) + f" | {paper} |")
        lines += ["", "Phase over time (every trial grey, mean red, ±1 std blue):", ""]
        for c in cols:
            figs = [
                f"![{c} {m} {cond}](table2/{c}/{cond}/phase_{m}.png)"
                for cond in TABLE_II_CONDITIONS
                for m in ("promp", "enbip")
                if (c, cond) in results["table2"]
            ]
            if figs:
                lines += [f"{c}: " + " ".join(figs), ""]
    if 1 in config.tables:
        lines += [
            "## Table I: bimanual insertion, EnBIP (6 mm; paper: real robot)",
            "",
            "| collection | extended | F/T | perturbed | ours | paper |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for c in config.collections:
            for e, f, p in table_one_rows(c):
                s = results["table1"].get((c, e, f, p))
                rate = PAPER_TABLE_I.get((c, e, f, p))
                ticks = " | ".join("✓" if v else "" for v in (e, f, p))
                ref = "—" if rate is None else f"{rate:.1f} %"
                ours = "pending" if s is None else _pct(s)
                lines.append(f"| {c} | {ticks} | {ours} | {ref} |")
        lines += ["", "Figures: `table1/<collection>/<row>/phase_enbip.png`.", ""]
    return "\n".join(lines) + "\n"
