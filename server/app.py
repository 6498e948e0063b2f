"""``create_app(settings) -> FastAPI``: catalogue, session, websockets, viser proxy, static page."""

from __future__ import annotations

import asyncio
import logging
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from learning.episode import EpisodeSettings
from learning.errors import LearningError
from server.catalog import Catalog
from server.csp import install_csp
from server.dataset_routes import dataset_router
from server.docs import install_docs
from server.errors import HTTP_STATUS, NotFoundError
from server.export_routes import export_router
from server.ghost_routes import ghost_router, install_ghost
from server.hot_reads import HotReads, install_hot_reads
from server.jobs import JobRunner
from server.limits import install_body_limit
from server.listings import CatalogListings
from server.log_redaction import redact_token_logs
from server.phase_traces import PhaseTraces
from server.proxy import viser_proxy_router
from server.recovery import import_orphans
from server.replay_routes import replay_router
from server.routes import api_router
from server.seat_gate import install_seat_gate
from server.security import install_security
from server.session import Session, SessionConfig
from server.settings import ServerSettings
from server.spacemouse import OpenDevice
from server.spacemouse_bridge import start_spacemouse
from server.state import AppState, app_state, current_state, install_state
from server.storage import install_storage_errors
from server.study import api as study_api
from server.study.store import StudyStore
from server.transfer import UPLOAD_PATHS, transfer_router
from server.view_routes import view_router
from server.viser_guard import SECRET_HEADER, new_secret
from server.ws import Hub, ws_router
from sim.errors import SimError
from sim.scene import SceneConfigError
from sim.trim import TrimConfig

log = logging.getLogger(__name__)
STATIC_DIR = Path(__file__).resolve().parent.parent / "web" / "static"
ExceptionHandler = Callable[[Request, Exception], Awaitable[Response]]


def _ui_port(app: FastAPI) -> int | None:
    """The proxy's upstream: the internal viser port, None while no 3D view runs."""
    state = current_state(app)
    return None if state is None else state.ui_port()


def _driver(app: FastAPI) -> str | None:
    """The current seat holder (None before the app started)."""
    state = current_state(app)
    return None if state is None else state.session.driver


def _may_drag(app: FastAPI, view_key: str | None) -> bool:
    """The proxy's 3D-view gate: does ``view_key`` belong to the current driver?"""
    state = current_state(app)
    return state is not None and state.hub.viewer_keys.drives(view_key, state.session.driver)


def _session_config(settings: ServerSettings) -> SessionConfig:
    from sim.scene import SceneConfig

    scene = SceneConfig(
        scene=settings.scene,
        tolerance_mm=settings.tolerance_mm,
        start_margin_m=settings.start_margin_m,
        seed=settings.seed,
    )
    scene.validate()
    return SessionConfig(
        scene=scene,
        control_hz=settings.control_hz,
        publish_hz=settings.publish_hz,
        policy_hz=settings.policy_hz,
        record_hz=settings.record_hz,
        pick_up=settings.pick_up,
        run=EpisodeSettings(timeout_s=settings.run_timeout_s),
        max_recording_s=settings.max_recording_s,
        trim=TrimConfig(enabled=False)
        if settings.trim_keep_s is None
        else TrimConfig(keep_s=settings.trim_keep_s),
    )


async def _validation_error(request: Request, exc: Exception) -> Response:
    """422 listing where and what, without echoing the input (it may hold NaN, not JSON)."""
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    detail = []
    for e in errors:
        loc = list(e.get("loc", ()))
        detail.append(
            {"loc": loc, "msg": _named(loc, str(e.get("msg", ""))), "type": e.get("type", "")}
        )
    return JSONResponse({"detail": detail}, status_code=422)


def _named(loc: list[object], msg: str) -> str:
    """``msg`` prefixed by the field it is about ("force_n: Input should be ..."); the
    ``body``/``query``/``path`` part of the location is left out."""
    parts = [str(p) for p in loc[1:]] if loc and loc[0] in ("body", "query", "path") else []
    field = ".".join(parts) if parts else ".".join(str(p) for p in loc)
    return f"{field}: {msg}" if field and field != "body" else msg


async def _value_error(request: Request, exc: Exception) -> Response:
    """422 in the same shape as request validation errors."""
    detail = [{"loc": ["body"], "msg": str(exc), "type": "value_error"}]
    return JSONResponse({"detail": detail}, status_code=422)


def _error_handlers(app: FastAPI) -> None:
    """One handler per error base: ``server.errors.HTTP_STATUS``, ``LearningError`` and
    ``SimError`` (409: stored data or the world refused), ``SceneConfigError`` 422."""
    app.add_exception_handler(RequestValidationError, _validation_error)

    def handler(status: int) -> ExceptionHandler:
        async def handle(request: Request, exc: Exception) -> Response:
            return JSONResponse({"detail": str(exc)}, status_code=status)

        return handle

    for base, status in HTTP_STATUS.items():
        app.add_exception_handler(base, _value_error if status == 422 else handler(status))
    app.add_exception_handler(LearningError, handler(409))
    app.add_exception_handler(SimError, handler(409))
    app.add_exception_handler(SceneConfigError, _value_error)


