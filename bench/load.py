"""Load benchmark: N concurrent telemetry viewers and bursts of REST reads against a server.

Starts the app in a subprocess (single-arm scene, no 3D view, temporary data folder, the
uvicorn options of ``bimanual serve``) with the world's control step timed, connects N
``/ws/telemetry`` viewers for a bounded time and samples, once per second: telemetry rate per
viewer, the sim's real-time factor, control tick time percentiles, control ticks stepped vs. due
(dropped ticks) and the server's RSS. With ``--rest N`` a second client process
(``bench.rest_burst``) sends bursts of N concurrent REST reads back to back during the run; their
latency p50/p95/p99 and the sim's real-time factor (sim time / wall time over the run) are
judged against the targets (:data:`TARGET_P99_MS`, :data:`TARGET_RTF`): PASS or FAIL. The
machine's load average is printed beside the figures.

    python -m bench.load                       # 10 viewers, 200 concurrent reads, 20 s: PASS/FAIL
    python -m bench.load --viewers 1 10 25 --rest 0 --seconds 20
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import websockets.asyncio.client as wsc

from bench.rest_burst import BurstStats

CONTROL_HZ = 500.0
"""Control tick rate of the benchmarked server [Hz] (the app default)."""
TARGET_P99_MS = 500.0
"""Target: p99 latency of the concurrent REST reads [ms] (issue 12)."""
TARGET_RTF = 0.95
"""Target: the sim's real-time factor over the run while the reads and viewers load it."""


class LoadBenchError(RuntimeError):
    """The benchmarked server did not start or died during the run."""


@dataclass(frozen=True, kw_only=True)
class LoadConfig:
    viewers: int = 10
    """Concurrent ``/ws/telemetry`` connections."""
    seconds: float = 30.0
    """Measured duration [s] (after all viewers connected)."""
    rest: int = 0
    """Concurrent REST reads per burst (0: none); bursts follow each other during the run."""
    sample_s: float = 1.0
    """Sampling period of rtf, tick times and RSS [s]."""
    startup_timeout_s: float = 90.0
    """Longest wait for the server to answer /api/health [s]."""


@dataclass(frozen=True)
class Sample:
    """One sampling window."""

    t: float  # seconds since the measurement started
    rtf: float
    tick_p99_ms: float
    tick_max_ms: float
    ticks_stepped: int  # control ticks stepped in the window
    ticks_due: float  # wall time of the window x control rate
    rss_mib: float


@dataclass
class LoadResult:
    config: LoadConfig
    rates_hz: list[float]  # frames per second per viewer
    seq_gaps: list[int]  # frames each viewer missed (publish counter gaps)
    samples: list[Sample] = field(default_factory=list)
    tick_p99_ms: float = math.nan  # over the whole run
    ticks_stepped: int = 0
    loop_cpu_s: float = 0.0  # CPU time of the event-loop thread over the run [s]
    sim_cpu_s: float = 0.0  # CPU time of the sim thread in World.step over the run [s]
    ticks_due: float = 0.0
    rest: BurstStats = field(default_factory=BurstStats)

    @property
    def dropped_ticks(self) -> float:
        """Control ticks that were due but not stepped (the sim fell behind wall time)."""
        return max(0.0, self.ticks_due - self.ticks_stepped)

    @property
    def rtf(self) -> float:
        """The sim's real-time factor over the run: ticks stepped / ticks due (sim / wall time)."""
        return self.ticks_stepped / self.ticks_due if self.ticks_due > 0 else math.nan

    @property
    def passed(self) -> bool:
        """Both targets met: REST p99 and the sim's real-time factor (no failed read)."""
        return (
            self.rest.percentile_ms(99) <= TARGET_P99_MS
            and self.rtf >= TARGET_RTF
            and self.rest.failures == 0
        )

    def verdict(self) -> str:
        """The REST figures, the sim's real-time factor and PASS/FAIL against the targets."""
        b, rtf = self.rest, [s.rtf for s in self.samples]
        loop_ms = self.loop_cpu_s * 1e3 / max(1, len(b.latencies_s))
        sim_ms = self.sim_cpu_s * 1e3 / max(1, self.ticks_stepped)
        return (
            f"{self.config.viewers:>4d} viewers, {self.config.rest} concurrent reads x {b.bursts}"
            f" bursts ({len(b.latencies_s)} reads, {b.failures} failed): p50"
            f" {b.percentile_ms(50):.0f} ms, p95 {b.percentile_ms(95):.0f} ms, p99"
            f" {b.percentile_ms(99):.0f} ms; sim rtf {self.rtf:.3f} over the run (1-s windows"
            f" min {min(rtf):.2f}) -> {'PASS' if self.passed else 'FAIL'}"
            f" (targets: p99 <= {TARGET_P99_MS:g} ms, rtf >= {TARGET_RTF:g})\n"
            f"      CPU: event loop {loop_ms:.3f} ms per read (telemetry included), sim"
            f" {sim_ms:.3f} ms per tick; wall time less CPU time is waiting for the GIL or a core"
        )

    @property
    def rss_mib(self) -> list[float]:
        return [s.rss_mib for s in self.samples]

    def row(self) -> str:
        rtf = [s.rtf for s in self.samples]
        rss = self.rss_mib
        return (
            f"{self.config.viewers:>7d} {min(self.rates_hz):>8.1f} {np.mean(self.rates_hz):>8.1f}"
            f" {sum(self.seq_gaps):>7d} {min(rtf):>7.3f} {np.mean(rtf):>7.3f}"
            f" {self.tick_p99_ms:>8.3f} {max(s.tick_max_ms for s in self.samples):>8.2f}"
            f" {self.dropped_ticks:>8.0f} {rss[0]:>8.1f} {max(rss):>8.1f} {rss[-1]:>8.1f}"
        )


