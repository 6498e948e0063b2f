"""Where a participant stands in their study plan, read from the study tables.

A step is done when its record exists (practice completed, enough demos linked, weights or TLX
submitted); the first step not done is ``Progress.current``.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass

import numpy as np

from server.study.design import Step, StudyConfig, plan


@dataclass(frozen=True, kw_only=True)
class Progress:
    """Where a participant stands in their plan."""

    code: str
    """Participant code."""
    order: list[int]
    """Condition indices in the participant's counterbalanced order."""
    steps_done: int
    """Completed steps."""
    steps_total: int
    """All steps of the plan."""
    current: Step | None
    """Next step, None when finished."""
    block_started: bool
    """Whether the block of ``current`` has been started by the experimenter."""
    presentation_seed: int
    """Seed of the pairwise-comparison order for the current form."""


def read_progress(con: sqlite3.Connection, cfg: StudyConfig, p: sqlite3.Row, code: str) -> Progress:
    """The progress of participant ``code`` (row ``p``) of a study with config ``cfg``."""
    order = json.loads(p["condition_order"])
    blocks = {
        r["position"]: r
        for r in con.execute("SELECT * FROM study_blocks WHERE participant_id=?", (p["id"],))
    }
    trials = {
        r["block_id"]: r["n"]
        for r in con.execute(
            "SELECT block_id, COUNT(*) AS n FROM study_demos WHERE participant_id=? "
            "GROUP BY block_id",
            (p["id"],),
        )
    }
    tlx_blocks = {
        r[0]
        for r in con.execute("SELECT block_id FROM study_tlx WHERE participant_id=?", (p["id"],))
    }
    has_weights = bool(
        con.execute("SELECT 1 FROM study_weightsets WHERE participant_id=?", (p["id"],)).fetchone()
    )
    steps = plan(cfg, order)
    done = 0
    for step in steps:
        b = blocks.get(step.block)
        if b is None:
            break
        finished = {
            "practice": b["practice_done_at"] is not None,
            "trial": trials.get(b["id"], 0) >= step.trial,
            "weights": has_weights,
            "tlx": b["id"] in tlx_blocks,
        }[step.kind]
        if not finished:
            break
        done += 1
    current = steps[done] if done < len(steps) else None
    seed_block = current.block if current else 0
    seed = int(np.random.SeedSequence([cfg.seed, p["position"], seed_block]).generate_state(1)[0])
    return Progress(
        code=code,
        order=order,
        steps_done=done,
        steps_total=len(steps),
        current=current,
        block_started=current is not None and current.block in blocks,
        presentation_seed=seed,
    )
