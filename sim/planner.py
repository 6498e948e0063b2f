"""Waypoint pick-up planner and the scripted (Bézier) approach + insertion.

Pick-up (not learned): descend onto the handles, close the fingers, engage the grasp, lift the
bracket straight up to the approach start pose. Scripted demo (what the policy learns): a cubic
Bézier path for the bracket reference from the approach start to above the pegs, with randomised
inner control points that alter the curvature (paper, "Data Collection"), and a straight descent
to seat depth that starts while the approach finishes (by default the approach ends at 85 % of
the time, the descent starts at 70 %), then release and the grippers backing off. Both motions
are time-scaled with the minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵. One motion after the
other (0.7 / 0.7) leaves the bracket dwelling above the pegs: there the joints carry no phase
information, and a closed-loop EnBIP both stalled there and misread a push (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from sim.bracket import PLATE_THICKNESS_M
from sim.errors import SimError
from sim.grasp import grasp_tcp_poses

if TYPE_CHECKING:
    from sim.world import World

TickCallback = Callable[["World"], None]

APPROACH_LIFT_M = 0.12
"""Height of the bracket frame above its table pose at the approach start [m]."""


class PlannerError(SimError, RuntimeError):
    """A planned motion could not be executed (e.g. the grasp did not close)."""


@dataclass(frozen=True, kw_only=True)
class InsertionTiming:
    """Time split of a scripted insertion of total ``duration_s``.

    The descent may start before the approach ends (``overlap`` > 0): the bracket then lowers
    while its sideways motion finishes, as a person moves, instead of stopping above the pegs.
    """

    approach: float
    """Bézier approach to above the pegs [s]."""
    descent: float
    """Straight descent to seat depth [s]."""
    overlap: float = 0.0
    """How long before the end of the approach the descent starts [s] (0: one after the other)."""
    hold: float = 0.3
    """Pause at seat depth before release [s]."""
    release: float = 0.4
    """Fingers opening [s]."""
    retreat: float = 0.4
    """Grippers backing off upwards [s]."""

    @property
    def active(self) -> float:
        """Approach + descent time, the span over which the phase runs 0 → 1 [s]."""
        return self.approach + self.descent - self.overlap

    @classmethod
    def for_duration(
        cls, duration_s: float, *, approach_end: float = 0.85, descent_start: float = 0.7
    ) -> InsertionTiming:
        """Split ``duration_s`` [s]: 1.1 s for hold/release/retreat; of the rest, the approach
        ends at ``approach_end`` and the descent starts at ``descent_start`` (fractions)."""
        if not duration_s >= 3.0:
            raise PlannerError(f"expected duration_s >= 3 s, got {duration_s}")
        if not 0.0 < descent_start <= approach_end < 1.0:
            raise PlannerError(
                "expected 0 < descent_start <= approach_end < 1, "
                f"got descent_start={descent_start}, approach_end={approach_end}"
            )
        active = duration_s - 1.1
        return cls(
            approach=approach_end * active,
            descent=(1.0 - descent_start) * active,
            overlap=(approach_end - descent_start) * active,
        )


def min_jerk(tau: np.ndarray | float) -> np.ndarray:
    """Minimum-jerk time scaling of τ ∈ [0, 1] (clipped), same shape (the floating-point
    operations of ``_min_jerk1``, so a path computed at once equals one computed tick by tick)."""
    t = np.clip(tau, 0.0, 1.0)
    s: np.ndarray = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
    return s


def _min_jerk1(tau: float) -> float:
    """``min_jerk`` for one float (no NumPy overhead in per-tick code)."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


def bezier_coefficients(P: np.ndarray) -> np.ndarray:
    """Power-basis coefficients C (4, 3) with bezier(P, s) = C₀ + s C₁ + s² C₂ + s³ C₃."""
    return np.stack(
        (P[0], 3 * (P[1] - P[0]), 3 * (P[2] - 2 * P[1] + P[0]), P[3] - 3 * P[2] + 3 * P[1] - P[0])
    )


