"""Run one scripted bracket insertion headless and print the outcome.

The waypoint planner picks the bracket up, then the randomised Bézier approach, the descent onto
the pegs, the release and the retreat run through both admittance controllers and IK while a
`Recorder` samples the world at 100 Hz (sim time)::

    python examples/scripted_insertion.py --scene bimanual --tolerance 1 --seed 3 --save demo.hdf5

Exit code 0 when the insertion succeeded (all grommets seated, grippers released), 1 otherwise,
2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sim.dataset import save_demos
from sim.planner import reset_world, scripted_insertion
from sim.recorder import Recorder
from sim.scene import SceneConfig, SceneConfigError
from sim.vocabulary import SCENE_KINDS
from sim.world import World


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the insertion, print the outcome; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=SCENE_KINDS, default="bimanual")
    parser.add_argument("--tolerance", type=float, default=None, metavar="MM")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=9.0, help="scripted part [s]")
    parser.add_argument("--save", default=None, metavar="PATH", help="write the demo (HDF5)")
    args = parser.parse_args(argv)
    config = SceneConfig(scene=args.scene, tolerance_mm=args.tolerance, seed=args.seed)
    try:
        config.validate()
    except SceneConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    wall0 = time.perf_counter()
    world = World(config)
    reset_world(world, args.seed)
    print(f"scene: {config.scene} ({', '.join(world.arms)}), "
          f"tolerance {config.resolved_tolerance_mm():.1f} mm, seed {args.seed}")  # fmt: skip
    print(f"picked up: {world.grasped} (t = {world.time:.2f} s)")
    world.set_mode("scripted")
    world.phase_gt = 0.0
    recorder = Recorder(world, rate_hz=100.0)
    recorder.start(operator="example", scene=config.scene, seed=args.seed)

    def tick(_w: World) -> None:
        recorder.tick()

    ok = scripted_insertion(
        world,
        np.random.default_rng(args.seed),
        duration_s=args.duration,
        on_tick=tick,
    )
    if not recorder.recording:
        print(f"diverged: {world.last_reset_reason}")
        return 1
    demo = recorder.stop()
    wall = time.perf_counter() - wall0
    print(f"inserted: {world.inserted()}")
    print(f"released: {not world.grasped}")
    print(f"success: {ok}")
    print(f"recorded: {demo.n_samples} samples over {recorder.duration:.2f} s at 100 Hz")
    print(
        f"wall time: {wall:.2f} s for {world.time:.2f} s sim ({world.time / wall:.1f}x real time)"
    )
    if args.save:
        print(f"saved: {save_demos(args.save, [demo])}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
