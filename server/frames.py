"""Telemetry frames and command validation shared by the session and the web layers."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Real
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from server.errors import ConflictError, ForbiddenError, InvalidInputError
from sim.vocabulary import PUSH_DIRECTIONS, PUSH_TARGETS, PUSH_TRIGGERS, Modality

if TYPE_CHECKING:
    from sim.observation import Observation
    from sim.recorder import Recorder
    from sim.world import World

ClientMode = Literal["idle", Modality]
"""Modes a driving client may select; ``policy``/``scripted`` are entered through runs/scripts."""
CLIENT_MODES: tuple[str, ...] = get_args(ClientMode)


class InvalidCommandError(InvalidInputError):
    """A command was malformed: the message says what was expected and what was got."""


class SessionStateError(ConflictError):
    """An action does not fit the session's state (e.g. stop recording while not recording)."""


class NotDriverError(ForbiddenError):
    """A client that does not hold the driver lock tried to drive."""


@dataclass(frozen=True)
class Frame:
    """One immutable telemetry snapshot published by the sim thread."""

    t: float  # sim time [s]
    mode: str
    driver: str | None
    recording: bool
    n_samples: int  # samples in the recording so far
    rec_duration: float  # [s]
    phase_mean: float | None  # policy phase estimate, None without a phase-aware run
    phase_var: float | None
    rtf: float  # real-time factor over the last ~1 s
    last_reset_reason: str | None
    wrench: np.ndarray  # (n_arms, 6) world frame [N, N m]
    tcp: np.ndarray  # (n_arms, 7)
    bracket: np.ndarray  # (7,)
    xpos: np.ndarray  # (nbody, 3) for rendering
    xquat: np.ndarray  # (nbody, 4)
    # Extensions (added, not in the original contract):
    seq: int = 0  # publish counter, increases by one per frame
    grasped: bool = False
    inserted: bool = False  # all grommets seated
    success: bool = False  # inserted and released
    run_id: int | None = None  # catalogue id of the running policy run
    last_error: str | None = None  # last server-side problem (e.g. a policy that raised)
    twist_cmd: np.ndarray | None = None  # (6,) twist the world is applying [m/s, rad/s]
    pushing: bool = False  # a disturbance push is acting now
    obstruction: bool = False  # the obstruction block is in place
    rec_notice: str | None = None  # how the last recording stopped by itself (server.autostop)
    alignment: dict[str, float | bool] | None = None  # bracket-to-peg offset (sim.alignment)
    push_armed: bool = False  # a push waits for the bracket over the pegs (server.armed_push)
    phase_ref: float | None = None  # phase the policy's control was read at (learning.pacer)

    def to_json(self) -> dict[str, object]:
        """Everything but ``xpos``/``xquat`` as plain JSON values (NaN → None)."""
        return {
            "seq": self.seq,
            "t": _num(self.t),
            "mode": self.mode,
            "driver": self.driver,
            "recording": self.recording,
            "n_samples": self.n_samples,
            "rec_duration": _num(self.rec_duration),
            "phase_mean": _num(self.phase_mean),
            "phase_var": _num(self.phase_var),
            "phase_ref": _num(self.phase_ref),
            "rtf": _num(self.rtf),
            "last_reset_reason": self.last_reset_reason,
            "wrench": _list(self.wrench),
            "tcp": _list(self.tcp),
            "bracket": _list(self.bracket),
            "grasped": self.grasped,
            "inserted": self.inserted,
            "success": self.success,
            "run_id": self.run_id,
            "last_error": self.last_error,
            "twist_cmd": None if self.twist_cmd is None else _list(self.twist_cmd),
            "pushing": self.pushing,
            "obstruction": self.obstruction,
            "rec_notice": self.rec_notice,
            "alignment": self.alignment,
            "push_armed": self.push_armed,
        }


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _list(a: np.ndarray) -> list[object]:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan).round(6).tolist() if a.size else []


