"""``AppState``: what the routes share (catalogue, session, jobs, hub, 3D view), handed to them
by the FastAPI dependency :func:`app_state` (``State`` in a handler's signature).

The app keeps its one ``AppState`` on ``app.state`` under :data:`STATE_ATTR`; nothing else reads
that attribute by name: handlers take ``st: State``, other code calls :func:`current_state`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, FastAPI
from starlette.requests import HTTPConnection

from server.catalog import Catalog, Reconciliation, RunRecord
from server.demo_quality import QualityCache
from server.jobs import JobRunner
from server.listings import CatalogListings
from server.session import Session, SessionStateError
from server.settings import ServerSettings
from server.spacemouse_bridge import SpaceMouseService
from server.viser_guard import guarded_viser_port, new_secret
from server.ws import Hub

if TYPE_CHECKING:
    from server.ghost import GhostService
    from server.phase_traces import PhaseTraces
    from sim.scene import SceneConfig
    from web.camera import CameraPreset
    from web.ui import UiHandle

log = logging.getLogger(__name__)
STATE_ATTR = "bm"
"""The ``app.state`` attribute holding the ``AppState`` (tests read ``app.state.bm``)."""


@dataclass
class AppState:
    """What the routes share; handlers receive it through :func:`app_state` (``st: State``)."""

    settings: ServerSettings
    """What the server was started with."""
    catalog: Catalog
    """Demos, models and runs in the data folder."""
    session: Session
    """The world, its sim thread, driver seat, recording and runs."""
    jobs: JobRunner
    """Background training jobs."""
    hub: Hub
    """Websocket clients (telemetry viewers and control clients)."""
    reconciliation: Reconciliation
    """What the start-up check of the data folder found and repaired."""
    listings: CatalogListings
    """The catalogue's lists as cached JSON (``server.listings``), for the polling reads."""
    ui: UiHandle | None = None
    """The running 3D view (``web.ui.start_ui``); None when it is off or failed to start."""
    ui_error: str | None = None
    """Why the 3D view did not start, for ``/api/replay`` errors."""
    ghost: GhostService | None = None
    """The predicted-path ghost (``server.ghost``); None before start-up."""
    phases: PhaseTraces | None = None
    """Phase traces along replayed demos (``server.phase_traces``); None before start-up."""
    spacemouse: SpaceMouseService | None = None
    """The hardware SpaceMouse bridge (``server.spacemouse_bridge``); None before start-up."""
    quality: QualityCache = field(default_factory=QualityCache)
    """Per-demo quality rows of ``GET /api/dataset``, computed once per demo file."""
    camera_preset: CameraPreset = "start"
    """The last camera preset asked for (``PUT /api/view/camera``); what ``GET`` reports while
    no 3D view runs."""
    view_secret: str = field(default_factory=new_secret)
    """The ``/viser/`` relay's upstream secret (``server.viser_guard``)."""
    _ui_lock: threading.Lock = field(default_factory=threading.Lock)

    def spacemouse_status(self) -> dict[str, object]:
        """``{"available": bool, "reason": str | None}`` of the hardware SpaceMouse."""
        if self.spacemouse is None:
            return {"available": False, "reason": "not started"}
        return self.spacemouse.status()

    def ui_port(self) -> int | None:
        """Internal viser port, None when the 3D view is not running."""
        ui = self.ui
        return None if ui is None else ui.port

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

    def change_scene(self, scene: SceneConfig) -> None:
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

        trained = load_model(self.catalog.path_of(record.file))
        seed = self.session.config.seed
        policy = trained.make_policy(seed=seed)
        # the model's episode rules: slow demos get time to finish, feed-forward as they were made
        settings = self.session.config.run.for_model(
            demo_durations=trained.demo_durations, teleoperated=trained.teleoperated
        )
        with self.session.lock:
            self.session.check_ready_to_run()  # before a run row exists
        run = self.catalog.add_run(model_id)
        try:
            self.session.start_run(
                policy, run_id=run.id, model_id=model_id, settings=settings, seed=seed
            )
        except Exception:
            self.catalog.finish_run(run.id, "policy_error")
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


def install_state(app: FastAPI, state: AppState) -> None:
    """Make ``state`` the app's shared state (called once by the lifespan)."""
    setattr(app.state, STATE_ATTR, state)


def current_state(app: FastAPI) -> AppState | None:
    """The app's ``AppState``; None before the lifespan has started it."""
    state = getattr(app.state, STATE_ATTR, None)
    return state if isinstance(state, AppState) else None


def app_state(conn: HTTPConnection) -> AppState:
    """FastAPI dependency: the running app's ``AppState`` (HTTP and websocket handlers)."""
    state = current_state(conn.app)
    if state is None:
        raise RuntimeError("the app's lifespan has not started: no AppState yet")
    return state


State = Annotated[AppState, Depends(app_state)]
"""A handler parameter ``st: State`` receives the running app's ``AppState``."""
