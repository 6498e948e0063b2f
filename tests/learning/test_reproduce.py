"""``bimanual reproduce --trials 3``: the smoke runs of the paper's tables (CI).

Kept to ≈ 50 trials: Table II on scripted and kinesthetic-operator demos, Table I on the
kinesthetic ones (3 demos per dataset, three trials per row). Each report must carry every row,
our rate as the row's results.json has it, the paper's number beside it, and links to figures
that exist.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from learning.evaluate import EvalConfig
from learning.registry import PolicySettings
from learning.reproduce import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    TABLE_II_CONDITIONS,
    TABLE_II_LABELS,
    table_one_rows,
)
from server.cli import main

SMOKE = ("--trials", "3", "--n-demos", "3", "--workers", "2", "--no-progress")


def _reproduce(out: Path, *args: str) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(["reproduce", "--out", str(out), *SMOKE, *args])


def _rate(path: Path, model: str) -> str:
    s = json.loads(path.read_text())["summary"][model]
    return f"{s['success_rate']:.1f} % ({s['successes']}/{s['n']})"


def _figures_exist(out: Path, report: str) -> list[str]:
    figures = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert all((out / f).is_file() and (out / f).stat().st_size > 1000 for f in figures)
    return figures


@pytest.mark.slow
def test_table_two_has_every_row_with_our_rate_beside_the_paper_s(tmp_path: Path) -> None:
    rc = _reproduce(tmp_path, "--collections", "scripted,kinesthetic", "--tables", "2")
    assert rc == 0
    report = (tmp_path / "report.md").read_text()
    assert (
        f"Command: `bimanual reproduce --out {tmp_path} --trials 3 --n-demos 3 --seed 21 "
        "--eval-seed 31 --collections scripted,kinesthetic --tables 2"
    ) in report
    for model in ("promp", "enbip"):
        for cond in TABLE_II_CONDITIONS:
            ours = [
                _rate(tmp_path / "table2" / c / cond / "results.json", model)
                for c in ("scripted", "kinesthetic")
            ]
            label = TABLE_II_LABELS[cond]
            paper = PAPER_TABLE_II[(model, cond)]
            assert f"| {model} | {label} | {ours[0]} | {ours[1]} | {paper:.1f} % |" in report
    assert "## Table I:" not in report
    assert len(_figures_exist(tmp_path, report)) == 2 * len(TABLE_II_CONDITIONS) * 2


@pytest.mark.slow
def test_table_one_has_the_paper_s_kinesthetic_rows(tmp_path: Path) -> None:
    rc = _reproduce(tmp_path, "--collections", "kinesthetic", "--tables", "1")
    assert rc == 0
    report = (tmp_path / "report.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| kinesthetic |")]
    assert len(rows) == len(table_one_rows("kinesthetic")) == 4
    for e, f, p in table_one_rows("kinesthetic"):
        name = "_".join((("standard", "extended")[e], ("joints", "ft")[f], ("fixed", "varied")[p]))
        ours = _rate(tmp_path / "table1" / "kinesthetic" / name / "results.json", "enbip")
        ticks = " | ".join("✓" if v else "" for v in (e, f, p))
        assert (
            f"| kinesthetic | {ticks} | {ours} | {PAPER_TABLE_I[('kinesthetic', e, f, p)]:.1f} % |"
            in report
        )
        assert (tmp_path / "table1" / "kinesthetic" / name / "phase_enbip.png").is_file()
    assert "## Table II" not in report
    names = sorted(p.name for p in (tmp_path / "datasets").iterdir())
    assert names == [f"kinesthetic_bimanual_{s}_3_seed21" for s in ("extended", "standard")]


def _fake_evaluate(calls: list[Path]) -> Callable[..., dict[str, Any]]:
    """An `evaluate` that writes results.json as the real one does, without running trials."""
    from dataclasses import asdict

    def fake(cfg: EvalConfig, out: Path, *, progress: bool = True) -> dict[str, Any]:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        calls.append(out)
        n = cfg.trials
        summary = {m: {"success_rate": 100.0, "successes": n, "n": n} for m in cfg.models}
        # evaluate's record of what freshly trained models (default settings) ran with
        settings = asdict(PolicySettings(**cfg.policy_overrides))
        policy = {m: json.loads(json.dumps(settings)) for m in cfg.models}
        result = {"config": asdict(cfg), "summary": summary, "policy_settings": policy}
        (out / "results.json").write_text(json.dumps(result))
        return result

    return fake


def test_resume_reuses_only_conditions_evaluated_with_the_same_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--resume`` skips a condition whose results.json has the same evaluation settings
    (workers aside), evaluates again when a setting differs or the file is unreadable, and the
    report says how many it reused."""
    import learning.reproduce as rp

    calls: list[Path] = []
    monkeypatch.setattr(rp, "evaluate", _fake_evaluate(calls))
    monkeypatch.setattr(rp, "dataset", lambda config, out, *a: out / "datasets" / "d.hdf5")
    base = ("--collections", "scripted", "--tables", "2", "--trials", "3", "--no-progress")

    def run(*more: str) -> int:
        return main(["reproduce", "--out", str(tmp_path), *base, *more])

    with contextlib.redirect_stdout(io.StringIO()):
        assert run("--workers", "1") == 0
        n = len(TABLE_II_CONDITIONS)
        assert len(calls) == n and "Resumed" not in (tmp_path / "report.md").read_text()
        assert run("--workers", "2") == 0  # no --resume: everything again
        assert len(calls) == 2 * n
        (tmp_path / "table2" / "scripted" / "1mm" / "results.json").write_text("{trunc")
        assert run("--workers", "2", "--resume") == 0
        assert calls[2 * n :] == [tmp_path / "table2" / "scripted" / "1mm"]
        report = (tmp_path / "report.md").read_text()
        assert f"Resumed: {n - 1} conditions" in report and report.rstrip().endswith("png)")
        assert "--resume" in report.split("\n")[2]
        assert "reference_lead_s = 2.0" in report  # the policy settings it ran with
        # A condition run with other policy defaults (before session 9: tau = 1.5 s) is redone.
        path = tmp_path / "table2" / "scripted" / "5mm" / "results.json"
        old = json.loads(path.read_text())
        for s in old["policy_settings"].values():
            s["velocity_reversion_s"] = 1.5
        path.write_text(json.dumps(old))
        assert run("--workers", "2", "--resume") == 0
        assert calls[2 * n + 1 :] == [tmp_path / "table2" / "scripted" / "5mm"]
        assert run("--resume", "--eval-seed", "32") == 0  # another setting: nothing reused
        assert len(calls) == 3 * n + 2


