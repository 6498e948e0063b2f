"""Per-demo quality figures for the demo list, and a summary of the dataset.

For each catalogued demo: inserted (all grommets seated at the end), duration [s], bracket path
length [m], smoothness as the log dimensionless jerk of the bracket path
(``server.study.demo_stats.log_dimensionless_jerk``; closer to 0 is smoother), and the peak and
mean of the largest wrist force magnitude over the arms [N]. Figures are computed from the file
once and cached by demo id and file modification time.
"""

from __future__ import annotations

import math
import threading
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from server.recording import load_demo
from server.study.demo_stats import DemoStatsError, log_dimensionless_jerk

if TYPE_CHECKING:
    from server.catalog import Catalog
    from sim.dataset import Demo


@dataclass(frozen=True, kw_only=True)
class DemoQuality:
    """Quality figures of one demo (None where a figure is undefined, e.g. a still bracket)."""

    id: int
    """Catalogue id."""
    inserted: bool | None
    """All grommets seated when the recording stopped (None: the file does not say)."""
    duration_s: float
    """Recorded length [s]."""
    path_m: float
    """Length of the bracket's path [m]."""
    ldlj: float | None
    """Log dimensionless jerk of the bracket path (negative; higher is smoother)."""
    peak_force_n: float
    """Largest wrist force magnitude over arms and samples [N]."""
    mean_force_n: float
    """Mean over samples of the largest wrist force magnitude over the arms [N]."""
    error: str | None = None
    """Why the file could not be read (then the figures are zero)."""


def demo_quality(demo_id: int, demo: Demo) -> DemoQuality:
    """The figures of ``demo`` (catalogue id ``demo_id``)."""
    t = np.asarray(demo.obs["time"], dtype=float).ravel()
    p = np.asarray(demo.obs["bracket_pose"], dtype=float)[:, :3]
    ft = np.asarray(demo.obs["ft"], dtype=float)
    force = np.linalg.norm(ft.reshape(ft.shape[0], -1, 6)[:, :, :3], axis=2).max(axis=1)  # (N,)
    try:
        ldlj: float | None = log_dimensionless_jerk(p, t)
    except DemoStatsError:
        ldlj = None
    inserted = demo.attrs.get("inserted")
    return DemoQuality(
        id=demo_id,
        inserted=None if inserted is None else bool(inserted),
        duration_s=float(t[-1] - t[0]),
        path_m=float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()),
        ldlj=ldlj,
        peak_force_n=float(force.max()),
        mean_force_n=float(force.mean()),
    )


def dataset_summary(rows: list[DemoQuality], successes: dict[int, bool]) -> dict[str, object]:
    """Counts and means over ``rows``; ``successes`` maps demo id → its ok mark."""
    good = [r for r in rows if r.error is None]

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    return {
        "n_demos": len(rows),
        "n_ok": sum(bool(successes.get(r.id)) for r in rows),
        "n_inserted": sum(bool(r.inserted) for r in good),
        "total_s": float(sum(r.duration_s for r in good)),
        "mean_duration_s": mean([r.duration_s for r in good]),
        "mean_path_m": mean([r.path_m for r in good]),
        "mean_ldlj": mean([r.ldlj for r in good if r.ldlj is not None]),
        "mean_peak_force_n": mean([r.peak_force_n for r in good]),
        "n_unreadable": len(rows) - len(good),
    }


class QualityCache:
    """Figures per demo, recomputed only when a demo's file changed."""

    def __init__(self) -> None:
        self._cache: dict[int, tuple[float, DemoQuality]] = {}
        self._lock = threading.Lock()

    def rows(self, catalog: Catalog) -> list[DemoQuality]:
        """One row per catalogued demo, in catalogue order."""
        out = []
        records = catalog.list_demos()
        for record in records:
            path = catalog.path_of(record.file)
            try:
                mtime = path.stat().st_mtime
            except OSError as exc:
                out.append(_unreadable(record.id, record.duration_s, f"file missing ({exc})"))
                continue
            with self._lock:
                hit = self._cache.get(record.id)
            if hit is not None and hit[0] == mtime:
                out.append(hit[1])
                continue
            try:
                row = demo_quality(record.id, load_demo(catalog, record.id))
            except Exception as exc:  # a damaged file: say so in its row, keep listing
                row = _unreadable(record.id, record.duration_s, f"{type(exc).__name__}: {exc}")
            with self._lock:
                self._cache[record.id] = (mtime, row)
            out.append(row)
        with self._lock:  # forget deleted demos
            for gone in set(self._cache) - {r.id for r in records}:
                del self._cache[gone]
        return out


def _unreadable(demo_id: int, duration_s: float, why: str) -> DemoQuality:
    return DemoQuality(
        id=demo_id, inserted=None, duration_s=duration_s, path_m=0.0, ldlj=None,
        peak_force_n=0.0, mean_force_n=0.0, error=why,
    )  # fmt: skip


def to_json(row: DemoQuality) -> dict[str, object]:
    """Plain JSON (non-finite → None)."""
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in asdict(row).items()
    }
