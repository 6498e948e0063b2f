"""Disturbances of a run: horizontal pushes and the temporary obstruction, in one place.

The direction rule is the paper's push ("backwards" along the approach, the robot then looks as
if at an earlier phase): from the peg fixture towards the bracket *where it is when the push
starts*. ``bimanual eval`` (through ``learning.episode``), the app's push button and the app's
scheduled runs all use :func:`push_force_w`; :class:`DisturbanceSchedule` starts the pushes and
toggles the obstruction of a :class:`Disturbances` plan at times relative to a run's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.bracket import FIXTURE_HEIGHT_M, BracketLayout, grommet_offsets
from sim.errors import SimError
from sim.vocabulary import PUSH_DIRECTIONS, PUSH_TRIGGERS, PushDirection, PushTarget, PushTrigger

if TYPE_CHECKING:
    from sim.world import World

BACKWARDS_MIN_DIST_M = 0.02
"""Closer than this to the fixture centre (plan view), "backwards" is the layout's direction [m]."""
OVER_PEGS_XY_M = 0.01
"""``over_pegs``: every grommet within this of its peg's axis in plan view [m]."""
OVER_PEGS_HEIGHT_M = 0.005
"""``over_pegs``: the plate's bottom at most this far above the peg tips [m]: below where operators
hover to align (1-3 cm, ``sim.operator_params``), so the push meets the descent itself."""


class DisturbanceError(SimError, ValueError):
    """A disturbance was specified with an unknown direction, a bad window or magnitude."""


def backwards_xy(layout: BracketLayout, bracket_xy: np.ndarray) -> np.ndarray:
    """Unit direction (2,) "backwards along the approach" for a bracket at ``bracket_xy`` [m].

    From the peg fixture towards the bracket, i.e. against the remaining approach. Over the pegs
    (within ``BACKWARDS_MIN_DIST_M``), where that is undefined, the layout's fixture → start
    direction.
    """
    d = np.asarray(bracket_xy, dtype=float)[:2] - np.asarray(layout.fixture_xy, dtype=float)
    if not np.hypot(*d) >= BACKWARDS_MIN_DIST_M:
        d = np.asarray(layout.start_xy, dtype=float) - np.asarray(layout.fixture_xy, dtype=float)
    u: np.ndarray = d / np.hypot(*d)
    return u


def push_xy(
    layout: BracketLayout,
    bracket_xy: np.ndarray,
    direction: PushDirection,
    angle_rad: float | None = None,
) -> np.ndarray:
    """Unit horizontal push direction (2,) for a bracket at ``bracket_xy`` [m].

    ``direction`` (``sim.vocabulary.PushDirection``): ``backwards`` from the pegs towards the
    bracket (:func:`backwards_xy`), ``sideways`` that turned +90° about world z, ``random`` the
    direction ``angle_rad`` [rad] about world z (required for, and only used by, ``random``).
    """
    if direction == "random":
        if angle_rad is None or not math.isfinite(angle_rad):
            raise DisturbanceError(f"random push: expected a finite angle [rad], got {angle_rad}")
        return np.array([math.cos(angle_rad), math.sin(angle_rad)])
    if direction not in PUSH_DIRECTIONS:
        raise DisturbanceError(f"expected a push direction in {PUSH_DIRECTIONS}, got {direction!r}")
    u = backwards_xy(layout, bracket_xy)
    return u if direction == "backwards" else np.array([-u[1], u[0]])


def over_pegs(layout: BracketLayout, T_wb: np.ndarray) -> bool:
    """The bracket (pose (7,)) is aligned over the pegs and about to go onto them: every grommet
    within ``OVER_PEGS_XY_M`` of its peg in plan view, the plate bottom at most
    ``OVER_PEGS_HEIGHT_M`` above the peg tips (the moment a descent onto the pegs begins)."""
    off = grommet_offsets(layout, T_wb)  # (n_holes, 3): dx, dy, plate bottom above the fixture
    tip = layout.peg_tip_z_m - FIXTURE_HEIGHT_M  # the tips' height above the fixture, as off's
    return bool(
        np.all(np.hypot(off[:, 0], off[:, 1]) <= OVER_PEGS_XY_M)
        and np.all(off[:, 2] <= tip + OVER_PEGS_HEIGHT_M)
    )


def push_force_w(
    world: World, magnitude_n: float, direction: PushDirection, angle_rad: float | None = None
) -> np.ndarray:
    """World-frame horizontal force (3,) [N] of a push starting now on ``world``."""
    f = np.zeros(3)
    f[:2] = float(magnitude_n) * push_xy(
        world.scene.layout, world.bracket_pose()[:2], direction, angle_rad
    )
    return f


def start_push(
    world: World,
    target: PushTarget,
    *,
    magnitude_n: float,
    duration_s: float,
    direction: PushDirection,
    angle_rad: float | None = None,
) -> np.ndarray:
    """Push ``target`` from now for ``duration_s`` [s]; returns the force (3,) [N] applied."""
    f = push_force_w(world, magnitude_n, direction, angle_rad)
    world.add_push(target, f, world.time, world.time + float(duration_s))
    return f


