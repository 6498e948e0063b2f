"""Participant forms: the TLX pairwise comparisons and ratings, validated and stored atomically.

``participant_view`` describes what the participant page must show; ``submit_weights`` and
``submit_tlx`` validate against exactly the pairs that view presented and store everything in
one transaction.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Mapping, Sequence
from typing import Any

from server.study import tlx
from server.study.store import StudyStore


def _insert_weights(
    con: sqlite3.Connection,
    participant_id: int,
    block_id: int,
    seed: int,
    comparisons: Sequence[tlx.Comparison],
    started_at: float | None,
) -> int:
    wid = con.execute(
        "INSERT INTO study_weightsets (participant_id, block_id, presentation_seed, "
        "started_at, submitted_at) VALUES (?,?,?,?,?)",
        (participant_id, block_id, seed, started_at, time.time()),
    ).lastrowid
    order = {pair: i for i, pair in enumerate(tlx.presented_pairs(seed), start=1)}
    con.executemany(
        "INSERT INTO study_comparisons (weightset_id, position, left_subscale, "
        "right_subscale, winner, answered_at) VALUES (?,?,?,?,?,?)",
        [
            (wid, order[(c.left, c.right)], c.left, c.right, c.winner, c.answered_at)
            for c in comparisons
        ],
    )
    assert wid is not None  # set by every INSERT
    return wid


def submit_weights(
    store: StudyStore,
    study_id: int,
    code: str,
    comparisons: Sequence[tlx.Comparison],
    *,
    started_at: float | None = None,
) -> dict[str, int]:
    """Store the participant's 15 pairwise comparisons; returns the tallies (weights)."""
    with store.transaction() as con:
        prog, _, p = store.expect_step(con, study_id, code, ["weights"], "submit TLX weights")
        presented = tlx.presented_pairs(prog.presentation_seed)
        tlx.validate_comparisons(comparisons, presented)
        assert prog.current is not None
        b = store.block_row(con, p["id"], prog.current.block)
        _insert_weights(con, p["id"], b["id"], prog.presentation_seed, comparisons, started_at)
    return tlx.tally([c.winner for c in comparisons])


def submit_tlx(
    store: StudyStore,
    study_id: int,
    code: str,
    ratings: Mapping[str, float | None],
    *,
    comparisons: Sequence[tlx.Comparison] | None = None,
    started_at: float | None = None,
) -> tlx.TlxScore:
    """Store one condition's TLX (and its comparisons in ``per_condition`` mode) atomically."""
    with store.transaction() as con:
        prog, cfg, p = store.expect_step(con, study_id, code, ["tlx"], "submit TLX ratings")
        step = prog.current
        assert step is not None
        per_condition = cfg.weights_mode == "per_condition"
        problems: list[str] = []
        try:
            clean = tlx.validate_ratings(ratings)
        except tlx.TlxValidationError as exc:
            problems.append(str(exc))
        if per_condition and comparisons is None:
            problems.append(
                "this study collects the 15 pairwise comparisons with each "
                "condition's ratings, but none were submitted"
            )
        elif not per_condition and comparisons:
            problems.append(
                "this study collects the pairwise comparisons once per "
                "participant; comparisons are not expected with the ratings"
            )
        elif per_condition and comparisons is not None:
            try:
                tlx.validate_comparisons(comparisons, tlx.presented_pairs(prog.presentation_seed))
            except tlx.TlxValidationError as exc:
                problems.append(str(exc))
        if problems:
            raise tlx.TlxValidationError("; ".join(problems))
        b = store.block_row(con, p["id"], step.block)
        if per_condition:
            assert comparisons is not None
            wid = _insert_weights(
                con, p["id"], b["id"], prog.presentation_seed, comparisons, started_at
            )
        else:
            wid = con.execute(
                "SELECT id FROM study_weightsets WHERE participant_id=? ORDER BY id LIMIT 1",
                (p["id"],),
            ).fetchone()[0]
        winners = [
            r[0]
            for r in con.execute(
                "SELECT winner FROM study_comparisons WHERE weightset_id=?", (wid,)
            )
        ]
        (n_trials,) = con.execute(
            "SELECT COUNT(*) FROM study_demos WHERE block_id=?", (b["id"],)
        ).fetchone()
        now = time.time()
        tid = con.execute(
            "INSERT INTO study_tlx (participant_id, block_id, condition_index, after_trial, "
            "weightset_id, performance_scale, started_at, submitted_at) "
            "VALUES (?,?,?,?,?,?,?,?)",
            (
                p["id"],
                b["id"],
                step.condition,
                n_trials,
                wid,
                cfg.performance_scale,
                started_at,
                now,
            ),
        ).lastrowid
        con.executemany(
            "INSERT INTO study_ratings (tlx_id, subscale, rating) VALUES (?,?,?)",
            [(tid, s, v) for s, v in clean.items()],
        )
        con.execute("UPDATE study_blocks SET finished_at=? WHERE id=?", (now, b["id"]))
        if store.progress_in(con, study_id, code).current is None:
            con.execute(
                "UPDATE study_sessions SET finished_at=? WHERE id=?", (now, b["session_id"])
            )
    return tlx.score(clean, tlx.tally(winners), performance_scale=cfg.performance_scale)


