"""Cost of the predicted-path ghost (``server.ghost``): on the sim thread and on its own thread.

A single-arm session is stepped without its thread (``SimHost.advance``, so no wall clock but the
timer's) with the ghost off and on; the ghost follows an EnBIP model trained on ``--demos``
scripted demos (generated here, seeded). Printed:

* sim-thread cost: wall time per simulated second with the ghost off and on, and their ratio
  (the ghost's hook copies one observation every model dt under the lock, nothing else);
* ghost-thread cost: wall time of one update (the filter steps over 0.25 s of sim time, then the
  ensemble → path with its band), mean and max over the updates.

    python bench/ghost.py [--demos 3] [--sim-s 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--demos", type=int, default=3, help="scripted demos to train on")
    ap.add_argument("--sim-s", type=float, default=10.0, help="sim time per case [s]")
    ap.add_argument("--seed", type=int, default=0, help="demo generation seed")
    args = ap.parse_args()

    from learning.registry import train
    from server.cli import main as cli
    from server.ghost import GhostService
    from server.session import Session, SessionConfig
    from sim.dataset import load_demos
    from sim.scene import SceneConfig

    out = Path(tempfile.mkdtemp(prefix="ghost-bench-"))
    argv = ["demos", "generate", "--scene", "single", "--n", str(args.demos)]
    argv += ["--seed", str(args.seed), "--workers", "1", "--out", str(out)]
    assert cli(argv) == 0
    trained = train("enbip", list(load_demos(out / "demos.hdf5")), observe=["joints"])

    session = Session(SessionConfig(scene=SceneConfig(scene="single")))
    ticks = round(0.25 / session.world.control_dt)
    n = int(args.sim_s / 0.25)

    def sim_seconds(ghost: GhostService | None) -> tuple[float, list[float]]:
        session.reset(seed=args.seed)
        sim, updates = 0.0, []
        for _ in range(n):
            t0 = time.perf_counter()
            session.advance(ticks)
            sim += time.perf_counter() - t0
            if ghost is not None:
                t0 = time.perf_counter()
                ghost.update()
                updates.append(time.perf_counter() - t0)
        return sim / args.sim_s, updates

    off, _ = sim_seconds(None)
    ghost = GhostService(session, rate_hz=1e-3)  # its thread never wakes: updates timed here
    ghost.enable(trained, model_id=1)
    on, updates = sim_seconds(ghost)
    ghost.stop()
    session.stop()
    ms = [1e3 * u for u in updates[1:]]
    print(f"sim thread: {1e3 * off:.1f} ms per sim s (ghost off), {1e3 * on:.1f} (on), "
          f"ratio {on / off:.3f}")  # fmt: skip
    mean = sum(ms) / len(ms)
    print(f"ghost update (0.25 s of sim, {ghost.updates} filter steps in all): "
          f"mean {mean:.2f} ms, max {max(ms):.2f} ms over {len(ms)} updates")  # fmt: skip


if __name__ == "__main__":
    main()
