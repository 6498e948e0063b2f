"""HTTP API (``/api/studies``) and the experimenter / participant pages (``/study/``).

Mount with ``mount_study(app, StudyStore(db_path))`` or, by hand, ``app.include_router(router)``
and ``install_study(app, StudyWiring(store=...))`` (or override the ``get_study_store``
dependency). ``StudyWiring.demo_stats`` (a callable ``demo_id -> DemoStats``, see
``catalog_stats_loader``) computes linked demos' statistics at link time; ``demo_mode`` refuses
links to demos the catalogue does not have, or that were not recorded with the trial's method.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field
from pydantic.config import JsonDict

from server.schemas import ErrorBody
from server.study import forms, tlx
from server.study.analysis import summary
from server.study.demo_stats import DemoStats, DemoStatsError, demo_stats, load_bracket_path
from server.study.design import (
    METHOD_TITLES,
    Condition,
    Method,
    StudyConfig,
    StudyDesignError,
    Variant,
)
from server.study.errors import StudyError
from server.study.report import FigureName, render_png, table_rows
from server.study.store import StudyStore
from server.study.timestamps import ImplausibleTimestampError, check_form

STATIC_DIR = Path(__file__).parent / "static"
STATIC_FILES = {
    "experimenter.js": "text/javascript",
    "participant.js": "text/javascript",
    "study.css": "text/css",
}
DemoStatsLoader = Callable[[int], DemoStats]
T = TypeVar("T")


WIRING_ATTR = "study"
"""The ``app.state`` attribute holding the ``StudyWiring`` (read only through ``study_wiring``)."""


@dataclass
class StudyWiring:
    """What the study routes need from the app that hosts them."""

    store: StudyStore
    """The study tables (the catalogue's SQLite file in the app)."""
    demo_stats: DemoStatsLoader | None = None
    """``demo_id -> DemoStats`` of a linked demo; None: demos are linked without statistics."""
    demo_mode: Callable[[int], str | None] | None = None
    """The input mode a catalogue demo was recorded in (None: no such demo); None: any id may
    be linked, unchecked."""


def install_study(app: FastAPI, wiring: StudyWiring) -> None:
    """Give ``app``'s study routes their store and demo lookups."""
    setattr(app.state, WIRING_ATTR, wiring)


def study_wiring(app: FastAPI) -> StudyWiring | None:
    """The app's ``StudyWiring``; None before ``install_study``."""
    wiring = getattr(app.state, WIRING_ATTR, None)
    return wiring if isinstance(wiring, StudyWiring) else None


def get_study_store(request: Request) -> StudyStore:
    """The app's ``StudyStore``; override in tests if you like."""
    wiring = study_wiring(request.app)
    if wiring is None:
        raise HTTPException(
            500, "study store not configured: install_study(app, StudyWiring(store=...))"
        )
    return wiring.store


def get_demo_stats_loader(request: Request) -> DemoStatsLoader | None:
    """Optional ``demo_id -> DemoStats`` callable (``StudyWiring.demo_stats``)."""
    wiring = study_wiring(request.app)
    return None if wiring is None else wiring.demo_stats


def catalog_stats_loader(demo_path: Callable[[int], Path]) -> DemoStatsLoader:
    """A stats loader reading the demo file that ``demo_path(demo_id)`` names (robomimic HDF5)."""

    def load(demo_id: int) -> DemoStats:
        pos, t = load_bracket_path(demo_path(demo_id))
        return demo_stats(pos, t)

    return load


def mount_study(
    app: FastAPI, store: StudyStore, *, demo_path: Callable[[int], Path] | None = None
) -> None:
    """Mount the router on ``app`` and configure its store (and demo-file lookup)."""
    loader = None if demo_path is None else catalog_stats_loader(demo_path)
    install_study(app, StudyWiring(store=store, demo_stats=loader))
    app.include_router(router)


def _check_demo_method(
    store: StudyStore, study_id: int, code: str, demo_id: int, mode: str
) -> None:
    """422 unless a demo recorded in ``mode`` fits the participant's current trial's method."""
    prog = _guard(lambda: store.progress(study_id, code))
    if prog.current is None or prog.current.kind != "trial":
        return  # the store says what the next step is instead
    cond = store.study(study_id)["config"].conditions[prog.current.condition]
    if mode != cond.method:
        titles = {str(k): v for k, v in (*MODE_TITLES.items(), *METHOD_TITLES.items())}
        shown = titles.get(mode, mode)
        raise HTTPException(
            422,
            f"demo {demo_id} was recorded in {shown} mode, but this trial is {cond.title}:"
            f" link a demo recorded with {METHOD_TITLES[cond.method]}",
        )


MODE_TITLES = {"idle": "Idle", "policy": "Policy", "scripted": "Scripted"}
"""Page names of the demo modes that are no teaching method (see ``METHOD_TITLES``)."""


Store = Annotated[StudyStore, Depends(get_study_store)]
StudyId = Annotated[int, PathParam(ge=1, le=2**63 - 1, description="study id")]
DemoId = Annotated[int, PathParam(ge=0, le=2**63 - 1, description="catalogue demo id")]

# ---- request bodies ---------------------------------------------------------------------------
BODY_CONFIG = ConfigDict(extra="forbid", strict=True)
"""Every request body: no unknown fields, no coercion ("50" is not 50, false is not 0)."""
_RATING_SCHEMA: JsonDict = {"minimum": 0, "maximum": 100, "multipleOf": 5}


class ConditionIn(BaseModel):
    model_config = BODY_CONFIG
    method: Method = Field(description="teaching method")
    variant: Variant = Field("standard", description="dataset variant")


class StudyIn(BaseModel):
    model_config = BODY_CONFIG
    name: str = Field(min_length=1, max_length=100, description="unique study name")
    description: str = Field("", max_length=500, description="free text, no e-mail addresses")
    conditions: list[ConditionIn] = Field(
        default_factory=lambda: [
            ConditionIn(method="space_mouse"),
            ConditionIn(method="kinesthetic"),
        ],
        min_length=1,
        max_length=8,
    )
    trials_per_condition: int = Field(3, ge=1, le=100, description="recorded demos per condition")
    practice_per_method: bool = Field(True, description="one unrecorded practice run per method")
    weights_mode: Literal["once", "per_condition"] = Field(
        "once", description="pairwise comparisons once per participant, or with every condition"
    )
    performance_scale: tlx.PerformanceScale = Field(
        "good_to_poor", description="Performance endpoints: 0 = Good (standard) or 0 = Poor"
    )
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seeds the comparison order")


class ParticipantIn(BaseModel):
    model_config = BODY_CONFIG
    # The pattern is documented, and enforced by ``check_code`` with a clearer message.
    code: str = Field(
        min_length=1,
        max_length=32,
        description="pseudonym such as P01 (letters, digits, '-', '_'; never an e-mail)",
        json_schema_extra={"pattern": "^[A-Za-z0-9][A-Za-z0-9_-]*$"},
    )


class BlockIn(BaseModel):
    model_config = BODY_CONFIG
    new_session: bool = Field(False, description="close the open session and start a new one")


class DemoLinkIn(BaseModel):
    model_config = BODY_CONFIG
    demo_id: int = Field(ge=0, le=2**63 - 1, description="demo id in the catalogue")


class ComparisonIn(BaseModel):
    model_config = BODY_CONFIG
    left: tlx.Subscale
    right: tlx.Subscale
    winner: tlx.Subscale
    answered_at: float | None = Field(None, description="client time [s since epoch], finite")


class RatingsIn(BaseModel):
    model_config = BODY_CONFIG
    mental: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    physical: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    temporal: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    performance: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    effort: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    frustration: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)