HEADER = (
    "viewers  min_Hz  mean_Hz  missed rtf_min rtf_mean tick_p99 tick_max  dropped"
    "  rss0_MiB rssmax    rss_end\n"
    "                          frames                    [ms]     [ms]    ticks"
)


# ------------------------------------------------------------------ instrumented server
def _serve_instrumented(port: int, data: Path, log_level: str) -> None:
    """Run the app with ``World.step`` timed; ``GET /bench/ticks`` drains the timings."""
    import uvicorn

    import sim.world
    from server.app import create_app
    from server.http_options import uvicorn_options
    from server.settings import ServerSettings

    lock = threading.Lock()
    per_tick: deque[float] = deque(maxlen=100_000)  # seconds per tick of each step() call
    counts = {"ticks": 0, "sim_cpu_s": 0.0}
    original = sim.world.World.step

    def timed_step(self: sim.world.World, n: int = 1) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        original(self, n)
        dt, dc = time.perf_counter() - t0, time.thread_time() - c0
        with lock:
            per_tick.append(dt / max(1, int(n)))
            counts["ticks"] += int(n)
            counts["sim_cpu_s"] += dc

    sim.world.World.step = timed_step  # type: ignore[method-assign]
    settings = ServerSettings(
        port=port, data_dir=data, scene="single", ui=False, control_hz=CONTROL_HZ
    )
    app = create_app(settings)

    @app.get("/bench/ticks", include_in_schema=False)
    async def ticks() -> dict[str, Any]:  # async: on the event loop, whose CPU time it reports
        with lock:
            values = np.array(per_tick) * 1e3
            per_tick.clear()
            total, sim_cpu = counts["ticks"], counts["sim_cpu_s"]
        return {
            "ticks": total,
            "loop_cpu_s": time.thread_time(),
            "sim_cpu_s": sim_cpu,
            "wall": time.monotonic(),
            "values_ms": values.round(4).tolist(),
        }

    uvicorn.run(app, **uvicorn_options(settings, log_level=log_level))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rss_mib(pid: int) -> float:
    """Resident set size of ``pid`` [MiB] from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise LoadBenchError(f"no VmRSS for pid {pid}")


class BenchServer:
    """The instrumented server subprocess (killed on exit)."""

    def __init__(self, data: Path, startup_timeout_s: float, log_level: str = "info") -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = data.parent / "bench-server.log"
        cmd = [sys.executable, "-m", "bench.load", "--serve", str(self.port), "--data", str(data)]
        cmd += ["--log-level", log_level]
        env = {k: v for k, v in os.environ.items() if k != "BIMANUAL_TOKEN"}
        with self.log.open("wb") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + startup_timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise LoadBenchError(f"server exited: {self.log.read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.1)
        self.close()
        raise LoadBenchError(f"server not up in {startup_timeout_s} s")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


# -------------------------------------------------------------------------- load client
@dataclass
class _ViewerStats:
    frames: int = 0
    gaps: int = 0
    last_seq: int | None = None
    first_wall: float = 0.0
    last_wall: float = 0.0


async def _viewer(url: str, stop: asyncio.Event, stats: _ViewerStats, ready: asyncio.Event) -> None:
    async with wsc.connect(f"{url.replace('http', 'ws')}/ws/telemetry", max_size=2**20) as ws:
        await ws.recv()
        ready.set()
        while not stop.is_set():
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except TimeoutError:
                continue
            seq = int(json.loads(raw)["seq"])
            now = time.monotonic()
            if stats.last_seq is None:
                stats.first_wall = now
            elif seq > stats.last_seq + 1:
                stats.gaps += seq - stats.last_seq - 1
            stats.last_seq, stats.last_wall = seq, now
            stats.frames += 1


async def _run(url: str, pid: int, cfg: LoadConfig) -> LoadResult:
    stop = asyncio.Event()
    stats = [_ViewerStats() for _ in range(cfg.viewers)]
    readies = [asyncio.Event() for _ in range(cfg.viewers)]
    tasks = [
        asyncio.create_task(_viewer(url, stop, s, r)) for s, r in zip(stats, readies, strict=True)
    ]
    await asyncio.wait_for(asyncio.gather(*(r.wait() for r in readies)), timeout=30)
    async with httpx.AsyncClient(base_url=url, timeout=10) as http:
        first = (await http.get("/bench/ticks")).json()
        for s in stats:  # count from here on
            s.frames, s.gaps, s.last_seq = 0, 0, None
        t_start, prev = time.monotonic(), first
        bursts = asyncio.create_task(_bursts(url, cfg)) if cfg.rest else None
        samples: list[Sample] = []
        all_ticks: list[float] = []
        while (elapsed := time.monotonic() - t_start) < cfg.seconds:
            await asyncio.sleep(min(cfg.sample_s, cfg.seconds - elapsed))
            cur = (await http.get("/bench/ticks")).json()
            health = (await http.get("/api/health")).json()
            values = np.asarray(cur["values_ms"], dtype=float)
            all_ticks.extend(cur["values_ms"])
            samples.append(
                Sample(
                    t=time.monotonic() - t_start,
                    rtf=float(health["rtf"]),
                    tick_p99_ms=float(np.percentile(values, 99)) if values.size else math.nan,
                    tick_max_ms=float(values.max()) if values.size else math.nan,
                    ticks_stepped=int(cur["ticks"] - prev["ticks"]),
                    ticks_due=(cur["wall"] - prev["wall"]) * CONTROL_HZ,
                    rss_mib=rss_mib(pid),
                )
            )
            prev = cur
    stop.set()
    rest = BurstStats() if bursts is None else await bursts
    await asyncio.gather(*tasks, return_exceptions=True)
    rates = [(s.frames - 1) / (s.last_wall - s.first_wall) if s.frames > 1 else 0.0 for s in stats]
    return LoadResult(
        config=cfg,
        rates_hz=rates,
        seq_gaps=[s.gaps for s in stats],
        samples=samples,
        tick_p99_ms=float(np.percentile(all_ticks, 99)) if all_ticks else math.nan,
        ticks_stepped=sum(s.ticks_stepped for s in samples),
        loop_cpu_s=prev["loop_cpu_s"] - first["loop_cpu_s"],
        sim_cpu_s=prev["sim_cpu_s"] - first["sim_cpu_s"],
        ticks_due=sum(s.ticks_due for s in samples),
        rest=rest,
    )


async def _bursts(url: str, cfg: LoadConfig) -> BurstStats:
    """``bench.rest_burst`` in a process of its own for the run: its CPU is not the viewers'."""
    cmd = [sys.executable, "-m", "bench.rest_burst", "--url", url, "--rest", str(cfg.rest)]
    cmd += ["--seconds", f"{cfg.seconds:g}", "--json"]
    proc = await asyncio.create_subprocess_exec(*cmd, stdout=asyncio.subprocess.PIPE)
    out, _ = await proc.communicate()
    if proc.returncode != 0:
        raise LoadBenchError(f"bench.rest_burst exited with {proc.returncode}")
    return BurstStats.from_json(json.loads(out))


