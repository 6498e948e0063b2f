"""Bursts of concurrent REST reads against a running server: latency percentiles.

Each burst sends ``n`` GETs at once over ``n`` keep-alive connections (a mix of the page's
polling reads: health, scene, disturbance, demos, runs, models) and records each request's
latency, from writing the request to having read the whole body. The client is plain HTTP/1.1 on
asyncio streams (as ``wrk`` is for C): a general client such as httpx spends more CPU per request
than the server does, and on a 2-core machine that would be measured as server latency.

``bench.load --rest N`` runs this module in a process of its own beside the telemetry viewers;
it also runs alone against any server (``bimanual serve``):

    python -m bench.rest_burst --url http://127.0.0.1:8000 --rest 200 --seconds 20
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import os
import sys
import time
from dataclasses import dataclass, field
from urllib.parse import urlsplit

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
TIMEOUT_S = 30.0
"""Longest wait for one answer [s]; a request past it counts as failed."""


@dataclass
class BurstStats:
    """Latencies of all requests of all bursts [s] and the failures."""

    latencies_s: list[float] = field(default_factory=list)
    failures: int = 0
    bursts: int = 0

    def percentile_ms(self, q: float) -> float:
        """``q``-th percentile latency [ms] (nan before any request)."""
        if not self.latencies_s:
            return float("nan")
        return float(np.percentile(np.asarray(self.latencies_s) * 1e3, q))

    def to_json(self) -> dict[str, object]:
        return {"latencies_s": self.latencies_s, "failures": self.failures, "bursts": self.bursts}

    @classmethod
    def from_json(cls, d: dict[str, object]) -> BurstStats:
        lat = d["latencies_s"]
        assert isinstance(lat, list)
        return cls([float(x) for x in lat], int(str(d["failures"])), int(str(d["bursts"])))


class Connection:
    """One keep-alive HTTP/1.1 connection sending GETs (reconnects once when the server closed
    it, e.g. after its keep-alive timeout)."""

    def __init__(self, host: str, port: int, *, token: str | None = None) -> None:
        self.host, self.port = host, port
        auth = "" if token is None else f"Authorization: Bearer {token}\r\n"
        self._head = f"Host: {host}:{port}\r\n{auth}\r\n"
        self._streams: tuple[asyncio.StreamReader, asyncio.StreamWriter] | None = None

    async def _open(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        if self._streams is None:
            self._streams = await asyncio.open_connection(self.host, self.port)
        return self._streams

    async def get(self, path: str) -> int:
        """GET ``path``; returns the status code after reading the whole body."""
        for attempt in (0, 1):
            reader, writer = await self._open()
            writer.write(f"GET {path} HTTP/1.1\r\n{self._head}".encode())
            try:
                await writer.drain()
                head = await reader.readuntil(b"\r\n\r\n")
            except (ConnectionError, asyncio.IncompleteReadError):
                self.close()
                if attempt:
                    raise
                continue
            lines = head.decode("latin-1").split("\r\n")
            status = int(lines[0].split()[1])
            length = next(
                (
                    int(v)
                    for k, _, v in (x.partition(":") for x in lines[1:])
                    if k.strip().lower() == "content-length"
                ),
                None,
            )
            if length is None:  # the bench's reads always declare their length
                raise ConnectionError(f"GET {path}: no Content-Length in {lines[0]!r}")
            await reader.readexactly(length)
            return status
        raise AssertionError("unreachable")

    def close(self) -> None:
        if self._streams is not None:
            self._streams[1].close()
            self._streams = None


async def _one(conn: Connection, path: str, stats: BurstStats) -> None:
    t0 = time.perf_counter()
    try:
        ok = await asyncio.wait_for(conn.get(path), TIMEOUT_S) == 200
    except (OSError, asyncio.IncompleteReadError, TimeoutError, ValueError):
        conn.close()
        ok = False
    stats.latencies_s.append(time.perf_counter() - t0)
    stats.failures += not ok


async def burst(conns: list[Connection], stats: BurstStats) -> None:
    """One read per connection, all at once; returns when all have answered."""
    paths = itertools.cycle(READ_PATHS)
    await asyncio.gather(*(_one(c, p, stats) for c, p in zip(conns, paths, strict=False)))
    stats.bursts += 1


async def run_bursts(url: str, n: int, seconds: float, *, token: str | None = None) -> BurstStats:
    """Bursts of ``n`` concurrent reads back to back for ``seconds`` (the last one finishes)."""
    parts = urlsplit(url)
    host, port = parts.hostname or "127.0.0.1", parts.port or 80
    conns = [Connection(host, port, token=token) for _ in range(n)]
    stats = BurstStats()
    warm = BurstStats()
    await burst(conns, warm)  # connections opened, not measured
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        await burst(conns, stats)
    for c in conns:
        c.close()
    return stats


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.rest_burst", description=__doc__.split("\n")[0]
    )
    p.add_argument("--url", required=True, help="server base URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--rest", type=int, default=200, help="concurrent reads per burst")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--json", action="store_true", help="print all latencies as JSON")
    p.add_argument("--token", default=os.environ.get("BIMANUAL_TOKEN"), help="access token")
    args = p.parse_args(argv)
    if not (0 < args.rest <= 1000 and 0 < args.seconds <= 600):
        p.error("--rest must be in 1..1000 and --seconds in (0, 600]")
    stats = asyncio.run(run_bursts(args.url, args.rest, args.seconds, token=args.token))
    if args.json:
        print(json.dumps(stats.to_json()))
    else:
        print(
            f"{args.rest} concurrent reads x {stats.bursts} bursts: "
            f"p50 {stats.percentile_ms(50):.0f} ms, p95 {stats.percentile_ms(95):.0f} ms, "
            f"p99 {stats.percentile_ms(99):.0f} ms, {stats.failures} failed"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