class WeightsIn(BaseModel):
    model_config = BODY_CONFIG
    comparisons: list[ComparisonIn] = Field(max_length=30)
    started_at: float | None = Field(
        None, description="when the form was shown [s since epoch], finite"
    )


class TlxIn(BaseModel):
    model_config = BODY_CONFIG
    ratings: RatingsIn
    comparisons: list[ComparisonIn] | None = Field(
        None, max_length=30, description="only in per_condition studies"
    )
    started_at: float | None = Field(
        None, description="when the form was shown [s since epoch], finite"
    )


def _comparisons(
    items: list[ComparisonIn] | None, started_at: float | None
) -> list[tlx.Comparison] | None:
    """The comparisons as ``tlx`` records, once their and the form's time stamps are plausible
    (checked here: FastAPI cannot echo inf in a 422 body)."""
    try:
        check_form(started_at, [c.answered_at for c in items or ()])
    except ImplausibleTimestampError as exc:
        raise HTTPException(422, str(exc)) from None
    if items is None:
        return None
    return [
        tlx.Comparison(left=c.left, right=c.right, winner=c.winner, answered_at=c.answered_at)
        for c in items
    ]


def _guard(fn: Callable[[], T]) -> T:
    try:
        return fn()
    except StudyError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    except (tlx.TlxValidationError, StudyDesignError, DemoStatsError) as exc:
        raise HTTPException(422, str(exc)) from exc


