"""How far the bracket is from its seat on the pegs: the operator's alignment readout.

``alignment(layout, T_wb)`` reduces the per-grommet offsets of ``sim.bracket.grommet_offsets``
to what a person steers by: the mean plan-view offset of the grommets from their pegs, the
height of the plate bottom above the fixture top, the bracket's yaw about world z, and whether
every grommet is within the clearance of its peg (then the bracket can go straight down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.bracket import BracketLayout, grommet_offsets


@dataclass(frozen=True)
class Alignment:
    """Bracket-to-peg offset at one instant (world frame)."""

    x_mm: float
    """Mean grommet-minus-peg offset along world x [mm]."""
    y_mm: float
    """Mean grommet-minus-peg offset along world y [mm]."""
    z_mm: float
    """Height of the plate bottom above the fixture top, 0 when seated [mm]."""
    yaw_deg: float
    """Bracket yaw about world z relative to the peg row, wrapped to (-90, 90] [°]."""
    clearance_mm: float
    """How far a grommet centre may be from its peg's axis and still slide on [mm]."""
    aligned: bool
    """Every grommet within ``clearance_mm`` of its peg in x and y."""

    def to_json(self) -> dict[str, float | bool]:
        return {
            "x_mm": round(self.x_mm, 2),
            "y_mm": round(self.y_mm, 2),
            "z_mm": round(self.z_mm, 2),
            "yaw_deg": round(self.yaw_deg, 2),
            "clearance_mm": round(self.clearance_mm, 3),
            "aligned": self.aligned,
        }


def bracket_yaw_deg(T_wb: np.ndarray) -> float:
    """Yaw [°] of the bracket x axis in the world xy plane, wrapped to (-90, 90] (the plate is
    symmetric under a half turn only for the peg row, so this is what alignment needs)."""
    w, x, y, z = (float(v) for v in T_wb[3:7])
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    if yaw > 90.0:
        yaw -= 180.0
    elif yaw <= -90.0:
        yaw += 180.0
    return yaw


def alignment(layout: BracketLayout, T_wb: np.ndarray) -> Alignment:
    """The readout for bracket pose ``T_wb`` (7,) [m, wxyz] over ``layout``'s pegs."""
    off = grommet_offsets(layout, np.asarray(T_wb, dtype=float))  # (n_holes, 3) [m]
    clearance_m = layout.tolerance_mm * 1e-3 / 2
    mean = off[:, :2].mean(axis=0)
    return Alignment(
        x_mm=float(mean[0]) * 1e3,
        y_mm=float(mean[1]) * 1e3,
        z_mm=float(off[:, 2].min()) * 1e3,
        yaw_deg=bracket_yaw_deg(T_wb),
        clearance_mm=clearance_m * 1e3,
        aligned=bool(np.all(np.abs(off[:, :2]) <= clearance_m)),
    )
