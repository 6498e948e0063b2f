"""Where the push window (4.5-7.5 s of policy time) falls in the demos, and what the phase did.

    python bench/push_window.py --demos D1/demos.hdf5 ... --results R1/results.json ...

``--demos``: per demo file, the trained span (``grasp_span``), the phase after which less than
2 mm / 0.5 mm of horizontal bracket-reference motion remains and the phase where the vertical
descent starts, also in seconds at the nominal phase rate (what ProMP runs at). ``--results``:
per model, the mean phase at the push start and end and the phase advance during the push
(ProMP's is the nominal 3 s / span).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from learning.registry import grasp_span
from sim.dataset import load_demos

PUSH_S = (4.5, 7.5)


def demo_summary(path: str) -> str:
    rows = []
    for d in load_demos(path).demos:
        sp = grasp_span(d, "grasped")
        t = np.asarray(d.obs["time"], dtype=float).reshape(-1)[sp]
        P = np.asarray(d.obs["ref_pose"], dtype=float)[sp].reshape(len(t), -1, 7)[:, 0, :3]
        phi = (t - t[0]) / (t[-1] - t[0])
        left = np.linalg.norm(P[:, :2] - P[-1, :2], axis=1)  # horizontal distance still to go
        rows.append(
            (t[-1] - t[0], *(phi[np.flatnonzero(left > m)[-1]] for m in (2e-3, 5e-4, 1e-5)))
        )
    span, p2, p05, p0 = np.mean(rows, axis=0)
    return (
        f"{path}: {len(rows)} demos, span {span:.2f} s; < 2 mm horizontal left at phi {p2:.3f}"
        f" ({p2 * span:.2f} s), < 0.5 mm at phi {p05:.3f} ({p05 * span:.2f} s), descent from phi"
        f" {p0:.3f} ({p0 * span:.2f} s)"
    )


def results_summary(path: str) -> list[str]:
    trials = json.loads(Path(path).read_text())["trials"]
    lines = []
    for model in dict.fromkeys(tr["model"] for tr in trials):
        ph = np.array(
            [np.interp(PUSH_S, tr["t"], tr["phase_mean"]) for tr in trials if tr["model"] == model]
        )
        adv = ph[:, 1] - ph[:, 0]
        lines.append(
            f"{path} {model}: phi({PUSH_S[0]} s) {ph[:, 0].mean():.3f}, phi({PUSH_S[1]} s)"
            f" {ph[:, 1].mean():.3f}, advance {adv.mean():.3f} [{adv.min():.3f}, {adv.max():.3f}]"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", nargs="*", default=[])
    ap.add_argument("--results", nargs="*", default=[])
    args = ap.parse_args()
    for p in args.demos:
        print(demo_summary(p))
    for p in args.results:
        print("\n".join(results_summary(p)))


if __name__ == "__main__":
    main()
