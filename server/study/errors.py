"""Errors, input checks and the SQLite schema of the user-study tables (all prefixed ``study_``)."""

from __future__ import annotations

import re

SCHEMA = """
CREATE TABLE IF NOT EXISTS study_studies (
  id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, description TEXT NOT NULL,
  config TEXT NOT NULL, created_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS study_participants (
  id INTEGER PRIMARY KEY, study_id INTEGER NOT NULL REFERENCES study_studies(id),
  code TEXT NOT NULL, position INTEGER NOT NULL, condition_order TEXT NOT NULL,
  created_at REAL NOT NULL, UNIQUE (study_id, code));
CREATE TABLE IF NOT EXISTS study_sessions (
  id INTEGER PRIMARY KEY, participant_id INTEGER NOT NULL REFERENCES study_participants(id),
  started_at REAL NOT NULL, finished_at REAL);
CREATE TABLE IF NOT EXISTS study_blocks (
  id INTEGER PRIMARY KEY, participant_id INTEGER NOT NULL REFERENCES study_participants(id),
  session_id INTEGER NOT NULL REFERENCES study_sessions(id), position INTEGER NOT NULL,
  condition_index INTEGER NOT NULL, started_at REAL NOT NULL, practice_done_at REAL,
  finished_at REAL, UNIQUE (participant_id, position));
CREATE TABLE IF NOT EXISTS study_demos (
  id INTEGER PRIMARY KEY, study_id INTEGER NOT NULL REFERENCES study_studies(id),
  participant_id INTEGER NOT NULL REFERENCES study_participants(id),
  session_id INTEGER NOT NULL, block_id INTEGER NOT NULL REFERENCES study_blocks(id),
  condition_index INTEGER NOT NULL, trial INTEGER NOT NULL, demo_id INTEGER NOT NULL,
  linked_at REAL NOT NULL, ldlj REAL, spread_m REAL, duration_s REAL, insertion_index INTEGER,
  n_samples INTEGER, UNIQUE (study_id, demo_id), UNIQUE (block_id, trial));
CREATE TABLE IF NOT EXISTS study_weightsets (
  id INTEGER PRIMARY KEY, participant_id INTEGER NOT NULL REFERENCES study_participants(id),
  block_id INTEGER NOT NULL REFERENCES study_blocks(id), presentation_seed INTEGER NOT NULL,
  started_at REAL, submitted_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS study_comparisons (
  weightset_id INTEGER NOT NULL REFERENCES study_weightsets(id), position INTEGER NOT NULL,
  left_subscale TEXT NOT NULL, right_subscale TEXT NOT NULL, winner TEXT NOT NULL,
  answered_at REAL, PRIMARY KEY (weightset_id, position));
CREATE TABLE IF NOT EXISTS study_tlx (
  id INTEGER PRIMARY KEY, participant_id INTEGER NOT NULL REFERENCES study_participants(id),
  block_id INTEGER NOT NULL UNIQUE REFERENCES study_blocks(id),
  condition_index INTEGER NOT NULL, after_trial INTEGER NOT NULL,
  weightset_id INTEGER NOT NULL REFERENCES study_weightsets(id),
  performance_scale TEXT NOT NULL, started_at REAL, submitted_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS study_ratings (
  tlx_id INTEGER NOT NULL REFERENCES study_tlx(id), subscale TEXT NOT NULL,
  rating INTEGER NOT NULL, PRIMARY KEY (tlx_id, subscale));
"""

_EMAIL = re.compile(r"[^\s@]+@[^\s@]+\.[^\s@]+")
_CODE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")


class StudyError(Exception):
    """Base class of study errors; ``status`` is the matching HTTP status."""

    status = 400


class StudyNotFoundError(StudyError):
    """A study or participant does not exist."""

    status = 404


class StudyConflictError(StudyError):
    """The request does not fit the current state (duplicate, wrong step)."""

    status = 409


class StudyInputError(StudyError):
    """A field is malformed (e.g. looks like an e-mail address)."""

    status = 422


def check_text(field: str, value: str, *, max_len: int = 500) -> str:
    """Reject free text that looks like an e-mail address or is too long."""
    if _EMAIL.search(value) or "@" in value:
        raise StudyInputError(
            f"{field} must not contain an e-mail address (studies store pseudonymous data only)"
        )
    if len(value) > max_len:
        raise StudyInputError(f"{field} must be at most {max_len} characters, got {len(value)}")
    return value


def check_code(code: str) -> str:
    """A participant code must be a short pseudonym (letters, digits, '-', '_')."""
    check_text("participant code", code)
    if not _CODE.fullmatch(code):
        raise StudyInputError(
            "participant code must be 1–32 letters, digits, '-' or '_' (a pseudonym such as "
            f"'P01'), got {code!r}"
        )
    return code