def run_load(cfg: LoadConfig) -> LoadResult:
    """Start a server, load it with ``cfg.viewers`` viewers for ``cfg.seconds``, stop it."""
    with tempfile.TemporaryDirectory(prefix="bimanual-load-") as tmp:
        server = BenchServer(Path(tmp) / "data", cfg.startup_timeout_s)
        try:
            return asyncio.run(_run(server.url, server.proc.pid, cfg))
        finally:
            server.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.load", description=__doc__.split("\n")[0])
    p.add_argument("--viewers", type=int, nargs="+", default=[10])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument(
        "--rest", type=int, default=200, help="concurrent REST reads per burst (0: none)"
    )
    p.add_argument("--serve", type=int, metavar="PORT", help=argparse.SUPPRESS)
    p.add_argument("--data", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--log-level", default="info", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.serve is not None:
        _serve_instrumented(args.serve, args.data, args.log_level)
        return 0
    if not (0 < args.seconds <= 600) or any(not 0 < n <= 200 for n in args.viewers):
        p.error("--seconds must be in (0, 600] and each --viewers in 1..200")
    load0 = os.getloadavg()
    cfgs = [LoadConfig(viewers=n, seconds=args.seconds, rest=args.rest) for n in args.viewers]
    results = [run_load(c) for c in cfgs]
    load1 = os.getloadavg()
    print(f"{args.seconds:g} s per run, control {CONTROL_HZ:g} Hz, publish 60 Hz, loopback")
    print(HEADER)
    for r in results:
        print(r.row())
    print("\nRSS over time [MiB] (one sample per second):")
    for r in results:
        print(f"{r.config.viewers:>4d} viewers: " + " ".join(f"{x:.0f}" for x in r.rss_mib))
    if args.rest:
        print(f"\n{args.rest} concurrent REST reads per burst, bursts back to back:")
        for r in results:
            print(r.verdict())
    cores = os.cpu_count()
    print(f"\nload average (1 min), {cores} cores: {load0[0]:.2f} before, {load1[0]:.2f} after")
    return 0 if not args.rest or all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
