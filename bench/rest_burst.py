"""Bursts of concurrent REST reads against a running server: latency percentiles.

Each burst sends ``n`` GETs at once over ``n`` connections (a mix of the page's polling reads:
health, scene, disturbance, demos, runs, models) and records each request's latency; used by
``bench.load`` while telemetry viewers are connected.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from dataclasses import dataclass, field

import httpx
import numpy as np

READ_PATHS = (
    "/api/health",
    "/api/scene",
    "/api/disturbance",
    "/api/demos",
    "/api/runs",
    "/api/models",
)
"""The reads of a burst, in turn."""


@dataclass
class BurstStats:
    """Latencies of all requests of all bursts [s] and the failures."""

    latencies_s: list[float] = field(default_factory=list)
    failures: int = 0

    def percentile_ms(self, q: float) -> float:
        """``q``-th percentile latency [ms] (nan before any request)."""
        if not self.latencies_s:
            return float("nan")
        return float(np.percentile(np.asarray(self.latencies_s) * 1e3, q))


async def _one(http: httpx.AsyncClient, path: str, stats: BurstStats) -> None:
    t0 = time.perf_counter()
    try:
        r = await http.get(path)
        ok = r.status_code == 200
    except httpx.HTTPError:
        ok = False
    stats.latencies_s.append(time.perf_counter() - t0)
    stats.failures += not ok


async def burst(http: httpx.AsyncClient, n: int, stats: BurstStats) -> None:
    """``n`` concurrent reads, returning when all have answered."""
    paths = itertools.islice(itertools.cycle(READ_PATHS), n)
    await asyncio.gather(*(_one(http, p, stats) for p in paths))


def client(url: str, n: int) -> httpx.AsyncClient:
    """An HTTP client with room for ``n`` connections at once."""
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    return httpx.AsyncClient(base_url=url, timeout=30, limits=limits)
