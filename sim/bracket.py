"""The bracket (a plate with grommet holes and grasp handles), the peg fixture and the obstruction.

Holes are real openings: the plate is built from boxes that frame each square hole of side
``peg diameter + clearance``, so the diametral clearance is exact along the plate axes. Pegs are
vertical capsules on a fixture block; their round tops give a lead-in. The bracket frame sits at
the plate centre, mid-thickness, axes aligned with the world when level.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.grippers import COLLIDE_BRACKET, COLLIDE_ENV, COLLIDE_GRIPPER
from sim.ik import quat_to_mat
from sim.vocabulary import SceneKind

PEG_RADIUS_M = 0.008
"""Peg radius [m] (16 mm pegs)."""
PEG_HEIGHT_M = 0.05
"""Height of the peg's cylindrical part above the fixture top [m]."""
PLATE_THICKNESS_M = 0.008
"""Bracket plate thickness [m]."""
PLATE_WIDTH_M = 0.07
"""Bracket plate width along y [m]."""
HANDLE_HALF = (0.02, 0.0125, 0.03)
"""Half sizes of a grasp handle box standing on the plate [m]."""
FIXTURE_HEIGHT_M = 0.02
"""Height of the fixture block carrying the pegs [m]."""
SEAT_DEPTH_M = 0.035
"""Grommet counts as seated once the plate bottom is this far below the peg tip [m]."""
CONTACT_SOLREF = (0.005, 1.0)
"""Stiff contacts for bracket/pegs/fixture (time constant ≥ 2 physics steps) [s, -]."""
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
"""Contact impedance for bracket/pegs/fixture: sub-0.1 mm penetration under press forces."""


@dataclass(frozen=True, kw_only=True)
class BracketLayout:
    """Geometry of the bracket and its fixture for one scene."""

    scene: SceneKind
    """Which scene this layout is for."""
    tolerance_mm: float
    """Diametral clearance hole − peg [mm]."""
    hole_x: tuple[float, ...]
    """Grommet (hole) centres along the bracket x axis, shape (n_holes,) [m]."""
    half_length_m: float
    """Half length of the plate along x [m]."""
    handle_x: tuple[float, ...]
    """Handle centres along bracket x, one per arm in ``World.arms`` order [m]."""
    mass_kg: float
    """Bracket mass [kg]."""
    fixture_xy: tuple[float, float]
    """World position of the fixture (and peg row) centre [m]."""
    start_xy: tuple[float, float]
    """Nominal world position of the bracket centre at the start (on the table) [m]."""

    @property
    def hole_side_m(self) -> float:
        """Side of the square grommet opening [m]."""
        return 2 * PEG_RADIUS_M + self.tolerance_mm * 1e-3

    @property
    def peg_xy(self) -> np.ndarray:
        """World xy of the pegs, shape (n_holes, 2) [m]."""
        x0, y0 = self.fixture_xy
        return np.array([[x0 + x, y0] for x in self.hole_x])

    @property
    def seated_z_m(self) -> float:
        """Bracket-frame z when the plate rests on the fixture [m]."""
        return FIXTURE_HEIGHT_M + PLATE_THICKNESS_M / 2

    @property
    def peg_tip_z_m(self) -> float:
        """World z of the peg tips [m]."""
        return FIXTURE_HEIGHT_M + PEG_HEIGHT_M + PEG_RADIUS_M

    @property
    def handle_top_offset_m(self) -> float:
        """Height of the handle top above the bracket frame [m]."""
        return PLATE_THICKNESS_M / 2 + 2 * HANDLE_HALF[2]


def bracket_layout(scene: SceneKind, tolerance_mm: float) -> BracketLayout:
    """Layout for ``scene`` with the given diametral clearance [mm]."""
    if scene == "bimanual":
        return BracketLayout(
            scene=scene,
            tolerance_mm=tolerance_mm,
            hole_x=(-0.15, -0.05, 0.05, 0.15),
            half_length_m=0.3,
            handle_x=(-0.26, 0.26),
            mass_kg=0.6,
            fixture_xy=(0.0, -0.05),
            start_xy=(0.0, 0.3),
        )
    return BracketLayout(
        scene=scene,
        tolerance_mm=tolerance_mm,
        hole_x=(-0.07, 0.07),
        half_length_m=0.12,
        handle_x=(0.0,),
        mass_kg=0.25,
        fixture_xy=(-0.05, -0.2),
        start_xy=(-0.05, 0.15),
    )


