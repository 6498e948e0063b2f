"""Phase traces for the replay scrubber: computed once per (demo, model) in the background.

``PhaseTraces.get(demo_id, model_id)`` answers at once: ``pending`` (a job was started, or is
running), ``done`` with the trace (``learning.phase_trace.demo_phase_trace``), or ``failed`` with
the reason. Finished answers are cached (the newest ``capacity``); a demo or model deleted and
re-added under a new id is a new key, so nothing stale is served.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from learning.phase_trace import PhaseTrace
    from server.catalog import Catalog

log = logging.getLogger("server.phase_traces")
Key = tuple[str, int, int]
"""(source kind "demo", source id, model id)."""


class PhaseTraces:
    """The cache and its one worker thread at a time per key."""

    def __init__(self, catalog: Catalog, *, capacity: int = 32) -> None:
        self.catalog = catalog
        self.capacity = capacity
        self._lock = threading.Lock()
        self._done: OrderedDict[Key, tuple[PhaseTrace | None, str | None]] = OrderedDict()
        self._pending: set[Key] = set()
        self.computed = 0
        """Traces computed so far (a cached answer does not count)."""

    def get(self, demo_id: int, model_id: int) -> dict[str, object]:
        """The JSON answer for ``GET /api/replay/phase`` (see the module doc)."""
        key: Key = ("demo", int(demo_id), int(model_id))
        with self._lock:
            if key in self._done:
                self._done.move_to_end(key)
                trace, error = self._done[key]
                return _answer(key, "done" if trace else "failed", trace, error)
            if key not in self._pending:
                self._pending.add(key)
                threading.Thread(
                    target=self._compute, args=(key,), name="phase-trace", daemon=True
                ).start()
        return _answer(key, "pending", None, None)

    def _compute(self, key: Key) -> None:
        from learning.errors import LearningError
        from learning.registry import load_model
        from server.recording import load_demo

        _, demo_id, model_id = key
        trace: PhaseTrace | None = None
        error: str | None = None
        try:
            from learning.phase_trace import demo_phase_trace

            record = self.catalog.get_model(model_id)
            trained = load_model(self.catalog.path_of(record.file))
            trace = demo_phase_trace(trained, load_demo(self.catalog, demo_id))
        except LearningError as exc:
            error = f"model {model_id} on demo {demo_id}: {exc}"
        except Exception as exc:
            log.exception("phase trace of demo %s by model %s failed", demo_id, model_id)
            error = f"model {model_id} on demo {demo_id}: {type(exc).__name__}: {exc}"
        with self._lock:
            self._pending.discard(key)
            self._done[key] = (trace, error)
            self.computed += 1
            while len(self._done) > self.capacity:
                self._done.popitem(last=False)


def _answer(
    key: Key, status: str, trace: PhaseTrace | None, error: str | None
) -> dict[str, object]:
    kind, source_id, model_id = key
    return {
        "status": status,
        "source": kind,
        "source_id": source_id,
        "model_id": model_id,
        "error": error,
        "trace": None if trace is None else trace.to_json(),
    }
