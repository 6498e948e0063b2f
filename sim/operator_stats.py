"""Figures of recorded demos, human or synthetic, from their bracket trajectory alone: length,
stop-and-align pauses above the pegs, lift-and-retries and the pre-insertion spread (the
paper's "Kinesthetic vs. Space-Mouse Data" measures; docs/operator_model.md)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim.bracket import PLATE_THICKNESS_M, BracketLayout
from sim.dataset import Demo

STILL_MPS = 0.004
"""Pause: bracket speed below this [m/s] (0.1 s central differences)."""
ALIGNED_M = 0.003
"""Pause: bracket xy within this of the peg row centre [m]."""
ABOVE_M = (0.0, 0.05)
"""Pause: plate bottom this high above the peg tips [m]."""
MIN_PAUSE_S = 0.3
"""Shortest run that counts as a pause [s]."""
LIFT_M = 0.015
"""A retry: z rises by this after the plate has been within ``CONTACT_M`` of the peg tips [m]."""
CONTACT_M = 0.003
"""Plate bottom this close to (or below) the peg tips counts as contact height [m]."""
NEAR_M = 0.01
"""Approach time: until the bracket xy is this close to the peg row centre [m]."""
SPREAD_WINDOW_S = 5.0
"""Pre-insertion spread: over this long before the plate first reaches the peg tips [s]."""


@dataclass(frozen=True)
class DemoFigures:
    """What one demo shows."""

    length_s: float
    """Recording length [s]."""
    approach_s: float
    """Time until the bracket is first within ``NEAR_M`` (xy) of the peg row centre [s]."""
    pauses_s: tuple[float, ...]
    """Durations of aligned, still stretches above the pegs [s]."""
    lifts: int
    """Lift-and-retries."""
    spread_m: float
    """RMS xy distance from the peg row centre over ``SPREAD_WINDOW_S`` before contact [m]."""
    success: bool
    """The demo's success flag."""


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of ``mask``."""
    edges = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def demo_figures(demo: Demo, layout: BracketLayout) -> DemoFigures:
    """Length, pauses, lifts and spread of ``demo`` recorded in a scene of ``layout``."""
    t = np.asarray(demo.obs["time"], dtype=float).ravel()
    p = np.asarray(demo.obs["bracket_pose"], dtype=float)[:, :3]
    h = max(1, round(0.05 / max(float(np.median(np.diff(t))), 1e-6)))  # ± 0.05 s
    v = np.zeros(len(t))
    v[h:-h] = np.linalg.norm(p[2 * h :] - p[: -2 * h], axis=1) / (t[2 * h :] - t[: -2 * h])
    v[:h] = v[-h:] = np.inf
    xy_err = np.linalg.norm(p[:, :2] - np.asarray(layout.fixture_xy), axis=1)
    clearance = p[:, 2] - PLATE_THICKNESS_M / 2 - layout.peg_tip_z_m
    mask = (v < STILL_MPS) & (xy_err < ALIGNED_M)
    mask &= (clearance > ABOVE_M[0]) & (clearance < ABOVE_M[1])
    pauses = tuple(float(t[b - 1] - t[a]) for a, b in _runs(mask) if t[b - 1] - t[a] >= MIN_PAUSE_S)
    lifts, low = 0, np.inf
    for k in range(len(t)):
        if clearance[k] < CONTACT_M:
            low = min(low, p[k, 2])
        if p[k, 2] > low + LIFT_M:
            lifts, low = lifts + 1, np.inf
    contact = np.flatnonzero(clearance <= 0.0)
    k_end = int(contact[0]) if contact.size else len(t)
    window = (t < t[k_end - 1]) & (t >= t[k_end - 1] - SPREAD_WINDOW_S)
    spread = float(np.sqrt(np.mean(xy_err[window] ** 2))) if window.any() else float("nan")
    near = np.flatnonzero(xy_err < NEAR_M)
    approach = float(t[near[0]] - t[0]) if near.size else float("nan")
    success = bool(demo.attrs["success"])
    return DemoFigures(float(t[-1] - t[0]), approach, pauses, lifts, spread, success)


def summarize(figures: Sequence[DemoFigures]) -> dict[str, float]:
    """Mean/std/min/max length [s], longest pause per demo (mean/min/max) [s], counts of
    successes, demos with a pause and lifts, mean spread [m]."""
    L = np.array([f.length_s for f in figures])
    longest = np.array([max(f.pauses_s, default=0.0) for f in figures])
    return {
        "n": len(figures), "success": sum(f.success for f in figures),
        "length_mean_s": float(L.mean()), "length_std_s": float(L.std()),
        "length_min_s": float(L.min()), "length_max_s": float(L.max()),
        "approach_mean_s": float(np.nanmean([f.approach_s for f in figures])),
        "with_pause": sum(bool(f.pauses_s) for f in figures),
        "pause_mean_s": float(longest.mean()), "pause_min_s": float(longest.min()),
        "pause_max_s": float(longest.max()),
        "lifts": sum(f.lifts for f in figures),
        "spread_mean_m": float(np.nanmean([f.spread_m for f in figures])),
    }  # fmt: skip