def _box(body: mujoco.MjsBody, center: list[float], half: list[float], rgba: list[float]) -> None:
    geom = body.add_geom()
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.pos = center
    geom.size = half
    geom.rgba = rgba
    geom.contype = COLLIDE_BRACKET
    geom.conaffinity = COLLIDE_ENV | COLLIDE_GRIPPER
    geom.friction = [0.6, 0.005, 0.0001]
    geom.solref = list(CONTACT_SOLREF)
    geom.solimp = list(CONTACT_SOLIMP)


def add_bracket(spec: mujoco.MjSpec, layout: BracketLayout) -> None:
    """Add the free-floating body ``bracket`` (plate framed around holes + handles)."""
    body = spec.worldbody.add_body()
    body.name = "bracket"
    body.pos = [*layout.start_xy, PLATE_THICKNESS_M / 2]
    body.add_freejoint().name = "bracket"
    s = layout.hole_side_m
    t2 = PLATE_THICKNESS_M / 2
    L = layout.half_length_m
    w2 = PLATE_WIDTH_M / 2
    plate = [0.75, 0.75, 0.78, 1.0]
    grommet = [0.1, 0.1, 0.1, 1.0]
    # Two long strips beside the holes.
    strip = (w2 - s / 2) / 2
    for sign in (1, -1):
        _box(body, [0, sign * (s / 2 + strip), 0], [L, strip, t2], plate)
    # Cross pieces between and outside the holes along x; their underside sits 1 mm above the
    # strips' so only the two strips rest on the fixture (8 contacts instead of 28).
    edges = [-L] + [e for x in layout.hole_x for e in (x - s / 2, x + s / 2)] + [L]
    lift = 0.0005
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        _box(body, [(a + b) / 2, 0, lift], [(b - a) / 2, s / 2, t2 - lift], plate)
    # Grommet rims (visual, sitting flush on the strips around each hole).
    for x in layout.hole_x:
        rim = body.add_geom()
        rim.type = mujoco.mjtGeom.mjGEOM_BOX
        rim.pos = [x, 0, t2 + 0.0005]
        rim.size = [s / 2 + 0.004, s / 2 + 0.004, 0.0005]
        rim.rgba = grommet
        rim.contype = 0
        rim.conaffinity = 0
        rim.mass = 0.0
    for x in layout.handle_x:
        _box(body, [x, 0, t2 + HANDLE_HALF[2]], list(HANDLE_HALF), [0.55, 0.6, 0.7, 1.0])
    total = sum(g.size[0] * g.size[1] * g.size[2] for g in body.geoms if g.contype)
    for g in body.geoms:
        if g.contype:
            g.mass = layout.mass_kg * g.size[0] * g.size[1] * g.size[2] / total


def add_fixture(spec: mujoco.MjSpec, layout: BracketLayout) -> None:
    """Add the fixture block, the pegs and the (initially hidden) obstruction mocap body."""
    x0, y0 = layout.fixture_xy
    fixture = spec.worldbody.add_body()
    fixture.name = "fixture"
    fixture.pos = [x0, y0, 0]
    block = fixture.add_geom()
    block.type = mujoco.mjtGeom.mjGEOM_BOX
    block.size = [layout.half_length_m - 0.03, 0.06, FIXTURE_HEIGHT_M / 2]
    block.pos = [0, 0, FIXTURE_HEIGHT_M / 2]
    block.rgba = [0.45, 0.35, 0.25, 1]
    block.contype = COLLIDE_ENV
    block.conaffinity = 0
    block.solref = list(CONTACT_SOLREF)
    block.solimp = list(CONTACT_SOLIMP)
    for i, x in enumerate(layout.hole_x):
        peg = fixture.add_geom()
        peg.name = f"peg{i}"
        peg.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        peg.fromto = [x, 0, FIXTURE_HEIGHT_M, x, 0, FIXTURE_HEIGHT_M + PEG_HEIGHT_M]
        peg.size = [PEG_RADIUS_M, 0, 0]
        peg.rgba = [0.8, 0.7, 0.2, 1]
        peg.contype = COLLIDE_ENV
        peg.conaffinity = 0
        peg.friction = [0.3, 0.005, 0.0001]
        peg.solref = list(CONTACT_SOLREF)
        peg.solimp = list(CONTACT_SOLIMP)
    obstruction = spec.worldbody.add_body()
    obstruction.name = "obstruction"
    obstruction.mocap = True
    obstruction.pos = list(obstruction_hidden_pos(layout))
    geom = obstruction.add_geom()
    geom.name = "obstruction"
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = list(obstruction_half_size(layout))
    geom.rgba = [0.85, 0.1, 0.1, 1]
    geom.contype = COLLIDE_ENV
    geom.conaffinity = 0
    geom.solref = list(CONTACT_SOLREF)
    geom.solimp = list(CONTACT_SOLIMP)