def _configure_study(app: FastAPI, catalog: Catalog) -> None:
    """Give the study routes their store (same SQLite file, ``study_*`` tables) and demo files."""

    def demo_path(demo_id: int) -> Path:
        try:
            return catalog.path_of(catalog.get_demo(demo_id).file)
        except NotFoundError as exc:
            raise KeyError(str(exc)) from None

    def demo_mode(demo_id: int) -> str | None:
        try:
            return catalog.get_demo(demo_id).mode
        except NotFoundError:
            return None

    wiring = study_api.StudyWiring(
        store=StudyStore(catalog.file),
        demo_stats=study_api.catalog_stats_loader(demo_path),
        demo_mode=demo_mode,
    )
    study_api.install_study(app, wiring)


def create_app(
    settings: ServerSettings | None = None, *, open_spacemouse: OpenDevice | None = None
) -> FastAPI:
    """The whole server; the world, sim thread and 3D view start with the app's lifespan.

    ``open_spacemouse`` replaces hidapi's device opening (the hardware seam, for tests).
    """
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        switch_before = sys.getswitchinterval()
        sys.setswitchinterval(settings.gil_switch_s)  # no GIL convoy for the sim thread
        catalog = Catalog(settings.data_dir)
        rec = catalog.reconcile()
        if rec.dropped_demos or rec.dropped_models:
            log.warning(
                "catalogue rows without files dropped: demos %s, models %s",
                rec.dropped_demos,
                rec.dropped_models,
            )
        if rec.removed_temp_files:
            log.warning("temp files of interrupted saves deleted: %s", rec.removed_temp_files)
        import_orphans(catalog, rec)
        session = await asyncio.to_thread(Session, _session_config(settings), catalog=catalog)
        hub = Hub(
            session,
            asyncio.get_running_loop(),
            queue_size=settings.client_queue,
            heartbeat_s=settings.seat_heartbeat_s,
        )
        state = AppState(
            settings=settings,
            catalog=catalog,
            session=session,
            jobs=JobRunner(),
            hub=hub,
            reconciliation=rec,
            listings=CatalogListings(catalog),
            view_secret=view_secret,
        )
        ghost = state.ghost = install_ghost(state)
        state.phases = PhaseTraces(catalog)
        install_state(app, state)
        _configure_study(app, catalog)
        session.start()
        state.spacemouse = await asyncio.to_thread(
            start_spacemouse, session, settings, open_spacemouse
        )
        if settings.ui:
            await asyncio.to_thread(state.start_ui)
        try:
            yield
        finally:
            ghost.stop()
            state.stop_ui()
            state.spacemouse.stop()
            hub.close()
            session.stop_run()
            session.stop()
            state.jobs.shutdown()
            catalog.close()
            sys.setswitchinterval(switch_before)

    app = FastAPI(
        title="Bimanual",
        summary="Teleoperate, record, train and run policies for a bimanual insertion.",
        version="0.1.0",
        lifespan=lifespan,
        docs_url=None,  # CDN-based; server.docs serves /docs from local assets
        redoc_url=None,
    )
    install_docs(app)
    install_storage_errors(app)
    _error_handlers(app)
    hot = HotReads()  # the polling reads, answered inside every middleware added after it
    install_hot_reads(app, hot, state_of=lambda: current_state(app))
    install_csp(app)
    install_seat_gate(  # inside the security checks: a refused request never reaches it
        app, driver_of=lambda: _driver(app), key_drives=lambda key: _may_drag(app, key)
    )
    install_security(app, settings)
    redact_token_logs()  # ?token= never reaches uvicorn's logs
    install_body_limit(  # added last: runs first
        app,
        settings.max_body_bytes,
        upload_bytes=settings.max_upload_bytes,
        upload_paths=UPLOAD_PATHS,
    )
    app.include_router(api_router(hot))
    app.include_router(replay_router())
    app.include_router(ghost_router())
    app.include_router(view_router())
    app.include_router(export_router())
    app.include_router(ws_router(lambda conn: app_state(conn).hub))
    app.include_router(dataset_router())
    app.include_router(transfer_router())
    view_secret = new_secret()  # known to this process only: viser refuses requests without it
    app.include_router(
        viser_proxy_router(
            lambda: _ui_port(app),
            may_drag=lambda key: _may_drag(app, key),
            upstream_headers={SECRET_HEADER: view_secret},
        )
    )
    app.include_router(study_api.router)

    @app.get("/", include_in_schema=False)
    def index() -> Response:
        page = STATIC_DIR / "index.html"
        if not page.is_file():
            return Response("web/static/index.html is missing", status_code=404)
        return FileResponse(page)

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:  # browsers ask for it on pages without an icon link
        return FileResponse(STATIC_DIR / "favicon.svg", media_type="image/svg+xml")

    if STATIC_DIR.is_dir():
        app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app
