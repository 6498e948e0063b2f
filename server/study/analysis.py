"""Study analyses: per participant × condition tables and the paired comparison between methods.

Per method, each participant contributes one value per metric: the mean over their conditions (and
trials) with that method. Methods are compared with the Wilcoxon signed-rank test on participants
who have values for both (``scipy.stats.wilcoxon``, two-sided). Spread statistics use ddof = 1.
"""

from __future__ import annotations

import copy
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

from server.study import tlx
from server.study.records import demo_rows, tlx_rows
from server.study.store import StudyStore
from sim.vocabulary import MODALITIES

METHODS = MODALITIES
DEMO_METRICS = ("ldlj", "pre_insertion_spread_m", "duration_s")
TLX_METRICS = ("weighted", "raw", *(f"adjusted_{s}" for s in tlx.SUBSCALES))


@dataclass(frozen=True, kw_only=True)
class MetricComparison:
    """One metric compared between the two teaching methods."""

    metric: str
    """Metric name, e.g. ``weighted`` or ``duration_s``."""
    mean: dict[str, float]
    """Mean over participants per method."""
    std: dict[str, float]
    """Sample standard deviation (ddof = 1) over participants per method (nan if n < 2)."""
    n: dict[str, int]
    """Participants with a value per method."""
    n_pairs: int
    """Participants with values for both methods."""
    statistic: float
    """Wilcoxon signed-rank statistic (nan when the test is undefined)."""
    p_value: float
    """Two-sided p-value (nan when undefined: fewer than 2 pairs or all differences zero)."""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON with nan as None."""

        def clean(x: float) -> float | None:
            return None if isinstance(x, float) and math.isnan(x) else x

        return {
            "metric": self.metric,
            "mean": {k: clean(v) for k, v in self.mean.items()},
            "std": {k: clean(v) for k, v in self.std.items()},
            "n": self.n,
            "n_pairs": self.n_pairs,
            "statistic": clean(self.statistic),
            "p_value": clean(self.p_value),
        }


def scored_tlx(store: StudyStore, study_id: int) -> list[dict[str, Any]]:
    """TLX rows with ``weighted``, ``raw`` and ``adjusted_<subscale>`` scores added."""
    out = []
    for row in tlx_rows(store, study_id):
        sc = tlx.score(row["ratings"], row["weights"], performance_scale=row["performance_scale"])
        out.append(
            row
            | {"weighted": sc.weighted, "raw": sc.raw}
            | {f"adjusted_{s}": sc.adjusted[s] for s in tlx.SUBSCALES}
        )
    return out


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def participant_condition_table(store: StudyStore, study_id: int) -> list[dict[str, Any]]:
    """One row per participant × condition: TLX scores and demo-statistic means."""
    cfg = store.study(study_id)["config"]
    tlx_by = {(r["participant"], r["condition"]): r for r in scored_tlx(store, study_id)}
    demos: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in demo_rows(store, study_id):
        demos.setdefault((d["participant"], d["condition"]), []).append(d)
    rows = []
    for p in store.participants(study_id):
        for ci in p["order"]:
            cond = cfg.conditions[ci]
            key = (p["code"], cond.label)
            t = tlx_by.get(key)
            ds = [d for d in demos.get(key, []) if d["duration_s"] is not None]
            row: dict[str, Any] = {
                "participant": p["code"],
                "condition": cond.label,
                "method": cond.method,
                "variant": cond.variant,
                "block": p["order"].index(ci) + 1,
                "n_demos": len(demos.get(key, [])),
                "n_demos_with_stats": len(ds),
            }
            for m in DEMO_METRICS:
                row[m] = _mean([d[m] for d in ds]) if ds else None
            if t is not None:
                row |= {f"rating_{s}": t["ratings"][s] for s in tlx.SUBSCALES}
                row |= {f"weight_{s}": t["weights"][s] for s in tlx.SUBSCALES}
                row |= {m: t[m] for m in TLX_METRICS}
                row["performance_scale"] = t["performance_scale"]
            rows.append(row)
    return rows


def per_participant(table: list[dict[str, Any]], metric: str) -> dict[str, dict[str, float]]:
    """Per method, each participant's mean of ``metric`` over their conditions of that method."""
    per: dict[str, dict[str, list[float]]] = {m: {} for m in METHODS}
    for row in table:
        v = row.get(metric)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        per[row["method"]].setdefault(row["participant"], []).append(float(v))
    return {m: {p: float(np.mean(v)) for p, v in per[m].items()} for m in METHODS}


def compare_methods(table: list[dict[str, Any]], metric: str) -> MetricComparison:
    """Per-participant method means of ``metric`` and the paired Wilcoxon test between methods."""
    means = per_participant(table, metric)
    pairs = [p for p in means[METHODS[0]] if p in means[METHODS[1]]]
    a = np.array([means[METHODS[0]][p] for p in pairs])
    b = np.array([means[METHODS[1]][p] for p in pairs])
    stat = pval = math.nan
    if len(pairs) >= 2 and np.any(a != b):
        res = sps.wilcoxon(a, b)
        stat, pval = float(res.statistic), float(res.pvalue)
    return MetricComparison(
        metric=metric,
        mean={m: _mean(list(means[m].values())) for m in METHODS},
        std={
            m: float(np.std(list(means[m].values()), ddof=1)) if len(means[m]) > 1 else math.nan
            for m in METHODS
        },
        n={m: len(means[m]) for m in METHODS},
        n_pairs=len(pairs),
        statistic=stat,
        p_value=pval,
    )


_CACHE: dict[tuple[str, int], tuple[tuple[object, ...], dict[str, Any]]] = {}
_CACHE_LOCK = threading.Lock()


def _fingerprint(store: StudyStore, study_id: int) -> tuple[object, ...]:
    """Changes whenever anything the summary depends on changes (TLX, demos, participants)."""
    with store.connect() as con:
        return tuple(
            con.execute(
                "SELECT (SELECT created_at FROM study_studies WHERE id=?1), "
                "(SELECT COUNT(*) FROM study_participants WHERE study_id=?1), "
                "(SELECT COUNT(*) || ':' || IFNULL(MAX(t.id), 0) FROM study_tlx t "
                " JOIN study_participants p ON t.participant_id=p.id WHERE p.study_id=?1), "
                "(SELECT COUNT(*) || ':' || IFNULL(MAX(id), 0) || ':' || TOTAL(ldlj) || ':' || "
                " TOTAL(spread_m) || ':' || TOTAL(duration_s) FROM study_demos WHERE study_id=?1)",
                (study_id,),
            ).fetchone()
        )


def summary(store: StudyStore, study_id: int) -> dict[str, Any]:
    """Everything the report shows: study info, participant count, per-metric comparisons.

    Cached per study until its data change (the exact Wilcoxon test is costly with ties).
    """
    key = (str(store.db_path), study_id)
    fp = _fingerprint(store, study_id)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
    if hit is not None and hit[0] == fp:
        return copy.deepcopy(hit[1])
    result = _summary(store, study_id)
    with _CACHE_LOCK:
        _CACHE[key] = (fp, result)
    return copy.deepcopy(result)


def _summary(store: StudyStore, study_id: int) -> dict[str, Any]:
    info = store.study(study_id)
    table = participant_condition_table(store, study_id)
    return {
        "study": {"id": info["id"], "name": info["name"], "config": info["config"].to_json()},
        "n_participants": len(store.participants(study_id)),
        "methods": list(METHODS),
        "metrics": {m: compare_methods(table, m).to_json() for m in (*TLX_METRICS, *DEMO_METRICS)},
    }