OBSTRUCTION_PARK_DEPTH_M = 50.0
"""How far below its active pose the disabled obstruction is parked [m]."""
OBSTRUCTION_ABOVE_PEGS_M = 0.015
"""Height of the enabled obstruction's top above the peg tips [m]: a descending bracket rests on
it with its grommets this far above the pegs, below the approach (≥ 2.5 cm above the tips)."""
OBSTRUCTION_GAP_M = 0.001
"""Gap left under the plate when the block is enabled beneath a bracket already lower [m]."""


def obstruction_half_size(layout: BracketLayout) -> np.ndarray:
    """Half sizes (3,) [m] of the obstruction block: a post between the two middle pegs.

    It spans the gap between the middle pegs less 6 mm a side, is wider than the plate (so both
    long strips rest on it) and stands from the fixture top to ``OBSTRUCTION_ABOVE_PEGS_M``
    above the peg tips.
    """
    i = len(layout.hole_x) // 2
    gap = layout.hole_x[i] - layout.hole_x[i - 1] - 2 * PEG_RADIUS_M
    top = layout.peg_tip_z_m + OBSTRUCTION_ABOVE_PEGS_M
    return np.array([gap / 2 - 0.006, 0.045, (top - FIXTURE_HEIGHT_M) / 2])


def obstruction_active_pos(layout: BracketLayout, bracket: np.ndarray | None = None) -> np.ndarray:
    """World position (3,) [m] of the enabled obstruction block's centre.

    Nominally it stands on the fixture between the two middle pegs, its top
    ``OBSTRUCTION_ABOVE_PEGS_M`` above the peg tips. Given the bracket pose ``bracket`` (7,), a
    block enabled under a plate that already hangs lower than that rises only to
    ``OBSTRUCTION_GAP_M`` below the plate (sinking into the fixture, which it does not collide
    with): it stalls the bracket where it is and never appears inside it.
    """
    i = len(layout.hole_x) // 2
    x0, y0 = layout.fixture_xy
    h = obstruction_half_size(layout)
    c = np.array([x0 + (layout.hole_x[i - 1] + layout.hole_x[i]) / 2, y0, FIXTURE_HEIGHT_M + h[2]])
    if bracket is not None:
        top = _plate_bottom_over(layout, np.asarray(bracket, dtype=float), c, h)
        if top is not None and top - OBSTRUCTION_GAP_M < c[2] + h[2]:
            c[2] = top - OBSTRUCTION_GAP_M - h[2]
    return c


def _plate_bottom_over(
    layout: BracketLayout, T_wb: np.ndarray, c: np.ndarray, h: np.ndarray
) -> float | None:
    """Lowest world z [m] of the plate's bottom plane over the block top (centre ``c``, half
    sizes ``h``), or None when the plate does not overlap the block in plan view."""
    R = quat_to_mat(T_wb[3:])
    local = R.T @ (c - T_wb[:3])  # block centre in the bracket frame
    reach = np.hypot(h[0], h[1])  # any block yaw relative to the plate
    if abs(local[0]) > layout.half_length_m + reach or abs(local[1]) > PLATE_WIDTH_M / 2 + reach:
        return None
    n = R[:, 2]
    if n[2] < 0.5:  # plate tilted past 60°: no meaningful "below"
        return None
    p0 = T_wb[:3] - n * PLATE_THICKNESS_M / 2
    corners = c[:2] + np.array([[sx * h[0], sy * h[1]] for sx in (-1, 1) for sy in (-1, 1)])
    z = p0[2] - ((corners - p0[:2]) @ n[:2]) / n[2]
    return float(z.min())


