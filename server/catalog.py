"""SQLite catalogue of demos, models and runs under the data folder (stdlib ``sqlite3``, WAL).

The API speaks catalogue ids only; file names are chosen here (``demos/demo_000007.hdf5``) and
stored relative to the data folder, so no client-sent string ever becomes a path.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sqlite3
import stat
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from server.catalog_records import DemoRecord, ModelRecord, Reconciliation, RunRecord
from server.data_layout import CATALOG_FILE
from server.errors import ConflictError, NotFoundError, ServerError
from server.storage import StorageFullError, is_disk_full

__all__ = [  # the records (server/catalog_records.py) are re-exported with their catalogue
    "TEMP_DEMO_GLOB",
    "TEMP_MODEL_GLOB",
    "Catalog",
    "CatalogError",
    "DemoRecord",
    "ModelRecord",
    "Reconciliation",
    "RunRecord",
    "UnsafePathError",
]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS demos (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    file TEXT NOT NULL UNIQUE,
    created REAL NOT NULL,
    operator TEXT,
    scene TEXT NOT NULL,
    tolerance_mm REAL,
    mode TEXT NOT NULL,
    n_samples INTEGER NOT NULL,
    duration_s REAL NOT NULL,
    success INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS models (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    file TEXT NOT NULL UNIQUE,
    created REAL NOT NULL,
    kind TEXT NOT NULL,
    observe TEXT NOT NULL,
    demo_ids TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_id INTEGER NOT NULL,
    started REAL NOT NULL,
    stopped REAL,
    outcome TEXT,
    success INTEGER,
    duration_s REAL,
    final_phase REAL
);
"""
TEMP_DEMO_GLOB = ".demo_*.tmp"
"""What ``sim.dataset.save_demos`` writes before renaming: ``.demo_000007.hdf5.<hex>.tmp``."""
TEMP_MODEL_GLOB = ".model_*.tmp.npz"
"""What ``server.storage.save_via_temp`` writes before renaming: ``.model_000003.<hex>.tmp.npz``."""
_RUN_OUTCOME_COLUMNS = (("success", "INTEGER"), ("duration_s", "REAL"), ("final_phase", "REAL"))
"""Run columns added after the first release; older catalogues get them on open."""


class UnsafePathError(ConflictError):
    """A data-folder path is a symbolic link (never followed); names the path."""


class CatalogError(ServerError, RuntimeError):
    """The catalogue file cannot be used (e.g. it is not a SQLite database); names the file."""