def test_a_run_cut_short_leaves_a_report_of_what_it_finished(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The report is rewritten after every condition: a run stopped in its second condition
    reports the first, marks the rest pending and says it is incomplete; ``--resume`` finishes
    it and the mark goes."""
    import learning.reproduce as rp

    calls: list[Path] = []
    fake = _fake_evaluate(calls)

    def cut_after_one(cfg: EvalConfig, out: Path, *, progress: bool = True) -> dict[str, Any]:
        if calls:
            raise KeyboardInterrupt
        return fake(cfg, out, progress=progress)

    monkeypatch.setattr(rp, "dataset", lambda config, out, *a: out / "datasets" / "d.hdf5")
    base = ("--out", str(tmp_path), "--collections", "scripted", "--tables", "2", "--trials", "3")
    monkeypatch.setattr(rp, "evaluate", cut_after_one)
    with contextlib.redirect_stdout(io.StringIO()), pytest.raises(KeyboardInterrupt):
        main(["reproduce", *base, "--no-progress"])
    report = (tmp_path / "report.md").read_text()
    assert "**Incomplete:**" in report
    first, *rest = TABLE_II_CONDITIONS
    for model in ("promp", "enbip"):
        assert f"| {model} | {first} | 100.0 % (3/3) |" in report
        for cond in rest:
            assert f"| {model} | {TABLE_II_LABELS[cond]} | pending |" in report
    monkeypatch.setattr(rp, "evaluate", fake)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["reproduce", *base, "--no-progress", "--resume"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "Incomplete" not in report and "pending" not in report
    assert "Resumed: 1 conditions" in report and calls[1:] == [
        tmp_path / "table2" / "scripted" / c for c in rest
    ]