def bezier(P: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Cubic Bézier through control points ``P`` (4, 3) at s ∈ [0, 1], shape (..., 3)."""
    s = np.asarray(s, dtype=float)[..., None]
    u = 1.0 - s
    points: np.ndarray = u**3 * P[0] + 3 * u * u * s * P[1] + 3 * u * s * s * P[2] + s**3 * P[3]
    return points


def _run(
    world: World,
    seconds: float,
    before: Callable[[float], None] | None = None,
    on_tick: TickCallback | None = None,
) -> None:
    n = max(1, round(seconds / world.control_dt))
    for k in range(n):
        if before is not None:
            before((k + 1) / n)
        world.step(1)
        if on_tick is not None:
            on_tick(world)


def _follow(
    world: World,
    refs: np.ndarray,
    phase: np.ndarray | None = None,
    on_tick: TickCallback | None = None,
) -> None:
    """One control tick per reference row: the admittance references (N, n_arms, 7) set (and
    ``world.phase_gt`` to ``phase`` (N,) if given) before each tick."""
    ref = world.admittance.ref
    phases = [None] * len(refs) if phase is None else phase.tolist()
    for T, tau in zip(refs, phases, strict=True):
        if tau is not None:
            world.phase_gt = tau
        ref[:] = T
        world.step(1)
        if on_tick is not None:
            on_tick(world)


def _ticks(world: World, seconds: float) -> np.ndarray:
    """τ = (k + 1) / n of the n control ticks in ``seconds`` (as ``_run`` passes it), (n,)."""
    n = max(1, round(seconds / world.control_dt))
    tau: np.ndarray = np.arange(1, n + 1) / n
    return tau


def approach_start_pose(world: World) -> np.ndarray:
    """Bracket pose where the pick-up ends: straight above the bracket's table pose, (7,)."""
    T = world.bracket_pose()
    T[2] = PLATE_THICKNESS_M / 2 + APPROACH_LIFT_M
    T[3:] = [1.0, 0.0, 0.0, 0.0]
    return T


def pick_up(
    world: World,
    *,
    descend_s: float = 0.3,
    close_s: float = 0.25,
    lift_s: float = 0.6,
    settle_s: float = 0.15,
) -> None:
    """Grasp the bracket on the table and lift it to the approach start (≈1.3 s sim time)."""
    world.set_mode("scripted")
    T0 = world.admittance.ref.copy()
    T1 = grasp_tcp_poses(world.scene.layout, world.bracket_pose())

    def descend(tau: float) -> None:
        s = _min_jerk1(tau)
        T = T0.copy()
        T[:, :3] = (1 - s) * T0[:, :3] + s * T1[:, :3]
        T[:, 3:] = T1[:, 3:]
        world.set_references(T)

    _run(world, descend_s, descend)
    _run(world, 0.05)
    world.grippers.close()
    n_close = max(1, round(close_s / world.control_dt))
    for _ in range(n_close):
        world.step(1)
        if world.grippers.gripping():
            break
    world.grasp()
    B0 = world.bracket_pose()
    B1 = approach_start_pose(world)

    def lift(tau: float) -> None:
        s = _min_jerk1(tau)
        T = B1.copy()
        T[:3] = (1 - s) * B0[:3] + s * B1[:3]
        world.set_bracket_reference(T)

    _run(world, lift_s, lift)
    _run(world, settle_s)


_planner_pick_up = pick_up  # ``reset_world``'s flag of the same name shadows it


def reset_world(world: World, seed: int | None = None, *, pick_up: bool = True) -> None:
    """``world.reset(seed)``, with ``pick_up`` followed by this planner's :func:`pick_up`.

    The caller (not the world) decides the world starts grasped and lifted at the approach
    start, mode ``idle``; without ``pick_up`` the bracket stays on the table.
    """
    world.reset(seed, pick_up=_planner_pick_up if pick_up else None)


def insertion_path(
    world: World, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bézier control points (4, 3), above-peg point (3,) and seat point (3,) for the bracket.

    The inner control points are randomised (±4 cm sideways, 2–8 cm up) to vary the curvature.
    """
    L = world.scene.layout
    P0 = world.bracket_reference()[:3]
    above = np.array([*L.fixture_xy, L.peg_tip_z_m + PLATE_THICKNESS_M / 2 + 0.025])
    seat = np.array([*L.fixture_xy, L.seated_z_m - 0.004])
    P1 = (
        P0 + (above - P0) * 0.33 + np.array([*rng.uniform(-0.04, 0.04, 2), rng.uniform(0.02, 0.08)])
    )
    P2 = above + np.array([*rng.uniform(-0.03, 0.03, 2), rng.uniform(0.01, 0.05)])
    return np.stack((P0, P1, P2, above)), above, seat


def scripted_insertion(
    world: World,
    rng: np.random.Generator,
    *,
    duration_s: float = 9.0,
    timing: InsertionTiming | None = None,
    on_tick: TickCallback | None = None,
) -> bool:
    """Run the scripted approach + insertion + release from the post-pick-up pose.

    ``timing`` overrides the default split of ``duration_s``. Calls ``on_tick(world)`` after
    every control tick; sets ``world.phase_gt`` (0 → 1 over the approach + descent, 1
    afterwards). Returns ``world.success()`` at the end (False if the world reset itself on
    the way).
    """
    timing = timing or InsertionTiming.for_duration(duration_s)
    reset_seen: list[str] = []
    world.on_reset.append(reset_seen.append)
    try:
        world.set_mode("scripted")
        P, above, seat = insertion_path(world, rng)
        t_a, t_d0, t_d = timing.approach, timing.approach - timing.overlap, timing.descent
        # The whole reference path at once (the per-tick maths as arrays, same operations):
        # Bézier to above the pegs (Horner form) plus the straight drop to seat depth.
        tau = _ticks(world, timing.active)
        t = tau * timing.active
        s = min_jerk(t / t_a)[:, None]
        d = min_jerk((t - t_d0) / t_d)[:, None]
        C = bezier_coefficients(P)
        p_wb = C[0] + s * (C[1] + s * (C[2] + s * C[3])) + d * (seat - above)
        T_ref = world.bracket_reference()
        T_ref[3:] = [1.0, 0.0, 0.0, 0.0]  # level bracket, no yaw
        world.set_bracket_reference(T_ref)
        _follow(world, world.bracket_ref.path(p_wb), tau, on_tick)
        T_ref[:3] = p_wb[-1]
        world.set_bracket_reference(T_ref)  # the bracket reference where the path ended
        world.phase_gt = 1.0
        _run(world, timing.hold, None, on_tick)
        world.release()
        _run(world, timing.release, None, on_tick)
        T0 = world.admittance.ref.copy()
        for q in T0[:, 3:]:
            mujoco.mju_normalize4(q)  # as ``World.set_references`` takes them
        lift = 0.05 * min_jerk(_ticks(world, timing.retreat))  # grippers back off upwards [m]
        retreat = np.repeat(T0[None], len(lift), axis=0)
        retreat[:, :, 2] += lift[:, None]
        _follow(world, retreat, None, on_tick)
        return (not reset_seen) and world.success()
    finally:
        world.on_reset.remove(reset_seen.append)