def _subscale_spec(performance_scale: tlx.PerformanceScale) -> list[dict[str, Any]]:
    out = []
    for s in tlx.SUBSCALES:
        left, right = tlx.endpoints(s, performance_scale)
        out.append(
            {
                "key": s,
                "title": tlx.TITLES[s],
                "definition": tlx.DEFINITIONS[s],
                "left": left,
                "right": right,
            }
        )
    return out


def participant_view(store: StudyStore, study_id: int, code: str) -> dict[str, Any]:
    """What the participant page shows now: an instruction and, when due, the TLX form.

    Keys: ``step`` (waiting | practice | trial | weights | tlx | finished), ``instruction``,
    ``subscales`` (with ``ratings`` forms), ``pairs`` (list of [left, right], when comparisons are
    due), ``marks`` (the 21 allowed rating values), ``progress`` ([done, total]).
    """
    cfg = store.study(study_id)["config"]
    prog = store.progress(study_id, code)
    step = prog.current
    view: dict[str, Any] = {
        "progress": [prog.steps_done, prog.steps_total],
        "subscales": [],
        "pairs": [],
    }
    if step is None:
        view |= {"step": "finished", "instruction": "All done. Thank you for taking part!"}
        return view
    cond = cfg.conditions[step.condition]
    if not prog.block_started:
        view |= {
            "step": "waiting",
            "instruction": "Please wait: the experimenter will start the next part shortly.",
        }
        return view
    if step.kind == "practice":
        text = (
            f"Practice run with {cond.title}. Take your time to get used to the method: "
            "this demonstration is not recorded."
        )
    elif step.kind == "trial":
        text = (
            f"Demonstration {step.trial} of {cfg.trials_per_condition} with {cond.title}: "
            "lift the bracket and insert it onto the four pegs."
        )
    elif step.kind == "weights":
        text = (
            "For each pair, choose the factor that contributed more to the workload of the "
            "task you just did."
        )
    else:
        text = (
            f"Rate the task you just did with {cond.title}: mark each scale at the point that "
            "matches your experience."
        )
    view |= {"step": step.kind, "instruction": text, "condition": cond.label}
    if step.kind == "tlx":
        view["subscales"] = _subscale_spec(cfg.performance_scale)
        view["marks"] = list(range(tlx.RATING_MIN, tlx.RATING_MAX + 1, tlx.RATING_STEP))
    if step.kind == "weights" or (step.kind == "tlx" and cfg.weights_mode == "per_condition"):
        view["pairs"] = [list(p) for p in tlx.presented_pairs(prog.presentation_seed)]
        view["pair_titles"] = {s: tlx.TITLES[s] for s in tlx.SUBSCALES}
    return view
