"""``create_app(settings) -> FastAPI``: catalogue, session, websockets, viser proxy, static page."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from server.catalog import Catalog, NotFoundError, Reconciliation, RunRecord, UnsafePathError
from server.docs import install_docs
from server.frames import InvalidCommandError, NotDriverError
from server.jobs import JobNotFoundError, JobRunner
from server.limits import install_body_limit
from server.proxy import viser_proxy_router
from server.recording import DemoStateError
from server.recovery import import_orphans
from server.replay_routes import replay_router
from server.routes import api_router
from server.runs import RunSettings
from server.security import install_security
from server.session import Session, SessionConfig, SessionStateError
from server.settings import ServerSettings
from server.spacemouse import OpenDevice
from server.spacemouse_bridge import SpaceMouseService, start_spacemouse
from server.storage import install_storage_errors
from server.viser_guard import SECRET_HEADER, guarded_viser_port, new_secret
from server.ws import Hub, ws_router

log = logging.getLogger(__name__)
STATIC_DIR = Path(__file__).resolve().parent.parent / "web" / "static"


@dataclass
class AppState:
    """What the routes reach through ``request.app.state.bm``."""

    settings: ServerSettings
    catalog: Catalog
    session: Session
    jobs: JobRunner
    hub: Hub
    reconciliation: Reconciliation
    ui: Any = None  # web.ui.UiHandle
    ui_error: str | None = None
    spacemouse: SpaceMouseService | None = None
    view_secret: str = field(default_factory=new_secret)  # the /viser/ relay's upstream secret
    _ui_lock: threading.Lock = field(default_factory=threading.Lock)

    def spacemouse_status(self) -> dict[str, object]:
        """``{"available": bool, "reason": str | None}`` of the hardware SpaceMouse."""
        if self.spacemouse is None:
            return {"available": False, "reason": "not started"}
        return self.spacemouse.status()

    def ui_port(self) -> int | None:
        """Internal viser port, None when the 3D view is not running."""
        ui = self.ui
        return None if ui is None else int(ui.port)

    def start_ui(self) -> None:
        """(Re)start the viser view for the current model on the internal port."""
        with self._ui_lock:
            if self.ui is not None:
                self.ui.stop()
                self.ui = None
            try:
                from web.ui import start_ui

                with packaged_viser_client(), guarded_viser_port(self.view_secret):
                    self.ui = start_ui(
                        self.session, host="127.0.0.1", port=self.settings.viser_port
                    )
                self.ui_error = None
            except Exception as exc:  # the REST API stays usable without the 3D view
                log.exception("could not start the 3D view")
                self.ui_error = f"{type(exc).__name__}: {exc}"

    def stop_ui(self) -> None:
        with self._ui_lock:
            if self.ui is not None:
                self.ui.stop()
                self.ui = None

    def change_scene(self, scene: Any) -> None:
        """Rebuild the world; the 3D view is rebuilt for the new model."""
        self.session.set_scene(scene)
        if self.settings.ui:
            self.start_ui()

    def start_run(self, model_id: int) -> RunRecord:
        """Load a catalogued model and hand its policy to the sim thread."""
        record = self.catalog.get_model(model_id)
        if self.session.run_id is not None:
            raise SessionStateError(f"run {self.session.run_id} is active; stop it first")
        from learning.registry import load_model
        from learning.rollout import run_timeout

        trained = load_model(self.catalog.path_of(record.file))
        policy = trained.make_policy()
        # a model of slow demos gets time to finish
        timeout_s = run_timeout(self.session.config.run.timeout_s, trained.demo_durations)
        with self.session.lock:
            self.session.check_ready_to_run()  # before a run row exists
        run = self.catalog.add_run(model_id)
        try:
            self.session.start_run(
                policy, run_id=run.id, model_id=model_id, observed=tuple(policy.inputs),
                timeout_s=timeout_s,
            )  # fmt: skip
        except Exception as exc:
            self.catalog.finish_run(run.id, f"error: {exc}")
            raise
        return self.catalog.get_run(run.id)

    def stop_run(self) -> RunRecord | None:
        return self.session.stop_run()


@contextmanager
def packaged_viser_client() -> Iterator[None]:
    """Serve viser's packaged, prebuilt client; never let viser rebuild it (npm, network).

    viser calls ``_client_autobuild.ensure_client_is_built()`` when a server starts; that may try
    an npm build (e.g. for editable installs or newer-looking sources). We check the build is
    there and skip the call while the view starts.
    """
    import viser._client_autobuild as autobuild

    index = Path(autobuild.build_dir) / "index.html"
    if not index.is_file():
        raise RuntimeError(f"viser's built client is missing ({index}); reinstall viser (wheel)")
    original = autobuild.ensure_client_is_built
    autobuild.ensure_client_is_built = lambda: None
    try:
        yield
    finally:
        autobuild.ensure_client_is_built = original


def _may_drag(app: FastAPI, view_key: str | None) -> bool:
    """The proxy's 3D-view gate: does ``view_key`` belong to the current driver?"""
    state: AppState | None = getattr(app.state, "bm", None)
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
        run=RunSettings(timeout_s=settings.run_timeout_s),
        max_recording_s=settings.max_recording_s,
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


