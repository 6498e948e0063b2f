"""SQLite persistence of user studies (tables prefixed ``study_``, sharing the catalogue file).

Each public write runs in one ``BEGIN IMMEDIATE`` transaction: either everything of a submission is
stored or nothing. Participants are pseudonymous codes; no names or e-mail addresses are stored.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from server.study.demo_stats import DemoStats
from server.study.design import Step, StudyConfig, condition_order, describe_step
from server.study.errors import (
    SCHEMA,
    StudyConflictError,
    StudyInputError,
    StudyNotFoundError,
    check_code,
    check_text,
)
from server.study.progress import Progress, read_progress

__all__ = ["Progress", "StudyStore"]  # Progress lives in server/study/progress.py


def _stats_values(stats: DemoStats | None) -> tuple[object, ...]:
    """Column values (ldlj, spread_m, duration_s, insertion_index, n_samples) of a demo."""
    if stats is None:
        return (None,) * 5
    return (
        stats.ldlj,
        stats.pre_insertion_spread_m,
        stats.duration_s,
        stats.insertion_index,
        stats.n_samples,
    )


class StudyStore:
    """User-study tables in the SQLite file ``db_path`` (created on first use)."""

    def __init__(self, db_path: Path | str) -> None:
        self.db_path = Path(db_path)
        self.db_path.parent.mkdir(parents=True, exist_ok=True)
        with self.connect() as con:
            con.executescript(SCHEMA)

    @contextlib.contextmanager
    def connect(self) -> Iterator[sqlite3.Connection]:
        con = sqlite3.connect(self.db_path, timeout=15.0, isolation_level=None)
        con.row_factory = sqlite3.Row
        con.execute("PRAGMA foreign_keys = ON")
        try:
            yield con
        finally:
            con.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        with self.connect() as con:
            con.execute("BEGIN IMMEDIATE")
            try:
                yield con
            except BaseException:
                con.execute("ROLLBACK")
                raise
            con.execute("COMMIT")

    # ---- studies and participants -------------------------------------------------------------
    def create_study(self, name: str, config: StudyConfig, *, description: str = "") -> int:
        """Create a study; returns its id. Names are unique."""
        name = check_text("study name", name.strip(), max_len=100)
        if not name:
            raise StudyInputError("study name must not be empty")
        description = check_text("description", description)
        with self.transaction() as con:
            if con.execute("SELECT 1 FROM study_studies WHERE name=?", (name,)).fetchone():
                raise StudyConflictError(f"a study named {name!r} already exists")
            cur = con.execute(
                "INSERT INTO study_studies (name, description, config, created_at) "
                "VALUES (?,?,?,?)",
                (name, description, json.dumps(config.to_json()), time.time()),
            )
            assert cur.lastrowid is not None  # set by every INSERT
            return cur.lastrowid

    def list_studies(self) -> list[dict[str, Any]]:
        """All studies: id, name, description, created_at, n_participants."""
        with self.connect() as con:
            rows = con.execute(
                "SELECT s.id, s.name, s.description, s.created_at, (SELECT COUNT(*) FROM "
                "study_participants p WHERE p.study_id=s.id) AS n_participants "
                "FROM study_studies s ORDER BY s.id"
            ).fetchall()
        return [dict(r) for r in rows]

    def resolve(self, study: str | int) -> int:
        """Study id from an id or a name."""
        with self.connect() as con:
            row = None
            if isinstance(study, int) or str(study).isdigit():
                row = con.execute(
                    "SELECT id FROM study_studies WHERE id=?", (int(study),)
                ).fetchone()
            if row is None:
                row = con.execute(
                    "SELECT id FROM study_studies WHERE name=?", (str(study),)
                ).fetchone()
        if row is None:
            raise StudyNotFoundError(f"no study with id or name {study!r}")
        return int(row["id"])

    def study(self, study_id: int) -> dict[str, Any]:
        """Study row with its parsed ``config`` (a ``StudyConfig``)."""
        with self.connect() as con:
            row = con.execute("SELECT * FROM study_studies WHERE id=?", (study_id,)).fetchone()
        if row is None:
            raise StudyNotFoundError(f"no study with id {study_id}")
        return {
            "id": row["id"],
            "name": row["name"],
            "description": row["description"],
            "created_at": row["created_at"],
            "config": StudyConfig.from_json(json.loads(row["config"])),
        }

    def add_participant(self, study_id: int, code: str) -> dict[str, Any]:
        """Enrol a participant; their condition order is the next Latin-square row.

        Only the pseudonymous code is stored (no free-text field that could hold a name).
        """
        cfg = self.study(study_id)["config"]
        check_code(code)
        with self.transaction() as con:
            if con.execute(
                "SELECT 1 FROM study_participants WHERE study_id=? AND code=?", (study_id, code)
            ).fetchone():
                raise StudyConflictError(f"participant {code!r} is already in this study")
            (n,) = con.execute(
                "SELECT COUNT(*) FROM study_participants WHERE study_id=?", (study_id,)
            ).fetchone()
            order = condition_order(len(cfg.conditions), n)
            con.execute(
                "INSERT INTO study_participants (study_id, code, position, condition_order, "
                "created_at) VALUES (?,?,?,?,?)",
                (study_id, code, n, json.dumps(order), time.time()),
            )
        return {"code": code, "position": n, "order": order}

    def participants(self, study_id: int) -> list[dict[str, Any]]:
        """Participants in enrolment order: code, position, order."""
        with self.connect() as con:
            rows = con.execute(
                "SELECT * FROM study_participants WHERE study_id=? ORDER BY position", (study_id,)
            ).fetchall()
        return [
            {
                "code": r["code"],
                "position": r["position"],
                "order": json.loads(r["condition_order"]),
            }
            for r in rows
        ]

    def participant_row(self, con: sqlite3.Connection, study_id: int, code: str) -> sqlite3.Row:
        row = con.execute(
            "SELECT * FROM study_participants WHERE study_id=? AND code=?", (study_id, code)
        ).fetchone()
        if row is None:
            raise StudyNotFoundError(f"no participant {code!r} in study {study_id}")
        found: sqlite3.Row = row
        return found

    # ---- progress -----------------------------------------------------------------------------
    @staticmethod
    def config_in(con: sqlite3.Connection, study_id: int) -> StudyConfig:
        """A study's configuration read on an open connection."""
        row = con.execute("SELECT config FROM study_studies WHERE id=?", (study_id,)).fetchone()
        if row is None:
            raise StudyNotFoundError(f"no study with id {study_id}")
        return StudyConfig.from_json(json.loads(row[0]))

    def progress_in(self, con: sqlite3.Connection, study_id: int, code: str) -> Progress:
        cfg = self.config_in(con, study_id)
        return read_progress(con, cfg, self.participant_row(con, study_id, code), code)

    def progress(self, study_id: int, code: str) -> Progress:
        """Current state of a participant."""
        with self.connect() as con:
            return self.progress_in(con, study_id, code)

    @staticmethod
    def describe(cfg: StudyConfig, step: Step | None) -> str:
        """One-line description of a step (see ``design.describe_step``)."""
        return describe_step(cfg, step)

    def expect_step(
        self, con: sqlite3.Connection, study_id: int, code: str, kinds: Sequence[str], what: str
    ) -> tuple[Progress, StudyConfig, sqlite3.Row]:
        prog = self.progress_in(con, study_id, code)
        cfg = self.config_in(con, study_id)
        step = prog.current
        if step is None or step.kind not in kinds or not prog.block_started:
            state = self.describe(cfg, step)
            if step is not None and not prog.block_started:
                state = f"waiting for the experimenter to start block {step.block + 1}"
            raise StudyConflictError(
                f"cannot {what} for participant {code!r}: next step is {state}"
            )
        p = self.participant_row(con, study_id, code)
        return prog, cfg, p

    def block_row(self, con: sqlite3.Connection, participant_id: int, position: int) -> sqlite3.Row:
        row: sqlite3.Row = con.execute(
            "SELECT * FROM study_blocks WHERE participant_id=? AND position=?",
            (participant_id, position),
        ).fetchone()
        return row

    # ---- experimenter actions -----------------------------------------------------------------
    def start_next_block(self, study_id: int, code: str, *, new_session: bool = False) -> Progress:
        """Start the participant's next block (condition); opens a session when none is open."""
        with self.transaction() as con:
            prog = self.progress_in(con, study_id, code)
            cfg = self.config_in(con, study_id)
            if prog.current is None or prog.block_started:
                raise StudyConflictError(
                    f"cannot start a block for participant {code!r}: next step is "
                    f"{self.describe(cfg, prog.current)}"
                )
            p = self.participant_row(con, study_id, code)
            now = time.time()
            sess = con.execute(
                "SELECT id FROM study_sessions WHERE participant_id=? AND finished_at IS NULL "
                "ORDER BY id DESC",
                (p["id"],),
            ).fetchone()
            if sess is not None and new_session:
                con.execute("UPDATE study_sessions SET finished_at=? WHERE id=?", (now, sess[0]))
                sess = None
            if sess is None:
                sid = con.execute(
                    "INSERT INTO study_sessions (participant_id, started_at) VALUES (?,?)",
                    (p["id"], now),
                ).lastrowid
            else:
                sid = sess[0]
            con.execute(
                "INSERT INTO study_blocks (participant_id, session_id, position, condition_index, "
                "started_at) VALUES (?,?,?,?,?)",
                (p["id"], sid, prog.current.block, prog.current.condition, now),
            )
            return self.progress_in(con, study_id, code)

    def complete_practice(self, study_id: int, code: str) -> Progress:
        """Mark the current block's unrecorded practice demonstration as done."""
        with self.transaction() as con:
            prog, _, p = self.expect_step(
                con, study_id, code, ["practice"], "complete a practice run"
            )
            assert prog.current is not None
            con.execute(
                "UPDATE study_blocks SET practice_done_at=? WHERE participant_id=? AND position=?",
                (time.time(), p["id"], prog.current.block),
            )
            return self.progress_in(con, study_id, code)

    def link_demo(
        self, study_id: int, code: str, demo_id: int, *, stats: DemoStats | None = None
    ) -> dict[str, Any]:
        """Link catalogue demo ``demo_id`` as the current trial; returns the link record."""
        if isinstance(demo_id, bool) or not isinstance(demo_id, int) or demo_id < 0:
            raise StudyInputError(f"demo_id must be a non-negative integer, got {demo_id!r}")
        with self.transaction() as con:
            prog, _, p = self.expect_step(con, study_id, code, ["trial"], "link a demonstration")
            step = prog.current
            assert step is not None
            if con.execute(
                "SELECT 1 FROM study_demos WHERE study_id=? AND demo_id=?", (study_id, demo_id)
            ).fetchone():
                raise StudyConflictError(f"demo {demo_id} is already linked in this study")
            b = self.block_row(con, p["id"], step.block)
            con.execute(
                "INSERT INTO study_demos (study_id, participant_id, session_id, block_id, "
                "condition_index, trial, demo_id, linked_at, ldlj, spread_m, duration_s, "
                "insertion_index, n_samples) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    study_id,
                    p["id"],
                    b["session_id"],
                    b["id"],
                    step.condition,
                    step.trial,
                    demo_id,
                    time.time(),
                    *_stats_values(stats),
                ),
            )
        return {"demo_id": demo_id, "trial": step.trial, "condition": step.condition}

    def unlink_demo(self, study_id: int, code: str, demo_id: int) -> None:
        """Undo the latest link of the participant's open block (e.g. a failed recording)."""
        with self.transaction() as con:
            p = self.participant_row(con, study_id, code)
            row = con.execute(
                "SELECT d.trial, d.block_id, (SELECT MAX(trial) FROM study_demos WHERE "
                "block_id=d.block_id) AS last, (SELECT COUNT(*) FROM study_tlx t WHERE "
                "t.block_id=d.block_id) AS rated FROM study_demos d "
                "WHERE d.study_id=? AND d.participant_id=? AND d.demo_id=?",
                (study_id, p["id"], demo_id),
            ).fetchone()
            if row is None:
                raise StudyNotFoundError(f"demo {demo_id} is not linked to participant {code!r}")
            if row["rated"] or row["trial"] != row["last"]:
                raise StudyConflictError(
                    f"only the latest demo of an unrated block can be unlinked; demo {demo_id} "
                    f"is trial {row['trial']} of a block with {row['last']} trials"
                    + (" and a submitted TLX" if row["rated"] else "")
                )
            con.execute(
                "DELETE FROM study_demos WHERE study_id=? AND demo_id=?", (study_id, demo_id)
            )
