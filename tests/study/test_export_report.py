"""Export round trip, report generation and the CLI on the synthetic study."""

from __future__ import annotations

import csv
import json
import struct
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from scipy import stats

from server.cli import main
from server.study import tlx
from server.study.export import export_study
from server.study.records import comparison_rows, demo_rows, tlx_rows
from server.study.report import write_report
from server.study.store import StudyStore


def _csv(path: Path) -> list[dict]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_export_round_trip(synth_store: tuple[StudyStore, int], tmp_path: Path) -> None:
    store, sid = synth_store
    paths = export_study(store, sid, tmp_path)
    assert [p.name for p in paths] == [
        "tlx.csv",
        "comparisons.csv",
        "demos.csv",
        "participant_condition.csv",
        "study.json",
    ]
    rows = _csv(tmp_path / "tlx.csv")
    stored = tlx_rows(store, sid)
    assert len(rows) == len(stored) == 16  # 8 participants × 2 conditions
    for row, rec in zip(rows, stored, strict=True):
        assert row["participant"] == rec["participant"] and row["condition"] == rec["condition"]
        r = {s: int(row[f"rating_{s}"]) for s in tlx.SUBSCALES}
        w = {s: int(row[f"weight_{s}"]) for s in tlx.SUBSCALES}
        assert r == rec["ratings"] and w == rec["weights"] and sum(w.values()) == 15
        assert float(row["weighted"]) == pytest.approx(sum(w[s] * r[s] for s in r) / 15)
        assert float(row["raw"]) == pytest.approx(sum(r.values()) / 6)
        assert row["performance_scale"] == "good_to_poor"
    # tallies in tlx.csv equal counting the winners in comparisons.csv
    wins: dict[str, dict[str, int]] = defaultdict(lambda: dict.fromkeys(tlx.SUBSCALES, 0))
    comps = _csv(tmp_path / "comparisons.csv")
    assert len(comps) == len(comparison_rows(store, sid)) == 8 * 15  # weights once per person
    for c in comps:
        assert c["winner"] in (c["left"], c["right"])
        wins[c["weightset_id"]][c["winner"]] += 1
    for row in rows:
        assert wins[row["weightset_id"]] == {s: int(row[f"weight_{s}"]) for s in tlx.SUBSCALES}
    demos = _csv(tmp_path / "demos.csv")
    assert [int(d["demo_id"]) for d in demos] == [d["demo_id"] for d in demo_rows(store, sid)]
    assert len(demos) == 8 * 2 * 3
    doc = json.loads((tmp_path / "study.json").read_text())
    assert doc["study"]["config"]["synthetic"] is True
    assert len(doc["participants"]) == 8
    assert doc["tlx"][0]["weighted"] == pytest.approx(float(rows[0]["weighted"]))
    table = _csv(tmp_path / "participant_condition.csv")
    assert len(table) == 16
    first = [
        d
        for d in demos
        if d["participant"] == table[0]["participant"] and d["condition"] == table[0]["condition"]
    ]
    assert float(table[0]["duration_s"]) == pytest.approx(
        np.mean([float(d["duration_s"]) for d in first])
    )


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_report_figures_and_table(synth_store: tuple[StudyStore, int], tmp_path: Path) -> None:
    store, sid = synth_store
    out = write_report(store, sid, tmp_path)
    assert [p.name for p in out] == ["tlx.png", "demos.png", "summary.json", "summary.md"]
    assert _png_size(tmp_path / "tlx.png") == (900, 450)
    assert _png_size(tmp_path / "demos.png") == (1000, 400)
    for name in ("tlx.png", "demos.png"):
        assert (tmp_path / name).stat().st_size > 20_000
        img = imread(tmp_path / name)[..., :3]
        red = np.sum(img[..., 0] - img[..., 2] > 0.25)
        blue = np.sum(img[..., 2] - img[..., 0] > 0.25)
        assert red > 50 and blue > 50, name  # both methods are drawn

    summ = json.loads((tmp_path / "summary.json").read_text())
    assert summ["n_participants"] == 8
    # recompute from raw records, independently of the analysis module
    per: dict[str, dict[str, dict[str, list[float]]]] = defaultdict(
        lambda: {"space_mouse": defaultdict(list), "kinesthetic": defaultdict(list)}
    )
    for r in tlx_rows(store, sid):
        w, x = r["weights"], r["ratings"]
        per["weighted"][r["method"]][r["participant"]].append(
            sum(w[s] * x[s] for s in tlx.SUBSCALES) / 15
        )
        per["adjusted_frustration"][r["method"]][r["participant"]].append(
            w["frustration"] * x["frustration"] / 5
        )
    for d in demo_rows(store, sid):
        for m in ("duration_s", "pre_insertion_spread_m", "ldlj"):
            per[m][d["method"]][d["participant"]].append(d[m])
    table = {row["metric"]: row for row in summ["table"]}
    scale = {"pre_insertion_spread_m": 100.0}
    for metric, by_method in per.items():
        codes = sorted(by_method["space_mouse"])
        sm = np.array([np.mean(by_method["space_mouse"][c]) for c in codes])
        ki = np.array([np.mean(by_method["kinesthetic"][c]) for c in codes])
        k = scale.get(metric, 1.0)
        row = table[metric]
        assert row["mean_space_mouse"] == pytest.approx(sm.mean() * k)
        assert row["mean_kinesthetic"] == pytest.approx(ki.mean() * k)
        assert row["sd_space_mouse"] == pytest.approx(sm.std(ddof=1) * k)
        assert row["n_pairs"] == 8
        res = stats.wilcoxon(sm, ki)
        assert row["p_value"] == pytest.approx(res.pvalue)
        assert row["wilcoxon_w"] == pytest.approx(res.statistic)
    # the synthetic Space-Mouse demos are longer, jerkier and more spread, and more demanding
    assert table["duration_s"]["mean_space_mouse"] > 2 * table["duration_s"]["mean_kinesthetic"]
    assert table["ldlj"]["mean_space_mouse"] < table["ldlj"]["mean_kinesthetic"]
    assert table["weighted"]["mean_space_mouse"] > table["weighted"]["mean_kinesthetic"]
    md = (tmp_path / "summary.md").read_text()
    assert "8 participants" in md
    assert f"{table['weighted']['mean_space_mouse']:.2f}" in md


