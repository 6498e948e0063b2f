"""Rebuild catalogue rows from demo files found on disk; never delete or rewrite a demo file.

When the catalogue is lost (deleted, zero-length, copied without its ``-wal``) every demo file
under ``DATA/demos/`` is an orphan at start-up. Each one is catalogued **in place**: the row is
rebuilt from the file's own arrays and attrs and points at the file as it is. A file named
``demo_<id>.hdf5`` gets its old id back when that id is free, so links (models, studies) still
match. Nothing is renamed, re-saved or unlinked:

- a readable single-demo file is catalogued in place;
- a readable file holding several demos (e.g. copied from ``bimanual demos generate``) is split
  into new catalogued files, and the original is moved to ``DATA/quarantine/`` (kept);
- a file that cannot be read (corrupt, unsafe, oversized, a symlink) is moved to
  ``DATA/quarantine/`` with a warning naming it and the problem; start-up goes on.
"""

from __future__ import annotations

import logging
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from server.catalog import UnsafePathError
from server.recording import demo_fields, store_demo

if TYPE_CHECKING:
    from server.catalog import Catalog, Reconciliation
    from sim.dataset import DemoFile

log = logging.getLogger(__name__)
QUARANTINE = "quarantine"
"""Sub-folder of the data folder that receives files start-up could not catalogue."""
_DEMO_FILE = re.compile(r"demo_(\d{1,18})\.hdf5")


@dataclass
class OrphanImport:
    """What ``import_orphans`` did, by relative path."""

    in_place: dict[str, int] = field(default_factory=dict)  # file -> demo id
    split: dict[str, tuple[int, ...]] = field(default_factory=dict)  # original -> new demo ids
    quarantined: dict[str, str] = field(default_factory=dict)  # file -> problem


def quarantine(data_dir: Path, relative: str, problem: str) -> Path | None:
    """Move ``DATA/relative`` (a link itself, never its target) into ``DATA/quarantine/``.

    Never fatal: if the move fails the file stays where it is and a warning says why.
    """
    src = data_dir / relative
    folder = data_dir / QUARANTINE
    try:
        folder.mkdir(exist_ok=True)
        if folder.is_symlink():
            raise UnsafePathError(f"{folder} is a symbolic link")
        name = Path(relative).name
        dst = folder / name
        n = 0
        while os.path.lexists(dst):  # never overwrite an earlier quarantined file
            n += 1
            dst = folder / f"{name}.{n}"
        os.rename(src, dst)
    except (OSError, UnsafePathError) as exc:
        log.warning("%s: %s; could not move it to %s (%s)", relative, problem, folder, exc)
        return None
    log.warning("moved %s to %s: %s", relative, dst, problem)
    return dst


def import_orphans(catalog: Catalog, rec: Reconciliation) -> OrphanImport:
    """Catalogue the demo files no row points to (see the module docstring).

    Files named ``demo_<id>.hdf5`` go first, so they get their ids back before any new id is
    handed out; files holding several demos are split last.
    """
    done = OrphanImport()
    taken = {d.id for d in catalog.list_demos()}
    several: list[str] = []
    for rel in sorted(rec.orphan_demo_files, key=lambda r: (not _DEMO_FILE.fullmatch(r[6:]), r)):
        loaded = _load_or_quarantine(catalog, rel, done)
        if loaded is None:
            continue
        demos, mtime = loaded
        if len(demos) > 1:
            several.append(rel)
            continue
        match = _DEMO_FILE.fullmatch(Path(rel).name)
        wanted = int(match.group(1)) if match else None
        demo_id = wanted if wanted and wanted not in taken and wanted < 2**62 else None
        record = catalog.add_demo(
            **demo_fields(demos[0]),  # type: ignore[arg-type]
            file=rel,
            demo_id=demo_id,
            created=mtime,
        )
        taken.add(record.id)
        done.in_place[rel] = record.id
        log.warning("catalogued %s in place as demo %d (no row pointed to it)", rel, record.id)
    for rel in several:
        loaded = _load_or_quarantine(catalog, rel, done)
        if loaded is None:
            continue
        try:
            ids = tuple(store_demo(catalog, demo).id for demo in loaded[0])
        except Exception as exc:  # the original stays where it is
            log.warning("could not split %s into single demos (%s); left in place", rel, exc)
            continue
        quarantine(catalog.data_dir, rel, f"held {len(ids)} demos, catalogued as demos {ids}")
        done.split[rel] = ids
    return done


def _load_or_quarantine(
    catalog: Catalog, rel: str, done: OrphanImport
) -> tuple[DemoFile, float] | None:
    """``(DemoFile, mtime)`` of an orphan, or None after quarantining what cannot be read."""
    from sim.dataset import load_demos

    path = catalog.path_of(rel)
    try:
        st = os.lstat(path)
        if stat.S_ISLNK(st.st_mode) or not stat.S_ISREG(st.st_mode):
            raise ValueError("not a regular file (symbolic links are never followed)")
        return load_demos(path), st.st_mtime
    except Exception as exc:  # any unreadable file is quarantined, never fatal
        problem = f"{type(exc).__name__}: {exc}"
        quarantine(catalog.data_dir, rel, problem)
        done.quarantined[rel] = problem
        return None
