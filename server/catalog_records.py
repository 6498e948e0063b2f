"""The catalogue's records: one frozen dataclass per table row, and the start-up reconciliation.

``from_row`` reads a ``sqlite3.Row`` of its table; ``to_json`` is the API view (file paths
stay server-side).
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class DemoRecord:
    """One demo row; ``file`` is relative to the data folder."""

    id: int
    file: str
    created: float  # UNIX time [s]
    operator: str | None
    scene: str
    tolerance_mm: float | None
    mode: str
    n_samples: int
    duration_s: float  # [s]
    success: bool

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> DemoRecord:
        """The record of a ``demos`` row."""
        d = dict(row)
        d["success"] = bool(d["success"])
        return cls(**d)

    def to_json(self) -> dict[str, object]:
        """API view: everything except the file path."""
        d = dict(self.__dict__)
        d.pop("file")
        return d


@dataclass(frozen=True, kw_only=True)
class ModelRecord:
    """One trained-model row; ``file`` is relative to the data folder."""

    id: int
    file: str
    created: float
    kind: str
    observe: tuple[str, ...]
    demo_ids: tuple[int, ...]

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> ModelRecord:
        """The record of a ``models`` row (JSON lists decoded)."""
        d = dict(row)
        return cls(
            id=d["id"],
            file=d["file"],
            created=d["created"],
            kind=d["kind"],
            observe=tuple(json.loads(d["observe"])),
            demo_ids=tuple(int(i) for i in json.loads(d["demo_ids"])),
        )

    def to_json(self) -> dict[str, object]:
        """API view: everything except the file path."""
        return {
            "id": self.id,
            "created": self.created,
            "kind": self.kind,
            "observe": list(self.observe),
            "demo_ids": list(self.demo_ids),
        }


@dataclass(frozen=True, kw_only=True)
class RunRecord:
    """One policy run; ``stopped``/``outcome`` and the outcome figures stay None while it runs."""

    id: int
    model_id: int
    started: float
    stopped: float | None
    outcome: str | None
    success: bool | None = None
    duration_s: float | None = None  # policy time in the sim [s]
    final_phase: float | None = None  # last phase estimate (None for phase-less models)

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> RunRecord:
        """The record of a ``runs`` row."""
        d = dict(row)
        if d.get("success") is not None:
            d["success"] = bool(d["success"])
        return cls(**d)

    def to_json(self) -> dict[str, object]:
        """API view."""
        return dict(self.__dict__)


@dataclass(frozen=True, kw_only=True)
class Reconciliation:
    """What start-up found when comparing catalogue rows with files on disk."""

    dropped_demos: tuple[int, ...]  # rows whose file was gone (removed from the catalogue)
    dropped_models: tuple[int, ...]
    orphan_demo_files: tuple[str, ...]  # files under demos/ no row points to (relative paths)
    orphan_model_files: tuple[str, ...]
    removed_temp_files: tuple[str, ...] = ()  # leftovers of interrupted saves, deleted