def _participant_json(store: StudyStore, study_id: int, code: str) -> dict[str, Any]:
    cfg = store.study(study_id)["config"]
    prog = store.progress(study_id, code)
    step = prog.current
    return {
        "code": code,
        "order": prog.order,
        "order_labels": [cfg.conditions[i].label for i in prog.order],
        "order_titles": [cfg.conditions[i].title for i in prog.order],
        "next_method": None if step is None else cfg.conditions[step.condition].method,
        "steps_done": prog.steps_done,
        "steps_total": prog.steps_total,
        "next": store.describe(cfg, step),
        "next_kind": None if step is None else step.kind,
        "block_started": prog.block_started,
        "can_start_block": step is not None and not prog.block_started,
        "participant_page": f"/study/{study_id}/participant/{code}",
    }


def _study_json(store: StudyStore, study_id: int) -> dict[str, Any]:
    info = store.study(study_id)
    cfg = info["config"]
    return {
        "id": info["id"],
        "name": info["name"],
        "description": info["description"],
        "config": cfg.to_json(),
        "conditions": [{"label": c.label, "title": c.title} for c in cfg.conditions],
        "participants": [
            _participant_json(store, study_id, p["code"]) for p in store.participants(study_id)
        ],
    }


# ---- API routes -------------------------------------------------------------------------------
class StudyInvalidBody(BaseModel):
    """422 body: a message from the study rules, or the request-validation error list."""

    detail: str | list[dict[str, Any]]


_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorBody, "description": "unknown study, participant or demo"},
    409: {"model": ErrorBody, "description": "the request does not fit the study's state"},
    422: {"model": StudyInvalidBody, "description": "invalid request or breaks a study rule"},
}
api = APIRouter(prefix="/api/studies", tags=["studies"], responses=_ERRORS)


@api.get("")
def list_studies(store: Store) -> list[dict[str, Any]]:
    return store.list_studies()


