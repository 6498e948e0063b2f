"""Read-only queries returning a study's stored raw records as plain dictionaries."""

from __future__ import annotations

import sqlite3
from typing import Any

from server.study import tlx
from server.study.design import Condition
from server.study.store import StudyStore


def _row_head(r: sqlite3.Row, cond: Condition) -> dict[str, Any]:
    """Columns that identify a row: participant, session, block (1-based) and condition."""
    return {
        "participant": r["code"],
        "session_id": r["session_id"],
        "block": r["block"] + 1,
        "condition": cond.label,
        "method": cond.method,
        "variant": cond.variant,
    }


def _conditions(store: StudyStore, study_id: int) -> list[Condition]:
    return list(store.study(study_id)["config"].conditions)


def comparison_rows(store: StudyStore, study_id: int) -> list[dict[str, Any]]:
    """Every answered pair: participant, weight-set, block, condition, position, sides, winner."""
    conds = _conditions(store, study_id)
    with store.connect() as con:
        rows = con.execute(
            "SELECT p.code, w.id AS weightset_id, w.presentation_seed, w.submitted_at, "
            "w.started_at, b.position AS block, b.condition_index, c.position, c.left_subscale, "
            "c.right_subscale, c.winner, c.answered_at "
            "FROM study_comparisons c JOIN study_weightsets w ON c.weightset_id=w.id "
            "JOIN study_blocks b ON w.block_id=b.id JOIN study_participants p "
            "ON w.participant_id=p.id WHERE p.study_id=? ORDER BY p.position, w.id, c.position",
            (study_id,),
        ).fetchall()
    return [
        {
            "participant": r["code"],
            "weightset_id": r["weightset_id"],
            "block": r["block"] + 1,
            "condition": conds[r["condition_index"]].label,
            "position": r["position"],
            "left": r["left_subscale"],
            "right": r["right_subscale"],
            "winner": r["winner"],
            "answered_at": r["answered_at"],
            "started_at": r["started_at"],
            "submitted_at": r["submitted_at"],
            "presentation_seed": r["presentation_seed"],
        }
        for r in rows
    ]


def tlx_rows(store: StudyStore, study_id: int) -> list[dict[str, Any]]:
    """One row per TLX administration with its ratings and the tallies of its weight-set."""
    conds = _conditions(store, study_id)
    winners: dict[int, list[str]] = {}
    for c in comparison_rows(store, study_id):
        winners.setdefault(c["weightset_id"], []).append(c["winner"])
    with store.connect() as con:
        rows = con.execute(
            "SELECT t.*, p.code, p.position AS ppos, b.position AS block, b.session_id "
            "FROM study_tlx t JOIN study_participants p ON t.participant_id=p.id "
            "JOIN study_blocks b ON t.block_id=b.id WHERE p.study_id=? "
            "ORDER BY p.position, b.position",
            (study_id,),
        ).fetchall()
        ratings: dict[int, dict[str, int]] = {}
        for r in con.execute(
            "SELECT r.tlx_id, r.subscale, r.rating FROM study_ratings r JOIN study_tlx t "
            "ON r.tlx_id=t.id JOIN study_participants p ON t.participant_id=p.id "
            "WHERE p.study_id=?",
            (study_id,),
        ):
            ratings.setdefault(r["tlx_id"], {})[r["subscale"]] = r["rating"]
    out = []
    for r in rows:
        cond = conds[r["condition_index"]]
        out.append(
            {
                **_row_head(r, cond),
                "after_trial": r["after_trial"],
                "performance_scale": r["performance_scale"],
                "started_at": r["started_at"],
                "submitted_at": r["submitted_at"],
                "weightset_id": r["weightset_id"],
                "ratings": {s: ratings[r["id"]][s] for s in tlx.SUBSCALES},
                "weights": tlx.tally(winners[r["weightset_id"]]),
            }
        )
    return out


def demo_rows(store: StudyStore, study_id: int) -> list[dict[str, Any]]:
    """One row per linked demonstration with its statistics (None when not computed)."""
    conds = _conditions(store, study_id)
    with store.connect() as con:
        rows = con.execute(
            "SELECT d.*, p.code, b.position AS block FROM study_demos d "
            "JOIN study_participants p ON d.participant_id=p.id "
            "JOIN study_blocks b ON d.block_id=b.id WHERE d.study_id=? "
            "ORDER BY p.position, b.position, d.trial",
            (study_id,),
        ).fetchall()
    out = []
    for r in rows:
        cond = conds[r["condition_index"]]
        out.append(
            {
                **_row_head(r, cond),
                "trial": r["trial"],
                "demo_id": r["demo_id"],
                "linked_at": r["linked_at"],
                "ldlj": r["ldlj"],
                "pre_insertion_spread_m": r["spread_m"],
                "duration_s": r["duration_s"],
                "insertion_index": r["insertion_index"],
                "n_samples": r["n_samples"],
            }
        )
    return out
