"""Pydantic request/response models of the REST API (they make the OpenAPI schema precise)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from learning.kinds import ModelKind, ObserveGroup
from server.jobs import JobStatus
from sim.vocabulary import (
    START_MARGIN_M,
    TOLERANCE_MM,
    PushDirection,
    PushTarget,
    PushTrigger,
    SceneKind,
)

PUSH_CEILING_N = 50.0
"""Largest push force the request schema accepts [N] (``SessionConfig.max_push_n`` may be lower)."""
PUSH_CEILING_S = 5.0
"""Longest push the request schema accepts [s] (``SessionConfig.max_push_s`` may be lower)."""
CatalogId = Annotated[int, Field(ge=1, le=2**62, description="catalogue id")]
"""Bounded so that no id overflows SQLite's 64-bit INTEGER."""


class _Strict(BaseModel):
    """Request bodies: no unknown fields, no NaN/inf, and no coercion ("50" is not 50, false is
    not 0, 0 is not false; an integer is accepted where a number is)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class SpaceMouseHealth(BaseModel):
    available: bool = Field(description="a hardware 3Dconnexion SpaceMouse is being read")
    reason: str | None = Field(description="why not (module missing, no device, disconnected)")


class Health(BaseModel):
    status: Literal["ok"]
    sim_running: bool
    t: float = Field(description="sim time [s]")
    rtf: float = Field(description="real-time factor over the last ~1 s")
    scene: SceneKind
    ui: bool = Field(description="the 3D view is running (served under /viser/ only)")
    spacemouse: SpaceMouseHealth


class Scene(_Strict):
    scene: SceneKind = "bimanual"
    tolerance_mm: float | None = Field(
        default=None,
        ge=TOLERANCE_MM.lo,
        le=TOLERANCE_MM.hi,
        description="diametral clearance [mm]; null → default",
    )
    start_margin_m: float = Field(
        default=0.01, ge=START_MARGIN_M.lo, le=START_MARGIN_M.hi, description="start box [m]"
    )
    seed: int = Field(default=0, ge=0, le=2**31 - 1)


class ResetRequest(_Strict):
    seed: int | None = Field(default=None, ge=0, le=2**31 - 1)


class Demo(BaseModel):
    id: int
    created: float = Field(description="UNIX time [s]")
    operator: str | None
    scene: str
    tolerance_mm: float | None
    mode: str
    n_samples: int
    duration_s: float
    success: bool


class DemoPatch(_Strict):
    success: bool


class RecordingStart(_Strict):
    operator: str | None = Field(default=None, min_length=1, max_length=64, pattern=r"^[\w .@+-]+$")
    stop_on_success: bool = Field(
        default=False,
        description="Stop and save by itself once the bracket stays seated and released",
    )


class RecordingState(BaseModel):
    recording: bool
    n_samples: int
    rec_duration: float


class TrainRequest(_Strict):
    kind: ModelKind
    demo_ids: list[CatalogId] = Field(min_length=1, max_length=500)
    observe: list[ObserveGroup] = Field(min_length=1, max_length=3)


class JobRef(BaseModel):
    job_id: int


class JobState(BaseModel):
    job_id: int
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0)
    model_id: int | None = None
    error: str | None = None


class Model(BaseModel):
    id: int
    created: float
    kind: str
    observe: list[str]
    demo_ids: list[int]


class RunRequest(_Strict):
    model_id: CatalogId


class Run(BaseModel):
    id: int
    model_id: int
    started: float = Field(description="UNIX time [s]")
    stopped: float | None = Field(description="UNIX time [s]; null while running")
    outcome: str | None = Field(
        description="success | released_not_seated | timeout | stopped | error: … | reset: …"
    )
    success: bool | None = Field(default=None, description="null while running")
    duration_s: float | None = Field(default=None, description="policy time in the sim [s]")
    final_phase: float | None = Field(default=None, description="last phase estimate")


ReplaySpeed = Literal[0.25, 0.5, 1.0, 2.0, 4.0]  # type: ignore[valid-type]  # pydantic checks float literals; typing allows none


class ReplayLoad(_Strict):
    demo_id: CatalogId | None = Field(default=None, description="catalogue id of a demo")
    run_id: CatalogId | None = Field(
        default=None, description="or the catalogue id of a finished policy run"
    )

    @model_validator(mode="after")
    def _one_source(self) -> ReplayLoad:
        if (self.demo_id is None) == (self.run_id is None):
            raise ValueError("expected exactly one of demo_id and run_id")
        return self


class ReplayControl(_Strict):
    action: Literal["play", "pause", "seek", "live"] = Field(
        description="seek needs t; live leaves the replay"
    )
    t: float | None = Field(
        default=None, ge=0.0, le=1e6, description="seek target from the demo start [s]"
    )
    speed: ReplaySpeed | None = Field(default=None, description="playback speed factor")

    @model_validator(mode="after")
    def _seek_needs_t(self) -> ReplayControl:
        if self.action == "seek" and self.t is None:
            raise ValueError("action 'seek' needs t [s]")
        return self


class ReplayStatus(BaseModel):
    active: bool = Field(description="a demo is shown instead of the live scene")
    demo_id: int | None
    run_id: int | None = Field(default=None, description="the policy run shown, if one is")
    playing: bool
    t: float = Field(description="replay time from the demo start [s]")
    duration: float = Field(description="demo length [s]")
    speed: float


class PushRequest(_Strict):
    target: PushTarget
    force_n: float = Field(
        default=5.0,
        ge=0.0,
        le=PUSH_CEILING_N,
        description="[N]; the session's max_push_n also applies",
    )
    duration_s: float = Field(
        default=1.0,
        gt=0.0,
        le=PUSH_CEILING_S,
        description="[s]; the session's max_push_s also applies",
    )
    direction: PushDirection = Field(
        default="backwards",
        description="horizontal: backwards along the approach (from the pegs towards the "
        "bracket), sideways (that turned +90° about z) or random (seeded)",
    )
    trigger: PushTrigger = Field(
        default="time",
        description="time: at the next tick; over_pegs: armed until the bracket is aligned over "
        "the pegs and about to go onto them, then started (as bimanual eval --push-trigger "
        "over_pegs); a new armed push replaces the armed one, DELETE cancels it",
    )


class ObstructionRequest(_Strict):
    enabled: bool


class Disturbances(BaseModel):
    max_push_n: float = Field(description="largest accepted push force [N]")
    max_push_s: float = Field(description="longest accepted push [s]")
    directions: list[PushDirection]
    triggers: list[PushTrigger]
    obstruction: bool = Field(description="whether the obstruction is in place")
    push_armed: bool = Field(description="whether a push waits for the bracket over the pegs")


class Disarmed(BaseModel):
    was_armed: bool = Field(description="whether a push was armed (it is not any more)")


class Ok(BaseModel):
    ok: Literal[True] = True


class ErrorBody(BaseModel):
    detail: str