@api.post("", status_code=201)
def create_study(body: StudyIn, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        cfg = StudyConfig(
            conditions=tuple(
                Condition(method=c.method, variant=c.variant) for c in body.conditions
            ),
            trials_per_condition=body.trials_per_condition,
            practice_per_method=body.practice_per_method,
            weights_mode=body.weights_mode,
            performance_scale=body.performance_scale,
            seed=body.seed,
        )
        sid = store.create_study(body.name, cfg, description=body.description)
        return _study_json(store, sid)

    return _guard(run)


@api.get("/{study_id}")
def get_study(study_id: StudyId, store: Store) -> dict[str, Any]:
    return _guard(lambda: _study_json(store, study_id))


@api.post("/{study_id}/participants", status_code=201)
def add_participant(study_id: StudyId, body: ParticipantIn, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        store.add_participant(study_id, body.code)
        return _participant_json(store, study_id, body.code)

    return _guard(run)


@api.get("/{study_id}/participants/{code}")
def get_participant(study_id: StudyId, code: str, store: Store) -> dict[str, Any]:
    return _guard(lambda: _participant_json(store, study_id, code))


@api.post("/{study_id}/participants/{code}/blocks")
def start_block(study_id: StudyId, code: str, body: BlockIn, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        store.start_next_block(study_id, code, new_session=body.new_session)
        return _participant_json(store, study_id, code)

    return _guard(run)


@api.post("/{study_id}/participants/{code}/practice")
def complete_practice(study_id: StudyId, code: str, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        store.complete_practice(study_id, code)
        return _participant_json(store, study_id, code)

    return _guard(run)


@api.post("/{study_id}/participants/{code}/demos", status_code=201)
def link_demo(
    study_id: StudyId,
    code: str,
    body: DemoLinkIn,
    store: Store,
    loader: Annotated[DemoStatsLoader | None, Depends(get_demo_stats_loader)],
    request: Request,
) -> dict[str, Any]:
    wiring = study_wiring(request.app)
    mode_of = None if wiring is None else wiring.demo_mode  # set with a catalogue
    if mode_of is not None:
        mode = mode_of(body.demo_id)
        if mode is None:
            raise HTTPException(
                404, f"no demo with id {body.demo_id} in the catalogue (the Record tab lists them)"
            )
        _check_demo_method(store, study_id, code, body.demo_id, mode)

    def run() -> dict[str, Any]:
        stats, error = None, None
        if loader is not None:
            try:
                stats = loader(body.demo_id)
            except Exception as exc:  # any loader failure: link the demo without stats
                error = f"statistics not computed: {exc}"
        link = store.link_demo(study_id, code, body.demo_id, stats=stats)
        return link | {"stats_computed": stats is not None, "stats_error": error}

    return _guard(run)


@api.delete("/{study_id}/participants/{code}/demos/{demo_id}")
def unlink_demo(study_id: StudyId, code: str, demo_id: DemoId, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        store.unlink_demo(study_id, code, demo_id)
        return _participant_json(store, study_id, code)

    return _guard(run)


@api.get("/{study_id}/participants/{code}/view")
def participant_view(study_id: StudyId, code: str, store: Store) -> dict[str, Any]:
    return _guard(lambda: forms.participant_view(store, study_id, code))


@api.post("/{study_id}/participants/{code}/weights")
def submit_weights(study_id: StudyId, code: str, body: WeightsIn, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        comps = _comparisons(body.comparisons, body.started_at) or []
        weights = forms.submit_weights(store, study_id, code, comps, started_at=body.started_at)
        return {"weights": weights}

    return _guard(run)


@api.post("/{study_id}/participants/{code}/tlx")
def submit_tlx(study_id: StudyId, code: str, body: TlxIn, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        sc = forms.submit_tlx(
            store,
            study_id,
            code,
            body.ratings.model_dump(),
            comparisons=_comparisons(body.comparisons, body.started_at),
            started_at=body.started_at,
        )
        return {
            "ratings": sc.ratings,
            "weights": sc.weights,
            "weighted": sc.weighted,
            "raw": sc.raw,
        }

    return _guard(run)


@api.get("/{study_id}/summary")
def get_summary(study_id: StudyId, store: Store) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        summ = summary(store, study_id)
        return summ | {"table": table_rows(summ)}

    return _guard(run)


@api.get(
    "/{study_id}/report/{figure}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}},
)
def get_figure(study_id: StudyId, figure: FigureName, store: Store) -> Response:
    png = _guard(lambda: render_png(store, study_id, figure))
    return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})


@api.get(
    "/{study_id}/export/{name}",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
)
def export_csv(study_id: StudyId, name: str, store: Store) -> Response:
    """One CSV of the study export (the same files as ``bimanual study export``)."""
    import tempfile

    from server.study.export import CSV_FILES, export_study

    if name not in CSV_FILES:
        raise HTTPException(404, f"no export file {name!r}; the files are {list(CSV_FILES)}")

    def run() -> bytes:
        with tempfile.TemporaryDirectory(prefix="study-export-") as tmp:
            export_study(store, study_id, Path(tmp))
            return (Path(tmp) / name).read_bytes()

    data = _guard(run)
    slug = "".join(c if c.isalnum() else "_" for c in store.study(study_id)["name"])[:40]
    return Response(
        data,
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="study{study_id}_{slug}_{name}"'},
    )


# ---- pages ------------------------------------------------------------------------------------
pages = APIRouter(prefix="/study", tags=["study pages"], responses={404: {"model": ErrorBody}})


@pages.get("/", response_class=FileResponse)
def experimenter_page() -> FileResponse:
    return FileResponse(STATIC_DIR / "experimenter.html", media_type="text/html")


@pages.get("/{study_id}/participant/{code}", response_class=FileResponse)
def participant_page(study_id: StudyId, code: str) -> FileResponse:
    return FileResponse(STATIC_DIR / "participant.html", media_type="text/html")


@pages.get("/static/{name}", response_class=FileResponse)
def static_file(name: str) -> FileResponse:
    if name not in STATIC_FILES:
        raise HTTPException(404, f"no static file {name!r}")
    return FileResponse(STATIC_DIR / name, media_type=STATIC_FILES[name])


router = APIRouter()
router.include_router(api)
router.include_router(pages)
