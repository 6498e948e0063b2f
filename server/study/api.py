"""HTTP API (``/api/studies``) and the experimenter / participant pages (``/study/``).

Mount with ``mount_study(app, StudyStore(db_path))`` or, by hand, ``app.include_router(router)``
and ``install_study(app, StudyWiring(store=...))`` (or override the ``get_study_store``
dependency). ``StudyWiring.demo_stats`` (a callable ``demo_id -> DemoStats``, see
``catalog_stats_loader``) computes linked demos' statistics at link time; ``demo_mode`` refuses
links to demos the catalogue does not have, or that were not recorded with the trial's method.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse

from server.schemas import ErrorBody
from server.study import forms, tlx
from server.study.analysis import summary
from server.study.bodies import (
    BlockIn,
    DemoLinkIn,
    ParticipantIn,
    StudyIn,
    StudyInvalidBody,
    TlxIn,
    WeightsIn,
    tlx_comparisons,
)
from server.study.demo_stats import DemoStatsError
from server.study.design import (
    METHOD_TITLES,
    Condition,
    StudyConfig,
    StudyDesignError,
)
from server.study.errors import StudyError
from server.study.report import FigureName, render_png, table_rows
from server.study.store import StudyStore
from server.study.wiring import (
    DemoStatsLoader,
    Store,
    StudyWiring,
    catalog_stats_loader,
    get_demo_stats_loader,
    get_study_store,
    install_study,
    study_wiring,
)

__all__ = [  # the wiring names are re-exported: mount by hand from this one module
    "StudyWiring",
    "api",
    "catalog_stats_loader",
    "get_study_store",
    "install_study",
    "mount_study",
    "pages",
    "router",
    "study_wiring",
]

STATIC_DIR = Path(__file__).parent / "static"
STATIC_FILES = {
    "experimenter.js": "text/javascript",
    "participant.js": "text/javascript",
    "study.css": "text/css",
}
T = TypeVar("T")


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


StudyId = Annotated[int, PathParam(ge=1, le=2**63 - 1, description="study id")]
DemoId = Annotated[int, PathParam(ge=0, le=2**63 - 1, description="catalogue demo id")]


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
        comps = tlx_comparisons(body.comparisons, body.started_at) or []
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
            comparisons=tlx_comparisons(body.comparisons, body.started_at),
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
