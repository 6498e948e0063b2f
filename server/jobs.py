"""Background jobs (model training) with progress, run one at a time on a worker thread."""

from __future__ import annotations

import itertools
import logging
import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Literal

from server.errors import NotFoundError

log = logging.getLogger(__name__)

JobStatus = Literal["queued", "running", "done", "failed"]
ProgressFn = Callable[[float], None]
"""Called by a job with its progress in [0, 1]; values outside are clipped, NaN ignored."""


class JobNotFoundError(NotFoundError):
    """No job with the given id."""


@dataclass(frozen=True, kw_only=True)
class Job:
    """Snapshot of a job; ``result`` is what the job function returned (e.g. a model id)."""

    id: int
    status: JobStatus
    progress: float  # 0..1
    result: int | None = None
    error: str | None = None

    def to_json(self) -> dict[str, object]:
        """API view: ``{status, progress, model_id?, error?}`` plus ``job_id``."""
        out: dict[str, object] = {"job_id": self.id, "status": self.status}
        out["progress"] = self.progress
        if self.result is not None:
            out["model_id"] = self.result
        if self.error is not None:
            out["error"] = self.error
        return out


class JobRunner:
    """Runs submitted functions one after another on a single worker thread."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bimanual-job")
        self._jobs: dict[int, Job] = {}
        self._lock = threading.Lock()
        self._ids = itertools.count(1)

    def submit(self, fn: Callable[[ProgressFn], int]) -> Job:
        """Queue ``fn(progress)``; its int result lands in ``Job.result``."""
        with self._lock:
            job = Job(id=next(self._ids), status="queued", progress=0.0)
            self._jobs[job.id] = job
        self._pool.submit(self._run, job.id, fn)
        return job

    def get(self, job_id: int) -> Job:
        """Current snapshot of a job."""
        with self._lock:
            job = self._jobs.get(job_id)
        if job is None:
            raise JobNotFoundError(f"no job with id {job_id}")
        return job

    def shutdown(self) -> None:
        """Finish the running job, cancel queued ones."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _update(self, job_id: int, **changes: object) -> None:
        with self._lock:
            self._jobs[job_id] = replace(self._jobs[job_id], **changes)  # type: ignore[arg-type]

    def _run(self, job_id: int, fn: Callable[[ProgressFn], int]) -> None:
        self._update(job_id, status="running")

        def progress(p: float) -> None:
            p = float(p)
            if math.isfinite(p):
                self._update(job_id, progress=min(1.0, max(0.0, p)))

        try:
            result = fn(progress)
        except Exception as exc:
            log.warning("job %s failed: %s", job_id, exc)
            self._update(job_id, status="failed", error=f"{type(exc).__name__}: {exc}")
            return
        self._update(job_id, status="done", progress=1.0, result=int(result))
