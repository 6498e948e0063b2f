"""``bimanual reproduce --trials 3``: the smoke run of the paper's tables (CI).

Scripted and kinesthetic-operator demos (3 per dataset), Table II and Table I, three trials per
row; the report must carry every row, our rate as the row's results.json has it, the paper's
number beside it, and links to figures that exist.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from learning.reproduce import PAPER_TABLE_I, PAPER_TABLE_II, TABLE_II_CONDITIONS, table_one_rows
from server.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    out = tmp_path_factory.mktemp("reproduce")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(
            [
                "reproduce",
                "--out",
                str(out),
                "--trials",
                "3",
                "--n-demos",
                "3",
                "--collections",
                "scripted,kinesthetic",
                "--workers",
                "2",
                "--no-progress",
            ]
        )
    return rc, out


def _rate(path: Path, model: str) -> str:
    s = json.loads(path.read_text())["summary"][model]
    return f"{s['success_rate']:.1f} % ({s['successes']}/{s['n']})"


@pytest.mark.slow
def test_the_report_has_every_row_with_our_rate_beside_the_paper_s(run) -> None:
    rc, out = run
    assert rc == 0
    report = (out / "report.md").read_text()
    assert (
        f"Command: `bimanual reproduce --out {out} --trials 3 --n-demos 3 --seed 21 "
        "--eval-seed 31 --collections scripted,kinesthetic --tables 1,2"
    ) in report
    for model in ("promp", "enbip"):
        for cond in TABLE_II_CONDITIONS:
            ours = [
                _rate(out / "table2" / c / cond / "results.json", model)
                for c in ("scripted", "kinesthetic")
            ]
            label = cond.replace("_push", " + push")
            paper = PAPER_TABLE_II[(model, cond)]
            assert f"| {model} | {label} | {ours[0]} | {ours[1]} | {paper:.1f} % |" in report
    table_one = [
        line for line in report.splitlines() if re.match(r"\| (scripted|kinesthetic) \|", line)
    ]
    assert (
        len(table_one) == len(table_one_rows("scripted")) + len(table_one_rows("kinesthetic")) == 12
    )
    for c in ("scripted", "kinesthetic"):
        for e, f, p in table_one_rows(c):
            name = "_".join(
                (("standard", "extended")[e], ("joints", "ft")[f], ("fixed", "varied")[p])
            )
            ours = _rate(out / "table1" / c / name / "results.json", "enbip")
            paper = PAPER_TABLE_I.get((c, e, f, p))
            ticks = " | ".join("✓" if v else "" for v in (e, f, p))
            ref = "—" if paper is None else f"{paper:.1f} %"
            assert f"| {c} | {ticks} | {ours} | {ref} |" in report
    figures = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert len(figures) == 2 * 3 * 2
    assert all((out / f).is_file() and (out / f).stat().st_size > 1000 for f in figures)