def finite_vector(
    value: object, *, length: int, name: str, max_abs: float | None = None
) -> np.ndarray:
    """Return ``value`` as a finite float vector of ``length`` or raise ``InvalidCommandError``."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise InvalidCommandError(
            f"{name} must be a list of {length} numbers, got {type(value).__name__}"
        )
    if len(value) != length:
        raise InvalidCommandError(f"{name} must have {length} numbers, got {len(value)}")
    bad = [v for v in value if isinstance(v, bool | np.bool_) or not isinstance(v, Real)]
    if bad:  # no "1" → 1.0 nor true → 1.0: a client sending those has a bug worth hearing of
        raise InvalidCommandError(f"{name} must contain only numbers, got {bad[0]!r}")
    try:
        arr = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidCommandError(f"{name} must contain only numbers ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise InvalidCommandError(f"{name} must be finite, got {arr.tolist()}")
    if max_abs is not None and float(np.max(np.abs(arr))) > max_abs:
        raise InvalidCommandError(
            f"{name} entries must be within ±{max_abs}, got max |x| = {float(np.max(np.abs(arr)))}"
        )
    return arr


def validate_twist(value: object, *, max_linear: float, max_angular: float) -> np.ndarray:
    """(6,) twist [m/s, rad/s]: finite, linear norm <= max_linear, angular norm <= max_angular."""
    v = finite_vector(value, length=6, name="twist")
    lin, ang = float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))
    if lin > max_linear:
        raise InvalidCommandError(f"twist linear speed must be <= {max_linear} m/s, got {lin:.4g}")
    if ang > max_angular:
        raise InvalidCommandError(
            f"twist angular speed must be <= {max_angular} rad/s, got {ang:.4g}"
        )
    return v


def validate_pose(value: object, *, max_abs_m: float = 5.0) -> np.ndarray:
    """(7,) pose [x, y, z, qw, qx, qy, qz]: finite, position within ±max_abs_m, quaternion unit."""
    p = finite_vector(value, length=7, name="pose")
    if float(np.max(np.abs(p[:3]))) > max_abs_m:
        raise InvalidCommandError(f"pose position must be within ±{max_abs_m} m, got {p[:3]}")
    n = float(np.linalg.norm(p[3:]))
    if not 0.5 < n < 1.5:
        raise InvalidCommandError(f"pose quaternion must be (near) unit length, got norm {n:.4g}")
    p[3:] /= n
    return p


def validate_mode(value: object) -> ClientMode:
    """A mode a client may select, else ``InvalidCommandError`` listing the allowed ones."""
    if not isinstance(value, str) or value not in CLIENT_MODES:
        raise InvalidCommandError(f"mode must be one of {list(CLIENT_MODES)}, got {value!r}")
    return value  # type: ignore[return-value]


def validate_push(
    target: object,
    force_n: float,
    duration_s: float,
    *,
    max_n: float,
    max_s: float,
    direction: object = "backwards",
    trigger: object = "time",
) -> None:
    """A push on a known target, in a known direction, with a known trigger, with force in
    [0, max_n] N for (0, max_s] s."""
    if target not in PUSH_TARGETS:
        raise InvalidCommandError(f"target must be one of {list(PUSH_TARGETS)}, got {target!r}")
    if direction not in PUSH_DIRECTIONS:
        raise InvalidCommandError(
            f"direction must be one of {list(PUSH_DIRECTIONS)}, got {direction!r}"
        )
    if trigger not in PUSH_TRIGGERS:
        raise InvalidCommandError(f"trigger must be one of {list(PUSH_TRIGGERS)}, got {trigger!r}")
    if not (math.isfinite(force_n) and 0.0 <= force_n <= max_n):
        raise InvalidCommandError(f"force_n must be in [0, {max_n}] N, got {force_n}")
    if not (math.isfinite(duration_s) and 0.0 < duration_s <= max_s):
        raise InvalidCommandError(f"duration_s must be in (0, {max_s}] s, got {duration_s}")


def build_frame(
    world: World,
    *,
    seq: int,
    driver: str | None,
    recorder: Recorder,
    phase: tuple[float | None, float | None],
    phase_ref: float | None = None,
    run_id: int | None,
    rtf: float,
    last_reset_reason: str | None,
    last_error: str | None,
    rec_notice: str | None = None,
    push_armed: bool = False,
) -> Frame:
    """Snapshot ``world`` (call under the world lock) into an immutable ``Frame``."""
    obs = world.observe()
    inserted = bool(world.inserted())
    recording = bool(recorder.recording)
    return Frame(
        t=float(obs.t),
        mode=str(obs.mode),
        driver=driver,
        recording=recording,
        n_samples=recorder.n_samples if recording else 0,
        rec_duration=recorder.duration if recording else 0.0,
        phase_mean=phase[0],
        phase_var=phase[1],
        phase_ref=phase_ref,
        rtf=rtf,
        last_reset_reason=last_reset_reason,
        wrench=_wrench_world(obs),
        tcp=np.array(obs.tcp, dtype=float),
        bracket=np.array(obs.bracket, dtype=float),
        xpos=world.data.xpos.copy(),
        xquat=world.data.xquat.copy(),
        seq=seq,
        grasped=bool(obs.grasped),
        inserted=inserted,
        success=inserted and bool(world.success()),
        run_id=run_id,
        last_error=last_error,
        twist_cmd=np.array(obs.twist_cmd, dtype=float),
        pushing=_pushing(world, float(obs.t)),
        obstruction=bool(getattr(world, "obstruction", False)),
        rec_notice=rec_notice,
        alignment=_alignment(world, obs.bracket),
        push_armed=push_armed,
    )


def _alignment(world: World, T_wb: np.ndarray) -> dict[str, float | bool] | None:
    """The bracket-to-peg readout of a world with a bracket layout (None for stand-ins)."""
    layout = getattr(getattr(world, "scene", None), "layout", None)
    if layout is None or np.shape(T_wb) != (7,) or not np.all(np.isfinite(T_wb)):
        return None
    from sim.alignment import alignment

    return alignment(layout, np.asarray(T_wb, dtype=float)).to_json()


def _pushing(world: World, t: float) -> bool:
    """Whether a push of ``world.forces`` (if it has any) acts at sim time ``t`` [s]."""
    forces = getattr(world, "forces", None)
    pushes = getattr(forces, "pushes", ())
    return any(p.t_start <= t < p.t_end for p in pushes)


def _wrench_world(obs: Observation) -> np.ndarray:
    """(n_arms, 6) world-frame wrench; the world provides it as ``wrench_w``."""
    wrench_w = getattr(obs, "wrench_w", None)
    if wrench_w is not None and np.shape(wrench_w) == np.shape(obs.wrench):
        return np.array(wrench_w, dtype=float)
    from server.simloop import wrench_to_world

    return wrench_to_world(obs.wrench, obs.tcp)