def test_cli_synth_export_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert main(["study", "synth", "--participants", "4", "--seed", "5", "--data", str(data)]) == 0
    assert "created synthetic study 1 'synthetic-seed5' with 4 participants" in (
        capsys.readouterr().out
    )
    assert (data / "catalog.sqlite3").exists()
    assert (
        main(
            [
                "study",
                "export",
                "synthetic-seed5",
                "--out",
                str(tmp_path / "e"),
                "--data",
                str(data),
            ]
        )
        == 0
    )
    assert len(_csv(tmp_path / "e" / "tlx.csv")) == 8
    assert main(["study", "report", "1", "--out", str(tmp_path / "r"), "--data", str(data)]) == 0
    assert (tmp_path / "r" / "tlx.png").stat().st_size > 20_000
    capsys.readouterr()
    assert main(["study", "report", "nope", "--out", str(tmp_path / "r"), "--data", str(data)]) == 2
    assert capsys.readouterr().err == "bimanual study: error: no study with id or name 'nope'\n"
    # same seed, same answers: a second synthetic study reproduces the first
    main(
        [
            "study",
            "synth",
            "--participants",
            "4",
            "--seed",
            "5",
            "--name",
            "again",
            "--data",
            str(data),
        ]
    )
    store = StudyStore(data / "catalog.sqlite3")
    a = [r["ratings"] for r in tlx_rows(store, 1)]
    b = [r["ratings"] for r in tlx_rows(store, 2)]
    assert a == b
    assert [d["duration_s"] for d in demo_rows(store, 1)] == [
        d["duration_s"] for d in demo_rows(store, 2)
    ]
