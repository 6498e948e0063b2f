"""Input→pose latency and telemetry rate of a running ``bimanual serve`` (127.0.0.1 only).

Starts the server as a child process on a free loopback port with a temporary data folder, then

1. latency: claims the driver seat over ``/ws/control``, switches to space-mouse mode and, per
   trial, sends a twist along ±y of the bracket frame and times until ``/ws/telemetry`` shows the
   bracket displaced by ``--threshold-mm`` along that direction (p50/p95 over ``--trials``);
2. rate: 1 and ``--viewers`` concurrent telemetry clients count frames for ``--seconds`` each,
   reporting the slowest client's rate and the sim's real-time factor from the frames.

Targets: p95 <= 30 ms; 10 viewers >= 50 Hz with the sim at real time (rtf ~ 1).

    python bench/latency.py [--scene bimanual|single] [--trials 50] [--viewers 10]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
from websockets.sync.client import ClientConnection, connect

from sim.vocabulary import SCENE_KINDS


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serve(scene: str, *, ui: bool = False) -> Iterator[str]:
    """Run ``bimanual serve`` in a child process (with the 3D view if ``ui``); yields its base
    URL; always terminates it."""
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="bimanual-bench-") as data:
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(port)]
        cmd += ["--data", data, "--scene", scene] + ([] if ui else ["--no-ui"])
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        base = f"127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 60.0
            while True:
                try:
                    if httpx.get(f"http://{base}/api/health", timeout=1.0).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"server did not start (exit code {proc.poll()})")
                time.sleep(0.2)
            yield base
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class Watcher:
    """Background telemetry reader keeping the newest frame (and counting frames)."""

    def __init__(self, base: str) -> None:
        self.ws = connect(f"ws://{base}/ws/telemetry", max_size=None)
        self.latest: dict[str, Any] | None = None
        self.count = 0
        self.rtfs: list[float] = []
        self.cond = threading.Condition()
        self._stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        with contextlib.suppress(Exception):
            while not self._stop:
                msg = json.loads(self.ws.recv(timeout=2.0))
                with self.cond:
                    self.latest = msg
                    self.count += 1
                    if msg.get("rtf") is not None:
                        self.rtfs.append(float(msg["rtf"]))
                    self.cond.notify_all()

    def close(self) -> None:
        self._stop = True
        self.ws.close()
        self.thread.join(timeout=3.0)


def _bracket(msg: dict[str, Any]) -> np.ndarray:
    return np.asarray(msg["bracket"], dtype=float)


def _rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _send(ws: ClientConnection, msg: dict[str, object]) -> None:
    ws.send(json.dumps(msg))


def _settle(watcher: Watcher, *, still_m: float = 2e-5, timeout_s: float = 1.5) -> None:
    """Wait until the bracket moved less than ``still_m`` over 50 ms (or ``timeout_s``)."""
    time.sleep(0.15)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        a = _bracket(watcher.latest)[:3]  # type: ignore[arg-type]
        time.sleep(0.05)
        if np.linalg.norm(_bracket(watcher.latest)[:3] - a) < still_m:  # type: ignore[arg-type]
            return


def latency(base: str, *, trials: int, speed: float, threshold_m: float) -> np.ndarray:
    """(trials, 2) latencies [s]: until the bracket moved, until the frames echo the twist.

    NaN where nothing was seen within 0.5 s.
    """
    control = connect(f"ws://{base}/ws/control")
    control.recv(timeout=5.0)  # hello
    _send(control, {"type": "claim"})
    reply = json.loads(control.recv(timeout=5.0))
    if not reply.get("you"):
        raise RuntimeError(f"could not claim the driver seat: {reply}")
    _send(control, {"type": "mode", "mode": "space_mouse"})
    watcher = Watcher(base)
    out = []
    try:
        time.sleep(0.5)
        for k in range(trials):
            sign = 1.0 if k % 2 == 0 else -1.0
            with watcher.cond:
                watcher.cond.wait_for(lambda: watcher.latest is not None, timeout=2.0)
                start = _bracket(watcher.latest)  # type: ignore[arg-type]
            v_b = np.array([0.0, sign * speed, 0.0])
            direction = _rot(start[3:]) @ v_b / speed
            t0 = time.perf_counter()
            _send(control, {"type": "twist", "v": [*v_b.tolist(), 0.0, 0.0, 0.0]})
            found = echo = float("nan")
            next_resend = t0 + 0.1
            while time.perf_counter() - t0 < 0.5:
                with watcher.cond:
                    watcher.cond.wait(timeout=0.02)
                    msg = watcher.latest
                if msg is None:
                    continue
                if np.isnan(echo) and (msg.get("twist_cmd") or [0, 0])[1] * sign > 0:
                    echo = time.perf_counter() - t0
                if (_bracket(msg)[:3] - start[:3]) @ direction > threshold_m:
                    found = time.perf_counter() - t0
                    break
                if time.perf_counter() > next_resend:  # keep the dead-man timer fed
                    _send(control, {"type": "twist", "v": [*v_b.tolist(), 0.0, 0.0, 0.0]})
                    next_resend += 0.1
            out.append((found, echo))
            _send(control, {"type": "twist", "v": [0.0] * 6})
            _settle(watcher)
    finally:
        _send(control, {"type": "mode", "mode": "idle"})
        watcher.close()
        control.close()
    return np.asarray(out)


def intrinsic_lag(scene: str, *, speed: float, threshold_m: float) -> float:
    """Sim time [s] from a twist step until the bracket moved ``threshold_m`` (no server).

    This is the arm dynamics' share (admittance + IK + physics) of the end-to-end latency.
    """
    from sim.planner import reset_world
    from sim.scene import SceneConfig
    from sim.world import World

    world = World(SceneConfig(scene=scene))  # type: ignore[arg-type]
    reset_world(world)
    world.set_mode("space_mouse")
    world.step(100)
    start = world.observe().bracket.copy()
    direction = _rot(start[3:]) @ np.array([0.0, 1.0, 0.0])
    world.command_twist(np.array([0.0, speed, 0.0, 0.0, 0.0, 0.0]))
    for k in range(1, 1000):
        world.step(1)
        if (world.observe().bracket[:3] - start[:3]) @ direction > threshold_m:
            return k * world.control_dt
    return float("nan")


def rate(
    base: str, *, viewers: int, seconds: float, stalled: int = 0
) -> tuple[float, float, float]:
    """(slowest viewer's frame rate [Hz], mean viewer rate [Hz], mean rtf) over ``seconds``.

    ``stalled`` extra clients connect and never read (their TCP buffers fill up).
    """
    stuck = [connect(f"ws://{base}/ws/telemetry", max_queue=1) for _ in range(stalled)]
    watchers = [Watcher(base) for _ in range(viewers)]
    try:
        time.sleep(0.5)
        counts0 = [w.count for w in watchers]
        for w in watchers:
            w.rtfs.clear()
        t0 = time.perf_counter()
        time.sleep(seconds)
        elapsed = time.perf_counter() - t0
        rates = [(w.count - c0) / elapsed for w, c0 in zip(watchers, counts0, strict=True)]
        rtfs = [r for w in watchers for r in w.rtfs]
    finally:
        for w in watchers:
            w.close()
        for ws in stuck:
            ws.close()
    return min(rates), float(np.mean(rates)), float(np.mean(rtfs)) if rtfs else float("nan")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scene", choices=SCENE_KINDS, default="bimanual")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--viewers", type=int, default=10)
    p.add_argument("--seconds", type=float, default=3.0, help="per rate measurement [s]")
    p.add_argument("--speed", type=float, default=0.1, help="twist speed [m/s]")
    p.add_argument("--threshold-mm", type=float, default=0.1, help="displacement that counts")
    args = p.parse_args(argv)
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    with serve(args.scene) as base:
        lat = latency(
            base, trials=args.trials, speed=args.speed, threshold_m=args.threshold_mm / 1000
        )
        print(f"scene={args.scene} server=http://{base}")
        for col, what in ((0, f"input->pose (moved >= {args.threshold_mm} mm)"),
                          (1, "input->frame echo of the twist")):  # fmt: skip
            ok = lat[np.isfinite(lat[:, col]), col]
            if not ok.size:
                print(f"{what}: never seen (is the bracket grasped?)")
                continue
            p50, p95 = np.percentile(ok, [50, 95]) * 1000
            print(
                f"{what}: p50 {p50:.1f} ms  p95 {p95:.1f} ms  ({ok.size}/{len(lat)} trials;"
                " target p95 <= 30 ms)"
            )
        lag = intrinsic_lag(args.scene, speed=args.speed, threshold_m=args.threshold_mm / 1000)
        print(f"of which arm dynamics (sim time, in-process, no server): {lag * 1000:.1f} ms")
        for n, stalled in sorted({(1, 0), (args.viewers, 0), (args.viewers, 1)}):
            slowest, mean, rtf = rate(base, viewers=n, seconds=args.seconds, stalled=stalled)
            extra = " + 1 stalled client" if stalled else ""
            print(
                f"telemetry with {n:2d} viewer(s){extra}: slowest {slowest:.1f} Hz, "
                f"mean {mean:.1f} Hz, sim rtf {rtf:.2f}  (target >= 50 Hz at rtf ~1)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
