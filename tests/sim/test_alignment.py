"""The operator's bracket-to-peg readout (sim.alignment)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.alignment import alignment, bracket_yaw_deg
from sim.bracket import FIXTURE_HEIGHT_M, PLATE_THICKNESS_M, bracket_layout


def _pose(x: float, y: float, z: float, yaw_deg: float = 0.0) -> np.ndarray:
    h = math.radians(yaw_deg) / 2
    return np.array([x, y, z, math.cos(h), 0.0, 0.0, math.sin(h)])


@pytest.mark.parametrize("scene", ["single", "bimanual"])
def test_offset_is_the_shift_from_the_seat(scene: str) -> None:
    layout = bracket_layout(scene, 1.0)
    x0, y0 = layout.fixture_xy
    seated_z = FIXTURE_HEIGHT_M + PLATE_THICKNESS_M / 2
    a = alignment(layout, _pose(x0 + 0.003, y0 - 0.002, seated_z + 0.04))
    assert (a.x_mm, a.y_mm, a.z_mm) == pytest.approx((3.0, -2.0, 40.0), abs=1e-6)
    assert a.yaw_deg == pytest.approx(0.0) and a.clearance_mm == pytest.approx(0.5)
    assert not a.aligned
    assert alignment(layout, _pose(x0 + 0.0004, y0 - 0.0004, seated_z)).aligned


def test_yaw_misaligns_the_outer_grommets_first() -> None:
    layout = bracket_layout("bimanual", 2.0)  # outer holes at ±0.15 m: 1 mm at ≈0.38°
    x0, y0 = layout.fixture_xy
    small, large = (
        alignment(layout, _pose(x0, y0, 0.1, 0.2)),
        alignment(layout, _pose(x0, y0, 0.1, 0.6)),
    )
    assert small.aligned and not large.aligned
    assert large.yaw_deg == pytest.approx(0.6) and large.x_mm == pytest.approx(0.0, abs=1e-9)


def test_yaw_wraps_to_a_half_turn() -> None:
    assert bracket_yaw_deg(_pose(0, 0, 0, 170.0)) == pytest.approx(-10.0)
    assert bracket_yaw_deg(_pose(0, 0, 0, -95.0)) == pytest.approx(85.0)