def _named(loc: list, msg: str) -> str:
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
    app.add_exception_handler(RequestValidationError, _validation_error)

    def handler(status: int) -> Any:
        async def handle(request: Request, exc: Exception) -> Response:
            return JSONResponse({"detail": str(exc)}, status_code=status)

        return handle

    app.add_exception_handler(NotFoundError, handler(404))
    app.add_exception_handler(JobNotFoundError, handler(404))
    app.add_exception_handler(InvalidCommandError, _value_error)
    app.add_exception_handler(NotDriverError, handler(403))
    app.add_exception_handler(SessionStateError, handler(409))
    app.add_exception_handler(DemoStateError, handler(409))
    app.add_exception_handler(UnsafePathError, handler(409))
    try:
        from learning.errors import ModelFileError

        app.add_exception_handler(ModelFileError, handler(409))
    except ImportError:
        pass
    from sim.dataset import DemoFileError, InvalidDemoError
    from sim.scene import SceneConfigError

    app.add_exception_handler(SceneConfigError, _value_error)
    app.add_exception_handler(DemoFileError, handler(409))
    app.add_exception_handler(InvalidDemoError, handler(409))


def _include_study(app: FastAPI) -> bool:
    """Mount the user-study routes (``/api/studies``, ``/study/``) when that package is there."""
    try:
        from server.study import api as study_api
    except ImportError:
        log.info("server.study.api not available; user-study routes not mounted")
        return False
    app.include_router(study_api.router)
    return True


def _configure_study(app: FastAPI, catalog: Catalog) -> None:
    """Give the study routes their store (same SQLite file, ``study_*`` tables) and demo files."""
    from server.study import api as study_api
    from server.study.store import StudyStore

    def demo_path(demo_id: int) -> Path:
        try:
            return catalog.path_of(catalog.get_demo(demo_id).file)
        except NotFoundError as exc:
            raise KeyError(str(exc)) from None

    app.state.study_store = StudyStore(catalog.data_dir / "catalog.sqlite3")
    app.state.study_demo_stats = study_api.catalog_stats_loader(demo_path)

    def demo_exists(demo_id: int) -> bool:
        try:
            return catalog.get_demo(demo_id) is not None
        except NotFoundError:
            return False

    app.state.study_demo_exists = demo_exists


def create_app(
    settings: ServerSettings | None = None, *, open_spacemouse: OpenDevice | None = None
) -> FastAPI:
    """The whole server; the world, sim thread and 3D view start with the app's lifespan.

    ``open_spacemouse`` replaces hidapi's device opening (the hardware seam, for tests).
    """
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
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
        hub = Hub(session, asyncio.get_running_loop(), queue_size=settings.client_queue)
        state = AppState(
            settings=settings,
            catalog=catalog,
            session=session,
            jobs=JobRunner(),
            hub=hub,
            reconciliation=rec,
            view_secret=view_secret,
        )
        app.state.bm = state
        app.state.hub = hub
        if with_study:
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
            state.stop_ui()
            state.spacemouse.stop()
            hub.close()
            session.stop_run()
            session.stop()
            state.jobs.shutdown()
            catalog.close()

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
    install_security(app, settings)
    install_body_limit(app, settings.max_body_bytes)  # added last: runs first
    app.include_router(api_router())
    app.include_router(replay_router())
    app.include_router(ws_router())
    view_secret = new_secret()  # known to this process only: viser refuses requests without it
    app.include_router(
        viser_proxy_router(
            lambda: app.state.bm.ui_port() if hasattr(app.state, "bm") else None,
            may_drag=lambda key: _may_drag(app, key),
            upstream_headers={SECRET_HEADER: view_secret},
        )
    )
    with_study = _include_study(app)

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
