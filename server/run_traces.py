"""What a policy run leaves to replay: its joint states and phase trace, one file per run.

While a run is active an ``after_chunk`` hook keeps the world's ``qpos`` every ``1 / rate_hz``
of sim time (at most ``max_samples``: a run longer than that keeps its first ``max_samples``).
When the run ends (``RunService.on_run_end``) a thread writes ``runs/run_<id>.npz`` under the
data folder atomically (``sim.atomic_write``): ``t`` [s] from the run's start, shape (N,),
``qpos`` (N, nq), the episode's phase trace ``phase_t`` [s] (M,), ``phase_mean`` (M,),
``phase_std`` (M,) (NaN for phase-less models), and ``model_id`` (the catalogue row the file
belongs to, checked on load so a rebuilt catalogue never replays another run's file).
"""

from __future__ import annotations

import io
import logging
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from server.frames import SessionStateError

if TYPE_CHECKING:
    from learning.episode import EpisodeResult
    from server.catalog import Catalog
    from server.session_runs import RunService
    from server.sim_host import SimHost
    from sim.world import World

log = logging.getLogger("server.run_traces")
RUNS_FOLDER = "runs"
"""Folder of the run files under the data folder."""


class RunTraceError(SessionStateError):
    """A run has no replayable trace (never stored, or the file does not match the run)."""


def run_trace_path(data_dir: Path, run_id: int) -> Path:
    """Where the trace of run ``run_id`` is stored."""
    return Path(data_dir) / RUNS_FOLDER / f"run_{int(run_id)}.npz"


class RunTraces:
    """Samples active runs on ``host`` and stores each one's trace as it ends."""

    def __init__(
        self,
        host: SimHost,
        runs: RunService,
        catalog: Catalog,
        *,
        rate_hz: float = 30.0,
        max_samples: int = 30 * 600,
    ) -> None:
        self.host, self.runs, self.catalog = host, runs, catalog
        self.dt = 1.0 / rate_hz
        self.max_samples = max_samples
        self._t0: float | None = None
        self._next_t = 0.0
        self._t: list[float] = []
        self._qpos: list[np.ndarray] = []
        self.writers: list[threading.Thread] = []
        """Threads that wrote (or write) a trace, newest last (tests join them)."""
        host.hooks.after_chunk.append(self._sample)
        runs.on_run_end.append(self._store)

    def _sample(self, w: World, _n: int) -> None:
        if not self.runs.active:
            self._t0 = None
            return
        if self._t0 is None:  # a new run: its first sample
            self._t0, self._next_t = w.time, w.time
            self._t, self._qpos = [], []
        if w.time + 1e-9 >= self._next_t and len(self._t) < self.max_samples:
            self._t.append(w.time - self._t0)
            self._qpos.append(w.data.qpos.copy())
            self._next_t += self.dt

    def _store(self, run_id: int, result: EpisodeResult) -> None:
        t, qpos = np.asarray(self._t), np.asarray(self._qpos)
        self._t0, self._t, self._qpos = None, [], []
        if len(t) < 2:
            return
        arrays = {
            "t": t, "qpos": qpos, "phase_t": np.asarray(result.t, dtype=float),
            "phase_mean": np.asarray(result.phase_mean, dtype=float),
            "phase_std": np.sqrt(np.maximum(np.asarray(result.phase_var, dtype=float), 0.0)),
        }  # fmt: skip
        writer = threading.Thread(  # called on the sim thread: no file or catalogue work here
            target=self._write, args=(run_id, arrays), name="bimanual-run-trace", daemon=True
        )
        writer.start()
        self.writers.append(writer)
        del self.writers[:-4]

    def _write(self, run_id: int, arrays: dict[str, np.ndarray]) -> None:
        from sim.atomic_write import write_file_atomic

        path = run_trace_path(self.catalog.data_dir, run_id)
        try:
            arrays["model_id"] = np.asarray(self.catalog.get_run(run_id).model_id)
            path.parent.mkdir(parents=True, exist_ok=True)
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
            write_file_atomic(path, buf.getvalue())
        except Exception:
            log.exception("storing the trace of run %s failed", run_id)

    def load(self, run_id: int) -> dict[str, np.ndarray]:
        """The stored arrays of run ``run_id``; RunTraceError if there are none for it."""
        record = self.catalog.get_run(run_id)  # 404 for an unknown run
        path = run_trace_path(self.catalog.data_dir, run_id)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise RunTraceError(
                f"run {run_id}: no stored trace (runs are kept from this version on)"
            ) from None
        except (OSError, ValueError) as exc:
            raise RunTraceError(f"run {run_id}: its trace file is unreadable ({exc})") from None
        if int(arrays.get("model_id", -1)) != record.model_id:
            raise RunTraceError(f"run {run_id}: the stored trace belongs to another run")
        return arrays

    def states(self, run_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) [s], qpos (N, nq)) of a stored run, for replay."""
        a = self.load(run_id)
        return a["t"], a["qpos"]

    def phase(self, run_id: int) -> dict[str, object]:
        """The run's phase trace as ``learning.phase_trace.PhaseTrace.to_json`` lays it out."""
        a = self.load(run_id)

        def clean(x: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(v) else round(float(v), 4) for v in x]

        return {"t": clean(a["phase_t"]), "phase_mean": clean(a["phase_mean"]),
                "phase_std": clean(a["phase_std"])}  # fmt: skip