@dataclass(frozen=True, kw_only=True)
class PushSpec:
    """A constant horizontal push during [t_start, t_end) [s] of a run (the paper's disturbance:
    4.5 to 7.5 s, magnitude drawn from N(1.75 N, variance 0.5 N²) by ``bimanual eval``), or with
    ``trigger="over_pegs"`` for t_end − t_start seconds from the first moment at or after t_start
    that the bracket is over the pegs (:func:`over_pegs`; never, if it does not get there)."""

    target: PushTarget = "ur5_gripper"
    """Body pushed."""
    magnitude_n: float = 1.75
    """Force magnitude [N]."""
    t_start: float = 4.5
    """Start [s] after the run begins."""
    t_end: float = 7.5
    """End [s] after the run begins."""
    direction: PushDirection = "backwards"
    """See :func:`push_xy`; evaluated when the push starts."""
    angle_rad: float | None = None
    """Direction about world z [rad] of a ``random`` push."""
    trigger: PushTrigger = "time"
    """``time``: start at t_start; ``over_pegs``: at the bracket's arrival over the pegs."""

    @property
    def duration_s(self) -> float:
        """How long the push lasts once started [s]."""
        return self.t_end - self.t_start

    def __post_init__(self) -> None:
        if self.trigger not in PUSH_TRIGGERS:
            raise DisturbanceError(
                f"push: expected a trigger in {PUSH_TRIGGERS}, got {self.trigger!r}"
            )
        if not (math.isfinite(self.magnitude_n) and self.magnitude_n >= 0):
            raise DisturbanceError(f"push: expected a magnitude >= 0 N, got {self.magnitude_n}")
        if not 0 <= self.t_start < self.t_end:
            raise DisturbanceError(
                f"push window: expected 0 <= start < end [s], got {self.t_start}, {self.t_end}"
            )
        if self.direction not in PUSH_DIRECTIONS:
            raise DisturbanceError(
                f"push: expected a direction in {PUSH_DIRECTIONS}, got {self.direction!r}"
            )
        if self.direction == "random" and self.angle_rad is None:
            raise DisturbanceError("random push: expected angle_rad [rad], got None")


@dataclass(frozen=True, kw_only=True)
class ObstructionSpec:
    """The obstruction block in the bracket's way during [t_on, t_off) [s] of a run."""

    t_on: float = 0.0
    """When the block appears [s] after the run begins."""
    t_off: float = 4.0
    """When it is removed [s] after the run begins."""

    def __post_init__(self) -> None:
        if not 0 <= self.t_on < self.t_off:
            raise DisturbanceError(
                f"obstruction window: expected 0 <= on < off [s], got {self.t_on}, {self.t_off}"
            )


@dataclass(frozen=True, kw_only=True)
class Disturbances:
    """What disturbs one run."""

    pushes: tuple[PushSpec, ...] = ()
    """Pushes, each started when its window begins."""
    obstruction: ObstructionSpec | None = None
    """Optional temporary obstruction."""


class DisturbanceSchedule:
    """Applies a :class:`Disturbances` plan to ``world`` for a run that began at ``t0`` [s].

    Call :meth:`update` with the run time before every policy step (its resolution is the
    policy step: a window opens at the first step at or after its start, to half a control tick)
    and :meth:`finish` when the run ends (removes an obstruction it placed).
    """

    def __init__(self, world: World, plan: Disturbances, *, t0: float) -> None:
        self.world = world
        self.plan = plan
        self.t0 = float(t0)
        self._eps = 0.5 * world.control_dt
        self._started = [False] * len(plan.pushes)
        self._obstructed = False
        self.forces_w: list[np.ndarray | None] = [None] * len(plan.pushes)
        """The force (3,) [N] of each push once started, else None."""
        self.started_t: list[float | None] = [None] * len(plan.pushes)
        """Run time [s] at which each push started, else None."""

    def update(self, t: float) -> None:
        """Start due pushes and set the obstruction for run time ``t`` [s]."""
        w, eps = self.world, self._eps
        for i, p in enumerate(self.plan.pushes):
            if self._started[i] or t + eps < p.t_start:
                continue
            if p.trigger == "time":
                self._started[i] = True
                if t + eps < p.t_end:
                    self._start(i, p, t, end_w=self.t0 + p.t_end)
            elif over_pegs(w.scene.layout, w.bracket_pose()):
                self._started[i] = True
                self._start(i, p, t, end_w=w.time + p.duration_s)
        ob = self.plan.obstruction
        if ob is not None:
            want = ob.t_on <= t + eps < ob.t_off
            if want != self._obstructed:
                w.set_obstruction(want)
                self._obstructed = want

    def _start(self, i: int, p: PushSpec, t: float, *, end_w: float) -> None:
        w = self.world
        f = push_force_w(w, p.magnitude_n, p.direction, p.angle_rad)
        w.add_push(p.target, f, w.time, end_w)
        self.forces_w[i], self.started_t[i] = f, t

    def finish(self) -> None:
        """Remove an obstruction this schedule placed."""
        if self._obstructed:
            self.world.set_obstruction(False)
            self._obstructed = False