def obstruction_hidden_pos(layout: BracketLayout) -> np.ndarray:
    """World position of the obstruction block when disabled: 50 m below the fixture.

    Far out of reach and out of sight of the 3D view (1 m below it showed under the table).
    """
    pos: np.ndarray = obstruction_active_pos(layout) + np.array(
        [0.0, 0.0, -OBSTRUCTION_PARK_DEPTH_M]
    )
    return pos


SEAT_SLACK_M = 0.006
"""A grommet is seated when the plate bottom is within this of the fixture top [m]."""


def grommet_offsets(layout: BracketLayout, T_wb: np.ndarray) -> np.ndarray:
    """Per grommet [dx, dy] from its peg and plate-bottom height above the fixture [m].

    ``T_wb`` is the bracket pose (7,); returns shape (n_holes, 3).
    """
    R = quat_to_mat(T_wb[3:])
    holes_b = np.zeros((len(layout.hole_x), 3))
    holes_b[:, 0] = layout.hole_x
    holes_b[:, 2] = -PLATE_THICKNESS_M / 2
    holes_w = T_wb[:3] + holes_b @ R.T
    return np.column_stack((holes_w[:, :2] - layout.peg_xy, holes_w[:, 2] - FIXTURE_HEIGHT_M))


def all_seated(layout: BracketLayout, T_wb: np.ndarray) -> bool:
    """Every grommet on its peg (within the hole) and down to seat depth."""
    off = grommet_offsets(layout, T_wb)
    half = layout.hole_side_m / 2 + 1e-3
    return bool(np.all(np.abs(off[:, :2]) < half) and np.all(off[:, 2] < SEAT_SLACK_M))


def start_pose(layout: BracketLayout, margin_m: float, seed: int) -> np.ndarray:
    """Bracket pose on the table, xy uniformly within ±``margin_m`` of nominal, shape (7,)."""
    rng = np.random.default_rng(seed)
    xy = np.asarray(layout.start_xy) + rng.uniform(-margin_m, margin_m, size=2)
    return np.array([xy[0], xy[1], PLATE_THICKNESS_M / 2, 1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True, kw_only=True)
class Push:
    """A constant world-frame force on one body during [t_start, t_end)."""

    body: int
    """Body id pushed."""
    force_w: np.ndarray
    """Force, shape (3,) [N]."""
    t_start: float
    """Start time [s]."""
    t_end: float
    """End time [s]."""


class ExternalForces:
    """Disturbance pushes and the kinesthetic user wrench, written to ``xfrc_applied``.

    ``bodies`` are all body ids that may be pushed (bracket and palms); ``bracket_body`` gets
    the user wrench, given about the bracket frame origin and moved to its centre of mass.
    """

    def __init__(self, data: mujoco.MjData, *, bodies: np.ndarray, bracket_body: int) -> None:
        self.data = data
        self.bodies = np.asarray(bodies)
        self.bracket_body = bracket_body
        self.pushes: list[Push] = []
        self.user_wrench_w = np.zeros(6)
        """User wrench at the bracket frame origin, world frame, shape (6,) [N, N m] (written in
        place: the world's observation reads this array)."""
        self.active = False
        """Whether ``apply`` has anything to write (checked every tick)."""

    def clear(self) -> None:
        """Drop all pushes and the user wrench, zero the applied forces."""
        self.pushes.clear()
        self.user_wrench_w[:] = 0.0
        self.data.xfrc_applied[:] = 0.0
        self.active = False

    def apply(self, *, user: bool) -> None:
        """Write the forces active now (the user wrench only if ``user``); prune old pushes."""
        d = self.data
        xfrc = d.xfrc_applied
        xfrc[self.bodies] = 0.0
        t = d.time
        active = False
        f = self.user_wrench_w
        if user and np.any(f):
            b = self.bracket_body
            r = d.xpos[b] - d.xipos[b]  # frame origin relative to the centre of mass
            xfrc[b, :3] += f[:3]
            xfrc[b, 3:] += f[3:] + np.cross(r, f[:3])
            active = True
        if self.pushes:
            self.pushes = [p for p in self.pushes if p.t_end > t]
            for p in self.pushes:
                if p.t_start <= t:
                    xfrc[p.body, :3] += p.force_w
                active = True
        self.active = active