class Catalog:
    """Thread-safe catalogue: one connection, one lock, short transactions."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        (self.data_dir / "demos").mkdir(parents=True, exist_ok=True)
        (self.data_dir / "models").mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self.generation = 0
        """Committed write transactions so far (``server.listings`` re-reads after each)."""
        self.file = self.data_dir / CATALOG_FILE
        self._db = sqlite3.connect(self.file, check_same_thread=False, isolation_level=None)
        try:
            self._db.row_factory = sqlite3.Row
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(_SCHEMA)
            self._migrate()
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise CatalogError(
                f"catalogue {self.file} is not a usable SQLite database ({exc}); nothing was"
                f" changed. To rebuild the demo list from the files in {self.data_dir / 'demos'},"
                " move it aside (e.g. to catalog.sqlite3.bad; its study and model rows stay in"
                " it) and start again"
            ) from exc

    def _migrate(self) -> None:
        """Add run-outcome columns missing from catalogues written by older versions."""
        have = {r["name"] for r in self._db.execute("PRAGMA table_info(runs)").fetchall()}
        for name, kind in _RUN_OUTCOME_COLUMNS:
            if name not in have:
                self._db.execute(f"ALTER TABLE runs ADD COLUMN {name} {kind}")

    def close(self) -> None:
        """Close the connection (idempotent)."""
        with self._lock:
            self._db.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One write transaction; a full disk becomes ``StorageFullError`` naming the file."""
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                except BaseException:
                    if self._db.in_transaction:
                        self._db.execute("ROLLBACK")
                    raise
                self._db.execute("COMMIT")
                self.generation += 1
            except sqlite3.OperationalError as exc:
                if self._db.in_transaction:
                    with contextlib.suppress(sqlite3.Error):
                        self._db.execute("ROLLBACK")
                if is_disk_full(exc):
                    raise StorageFullError(
                        f"disk full: the catalogue {self.file} could not be updated ({exc});"
                        f" nothing was changed. Free space in {self.data_dir} and try again"
                    ) from exc
                raise

    def path_of(self, relative: str) -> Path:
        """Absolute path of a catalogue file (built from catalogue data, never from user input).

        Symbolic links are never followed: if any component below the data folder (``demos``,
        the file itself) is a link, `UnsafePathError` names it. A missing file is fine here.
        """
        path = self.data_dir / relative
        part = self.data_dir
        for name in Path(relative).parts:
            part = part / name
            try:
                st = os.lstat(part)
            except FileNotFoundError:
                break
            if stat.S_ISLNK(st.st_mode):
                raise UnsafePathError(
                    f"{part} is a symbolic link; files in the data folder are never followed"
                    " through links (replace the link with the file itself, or remove it)"
                )
        return path

    # ----------------------------------------------------------------- demos
    def add_demo(
        self,
        *,
        operator: str | None,
        scene: str,
        tolerance_mm: float | None,
        mode: str,
        n_samples: int,
        duration_s: float,
        success: bool,
        file: str | None = None,
        demo_id: int | None = None,
        created: float | None = None,
    ) -> DemoRecord:
        """Insert a demo row; the file name defaults to ``demos/demo_<id>.hdf5``.

        ``demo_id`` and ``created`` are given when a row is rebuilt for a file already on disk
        (``server.recovery``); otherwise the next id and the current time are used.
        """
        with self._tx() as db:
            placeholder = file or f"demos/.pending-{time.monotonic_ns()}"
            cur = db.execute(
                "INSERT INTO demos (id, file, created, operator, scene, tolerance_mm, mode,"
                " n_samples, duration_s, success) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    demo_id,
                    placeholder,
                    time.time() if created is None else float(created),
                    operator,
                    scene,
                    tolerance_mm,
                    mode,
                    int(n_samples),
                    float(duration_s),
                    int(success),
                ),
            )
            demo_id = int(cur.lastrowid or 0)
            if file is None:
                db.execute(
                    "UPDATE demos SET file = ? WHERE id = ?",
                    (f"demos/demo_{demo_id:06d}.hdf5", demo_id),
                )
        return self.get_demo(demo_id)

    def get_demo(self, demo_id: int) -> DemoRecord:
        """Return one demo row or raise ``NotFoundError``."""
        with self._lock:
            row = self._db.execute("SELECT * FROM demos WHERE id = ?", (demo_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no demo with id {demo_id}")
        return DemoRecord.from_row(row)

    def list_demos(self) -> list[DemoRecord]:
        """All demos, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM demos ORDER BY id").fetchall()
        return [DemoRecord.from_row(r) for r in rows]

    def set_demo_success(self, demo_id: int, success: bool) -> DemoRecord:
        """Mark a demo successful or not."""
        with self._tx() as db:
            cur = db.execute("UPDATE demos SET success = ? WHERE id = ?", (int(success), demo_id))
        if cur.rowcount == 0:
            raise NotFoundError(f"no demo with id {demo_id}")
        return self.get_demo(demo_id)

    def forget_demo(self, demo_id: int) -> None:
        """Remove a demo row only, leaving whatever file has its name alone."""
        with self._tx() as db:
            db.execute("DELETE FROM demos WHERE id = ?", (demo_id,))

    def delete_demo(self, demo_id: int) -> DemoRecord:
        """Remove the row and its file; returns the removed record."""
        record = self.get_demo(demo_id)
        path = self.path_of(record.file)  # refuses a link before anything is deleted
        with self._tx() as db:
            db.execute("DELETE FROM demos WHERE id = ?", (demo_id,))
        path.unlink(missing_ok=True)
        return record

    # ---------------------------------------------------------------- models
    def add_model(
        self, *, kind: str, observe: tuple[str, ...], demo_ids: tuple[int, ...], suffix: str
    ) -> ModelRecord:
        """Insert a model row; its file is ``models/model_<id><suffix>``."""
        with self._tx() as db:
            cur = db.execute(
                "INSERT INTO models (file, created, kind, observe, demo_ids)"
                " VALUES (?, ?, ?, ?, ?)",
                (
                    f"models/.pending-{time.monotonic_ns()}",
                    time.time(),
                    kind,
                    json.dumps(list(observe)),
                    json.dumps([int(i) for i in demo_ids]),
                ),
            )
            model_id = int(cur.lastrowid or 0)
            db.execute(
                "UPDATE models SET file = ? WHERE id = ?",
                (f"models/model_{model_id:06d}{suffix}", model_id),
            )
        return self.get_model(model_id)

    def get_model(self, model_id: int) -> ModelRecord:
        """Return one model row or raise ``NotFoundError``."""
        with self._lock:
            row = self._db.execute("SELECT * FROM models WHERE id = ?", (model_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no model with id {model_id}")
        return ModelRecord.from_row(row)

    def list_models(self) -> list[ModelRecord]:
        """All models, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM models ORDER BY id").fetchall()
        return [ModelRecord.from_row(r) for r in rows]

    def forget_model(self, model_id: int) -> None:
        """Remove a model row only (its file was never written)."""
        with self._tx() as db:
            db.execute("DELETE FROM models WHERE id = ?", (model_id,))

    def delete_model(self, model_id: int) -> ModelRecord:
        """Remove the row and its file (or directory)."""
        record = self.get_model(model_id)
        path = self.path_of(record.file)  # refuses a link before anything is deleted
        with self._tx() as db:
            db.execute("DELETE FROM models WHERE id = ?", (model_id,))
        _remove(path)
        return record

    # ------------------------------------------------------------------ runs
    def add_run(self, model_id: int) -> RunRecord:
        """Open a run row for a model."""
        with self._tx() as db:
            cur = db.execute(
                "INSERT INTO runs (model_id, started) VALUES (?, ?)", (model_id, time.time())
            )
        return self.get_run(int(cur.lastrowid or 0))

    def finish_run(
        self,
        run_id: int,
        outcome: str,
        *,
        success: bool = False,
        duration_s: float | None = None,
        final_phase: float | None = None,
    ) -> RunRecord:
        """Close a run with its outcome (``success``, ``timeout``, ``stopped``, ``reset: ...``)
        and its figures (``duration_s`` of policy time [s], last phase estimate)."""
        with self._tx() as db:
            db.execute(
                "UPDATE runs SET stopped = ?, outcome = ?, success = ?, duration_s = ?,"
                " final_phase = ? WHERE id = ? AND stopped IS NULL",
                (time.time(), outcome, int(success), duration_s, final_phase, run_id),
            )
        return self.get_run(run_id)

    def get_run(self, run_id: int) -> RunRecord:
        """Return one run row or raise ``NotFoundError``."""
        with self._lock:
            row = self._db.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no run with id {run_id}")
        return RunRecord.from_row(row)

    def list_runs(self) -> list[RunRecord]:
        """All runs, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM runs ORDER BY id").fetchall()
        return [RunRecord.from_row(r) for r in rows]

    # -------------------------------------------------------------- start-up
    def reconcile(self) -> Reconciliation:
        """Drop rows whose files are gone; list files no row points to (they are left on disk).

        Temp files of demo saves that never finished (``demos/.demo_*.tmp``, left by a kill
        during ``sim.dataset.save_demos``) are deleted: nothing will ever complete them.
        """
        removed = self._remove_temp_demo_files()
        demos = self.list_demos()
        models = self.list_models()

        def gone(relative: str) -> bool:  # a link (even dangling) is not "gone": it is refused
            return not os.path.lexists(self.data_dir / relative)

        dropped_demos = tuple(d.id for d in demos if gone(d.file))
        dropped_models = tuple(m.id for m in models if gone(m.file))
        with self._tx() as db:
            db.executemany("DELETE FROM demos WHERE id = ?", [(i,) for i in dropped_demos])
            db.executemany("DELETE FROM models WHERE id = ?", [(i,) for i in dropped_models])
        known = {d.file for d in demos} | {m.file for m in models}
        orphans: dict[str, list[str]] = {"demos": [], "models": []}
        for sub, found in orphans.items():
            for p in sorted((self.data_dir / sub).iterdir()):
                rel = f"{sub}/{p.name}"
                if rel not in known and not p.name.startswith("."):
                    found.append(rel)
        return Reconciliation(
            dropped_demos=dropped_demos,
            dropped_models=dropped_models,
            orphan_demo_files=tuple(orphans["demos"]),
            orphan_model_files=tuple(orphans["models"]),
            removed_temp_files=removed,
        )

    def _remove_temp_demo_files(self) -> tuple[str, ...]:
        removed: list[str] = []
        for sub, pattern in (("demos", TEMP_DEMO_GLOB), ("models", TEMP_MODEL_GLOB)):
            for p in sorted((self.data_dir / sub).glob(pattern)):
                if p.is_file() and not p.is_symlink():
                    p.unlink(missing_ok=True)
                    removed.append(f"{sub}/{p.name}")
        return tuple(removed)


def _remove(path: Path) -> None:
    """Remove a file or a directory tree; links inside are removed, never followed."""
    if stat.S_ISDIR(os.lstat(path).st_mode) if os.path.lexists(path) else False:
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)
