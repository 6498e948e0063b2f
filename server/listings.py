"""The catalogue's lists (``GET /api/demos``, ``/api/models``, ``/api/runs``) as ready JSON bytes.

The page polls these lists; a burst of such reads must not queue on the thread pool, the
catalogue's lock, SQLite (whose calls hand the GIL to the sim thread and back) or per-request
JSON work (``python -m bench.load``). So each list is read and encoded once per catalogue change
and served from the cached bytes on the event loop:

- **when it changed**: ``Catalog.generation`` counts the catalogue's committed writes; only the
  server process writes its data folder's catalogue, through that ``Catalog``.
- **what is sent**: exactly what FastAPI would send for the route's ``response_model``, since the
  records are validated and dumped by that model (``schemas.Demo`` ...), once per change.
- **no wait on the loop**: a list that must be re-read is read on a worker thread (the
  catalogue's lock may be held by a save); the bytes it caches are at least as new as the
  generation they are filed under, so a later read never gets a list older than its request.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from pydantic import TypeAdapter
from starlette.concurrency import run_in_threadpool

from server import schemas as s
from server.catalog import Catalog

Listing = Literal["demos", "models", "runs"]
"""The catalogue tables served as lists."""


class _Record(Protocol):
    def to_json(self) -> dict[str, object]: ...


@dataclass(frozen=True)
class _Table:
    rows: Callable[[Catalog], Sequence[_Record]]
    """All records, oldest first."""
    adapter: TypeAdapter[object]
    """The route's response model of the whole list."""


_TABLES: dict[Listing, _Table] = {
    "demos": _Table(Catalog.list_demos, TypeAdapter(list[s.Demo])),
    "models": _Table(Catalog.list_models, TypeAdapter(list[s.Model])),
    "runs": _Table(Catalog.list_runs, TypeAdapter(list[s.Run])),
}


class CatalogListings:
    """Cached JSON of ``catalog``'s lists, re-read after any write to it."""

    def __init__(self, catalog: Catalog) -> None:
        self.catalog = catalog
        self._bodies: dict[Listing, tuple[int, bytes]] = {}
        self.reads = 0
        """How many times a list was read from the catalogue (not from the cache)."""

    async def body(self, listing: Listing) -> bytes:
        """The JSON body of ``GET /api/<listing>`` as of the latest committed write."""
        generation = self.catalog.generation
        cached = self._bodies.get(listing)
        if cached is not None and cached[0] == generation:
            return cached[1]
        body = await run_in_threadpool(self._encode, listing)
        newest = self._bodies.get(listing)
        if newest is None or newest[0] <= generation:
            self._bodies[listing] = (generation, body)
        return body

    def _encode(self, listing: Listing) -> bytes:
        table = _TABLES[listing]
        self.reads += 1
        value = table.adapter.validate_python([r.to_json() for r in table.rows(self.catalog)])
        return table.adapter.dump_json(value, by_alias=True)
