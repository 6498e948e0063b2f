"""Export of a study as CSV files and one JSON document.

Files written to the output folder:

- ``tlx.csv``: one row per TLX administration — ratings, tallies (weights), weighted, raw and the
  per-subscale adjusted scores, performance-scale convention, timestamps.
- ``comparisons.csv``: one row per answered pair (sides as presented, winner, timestamps).
- ``demos.csv``: one row per linked demonstration with its statistics.
- ``participant_condition.csv``: TLX and demo-statistic means per participant × condition.
- ``study.json``: all of the above plus the study configuration, participants and the summary.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from server.study import tlx
from server.study.analysis import TLX_METRICS, participant_condition_table, scored_tlx, summary
from server.study.records import comparison_rows, demo_rows
from server.study.store import StudyStore

CSV_FILES = ("tlx.csv", "comparisons.csv", "demos.csv", "participant_condition.csv")
"""The export's CSV files (the experimenter page offers each for download)."""
EXPORT_FILES = (*CSV_FILES, "study.json")


def _flat_tlx(row: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in row.items() if k not in ("ratings", "weights")}
    out |= {f"rating_{s}": row["ratings"][s] for s in tlx.SUBSCALES}
    out |= {f"weight_{s}": row["weights"][s] for s in tlx.SUBSCALES}
    return out


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})


def _json_safe(x: object) -> object:
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


TLX_COLUMNS = [
    "participant",
    "session_id",
    "block",
    "condition",
    "method",
    "variant",
    "after_trial",
    "performance_scale",
    "started_at",
    "submitted_at",
    "weightset_id",
    *(f"rating_{s}" for s in tlx.SUBSCALES),
    *(f"weight_{s}" for s in tlx.SUBSCALES),
    *TLX_METRICS,
]
COMPARISON_COLUMNS = [
    "participant",
    "weightset_id",
    "block",
    "condition",
    "position",
    "left",
    "right",
    "winner",
    "answered_at",
    "started_at",
    "submitted_at",
    "presentation_seed",
]
DEMO_COLUMNS = [
    "participant",
    "session_id",
    "block",
    "condition",
    "method",
    "variant",
    "trial",
    "demo_id",
    "linked_at",
    "ldlj",
    "pre_insertion_spread_m",
    "duration_s",
    "insertion_index",
    "n_samples",
]
TABLE_COLUMNS = [
    "participant",
    "condition",
    "method",
    "variant",
    "block",
    "n_demos",
    "n_demos_with_stats",
    "ldlj",
    "pre_insertion_spread_m",
    "duration_s",
    "performance_scale",
    *(f"rating_{s}" for s in tlx.SUBSCALES),
    *(f"weight_{s}" for s in tlx.SUBSCALES),
    *TLX_METRICS,
]


def export_study(store: StudyStore, study_id: int, out_dir: Path) -> list[Path]:
    """Write the export files (see module docstring) to ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    info = store.study(study_id)
    tlx_flat = [_flat_tlx(r) for r in scored_tlx(store, study_id)]
    comps = comparison_rows(store, study_id)
    demos = demo_rows(store, study_id)
    table = participant_condition_table(store, study_id)
    _write_csv(out_dir / "tlx.csv", tlx_flat, TLX_COLUMNS)
    _write_csv(out_dir / "comparisons.csv", comps, COMPARISON_COLUMNS)
    _write_csv(out_dir / "demos.csv", demos, DEMO_COLUMNS)
    _write_csv(out_dir / "participant_condition.csv", table, TABLE_COLUMNS)
    conds = info["config"].conditions
    doc = {
        "study": {
            "id": info["id"],
            "name": info["name"],
            "description": info["description"],
            "created_at": info["created_at"],
            "config": info["config"].to_json(),
        },
        "participants": [
            p | {"order_labels": [conds[i].label for i in p["order"]]}
            for p in store.participants(study_id)
        ],
        "tlx": tlx_flat,
        "comparisons": comps,
        "demos": demos,
        "participant_condition": table,
        "summary": summary(store, study_id),
    }
    (out_dir / "study.json").write_text(
        json.dumps(_json_safe(doc), indent=2, allow_nan=False), encoding="utf-8"
    )
    return [out_dir / name for name in EXPORT_FILES]
