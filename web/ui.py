"""The viser 3D view of a running ``Session``: ``start_ui(session) -> UiHandle``.

Frames arrive on the sim thread through ``session.subscribe``; the callback only parks the
newest frame in a one-slot mailbox. A render thread draws at most ``ViewConfig.max_rate_hz``
frames per second, each as one atomic batch. Kinesthetic mode shows transform controls on the
bracket: dragging sends the gizmo pose to ``session.set_drag_target(driver, pose)`` and
releasing sends ``None``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import mujoco
import numpy as np
import viser
import viser._client_autobuild as _autobuild

from web.camera import CameraDirector
from web.ghost_view import GhostLayer
from web.protocol import SessionLike, ViewFrame
from web.replay import ReplayPanel
from web.scene_view import SceneView, ViewConfig

GIZMO_SCALE_M = 0.45
"""Size of the kinesthetic drag gizmo on the bracket [m] (arrows well past the grippers)."""
GIZMO_LINE_WIDTH = 6.0
"""Line width of the gizmo's rings and arrows [px]."""

__all__ = ["UiHandle", "ViewConfig", "ViserClientMissingError", "start_ui"]
log = logging.getLogger(__name__)


class ViserClientMissingError(RuntimeError):
    """viser's prebuilt web client is missing; we never let viser rebuild it (no network)."""


class _Mailbox:
    """Holds only the newest frame; ``put`` never blocks the sim thread."""

    def __init__(self) -> None:
        self._frame: ViewFrame | None = None
        self._lock = threading.Lock()
        self.event = threading.Event()

    def put(self, frame: ViewFrame) -> None:
        with self._lock:
            self._frame = frame
        self.event.set()

    def take(self) -> ViewFrame | None:
        with self._lock:
            frame, self._frame = self._frame, None
            self.event.clear()
        return frame


class DragBridge:
    """Kinesthetic drag: gizmo pose → ``session.set_drag_target``; release → ``None``.

    The driver seat decides who drags: the drag is sent on behalf of ``frame.driver``. Which 3D
    view may drag is enforced before messages reach viser (``server.viewer_gate``: only the
    driver's own view); here a drag stays with the viser client that started it, and ends by
    itself when the driver changes. ``notify(title, body)`` reports refusals (no driver, wrong
    mode, invalid pose).
    """

    def __init__(self, session: SessionLike, notify: Callable[[str, str], None]) -> None:
        self._session = session
        self._notify = notify
        self._owner: str | None = None
        self._source: int | None = None  # viser client id of the dragging view
        self.dragging = False

    def start(self, pose: np.ndarray, *, source: int | None = None) -> None:
        frame = self._session.latest()
        driver = frame.driver
        if driver is None:
            self._notify("Nobody drives", "Claim the driver seat on the page, then drag.")
            return
        if frame.mode != "kinesthetic":
            self._notify("Not in kinesthetic mode", "Switch to Kinesthetic on the page first.")
            return
        self._owner, self._source = driver, source
        self.dragging = True
        self.update(pose, source=source)

    def update(self, pose: np.ndarray, *, source: int | None = None) -> None:
        if not self.dragging or self._owner is None or source != self._source:
            return
        try:
            self._session.set_drag_target(self._owner, [float(v) for v in pose])
        except Exception as exc:  # NotDriverError / InvalidCommandError: tell, keep running
            self._notify("Drag refused", str(exc))
            self._forget()

    def end(self, *, source: int | None = None) -> None:
        if source != self._source:
            return
        owner = self._owner
        self._forget()
        if owner is None:
            return
        try:
            self._session.set_drag_target(owner, None)
        except Exception as exc:
            self._notify("Release failed", str(exc))

    def follow(self, frame: ViewFrame) -> None:
        """Drop a drag whose driver left the seat (the session already dropped its target)."""
        if self.dragging and frame.driver != self._owner:
            self._forget()

    def _forget(self) -> None:
        self._owner, self._source = None, None
        self.dragging = False


class UiHandle:
    """A running 3D view: viser server, render thread and replay panel.

    ``port`` is the internal viser port the server proxies to. Built by ``start_ui``.
    """

    def __init__(
        self, session: SessionLike, server: viser.ViserServer, *, config: ViewConfig
    ) -> None:
        self.server = server
        self._session = session
        self._config = config
        self.drag = DragBridge(session, self._notify)
        """Kinesthetic drag bridge (the gizmo's callbacks drive it)."""
        self._stage = _Stage(server, session.model, config=config, drag=self.drag)
        self.replay = ReplayPanel(
            server, lambda: self._stage.view, session.load_demo_states,
            load_run_states=session.load_run_states,
        )  # fmt: skip
        """Demo replay (GUI folder "Replay" in the 3D view)."""
        self.camera = CameraDirector(
            server,
            look_at=self._stage.view.look_at,
            start_offset=config.camera_offset,
            bracket_xyz=lambda: np.asarray(session.latest().bracket, dtype=float)[:3],
        )
        """Camera presets and the screen axes of the view a person moved last."""
        self.ghost = GhostLayer(server)
        """The predicted-path ghost (``show_ghost``; hidden while a replay holds the view)."""
        self.frames_drawn = 0
        """Frames sent to the browser so far."""
        self._mailbox = _Mailbox()
        self._stop = threading.Event()
        self._last_error: str | None = None
        first = session.latest()
        if first is not None:
            self._mailbox.put(first)
        self._unsubscribe = session.subscribe(self._mailbox.put)
        self._thread = threading.Thread(target=self._run, name="viser-render", daemon=True)
        self._thread.start()

    @property
    def view(self) -> SceneView:
        """The current scene view (replaced when the session's model changes)."""
        return self._stage.view

    @property
    def gizmo(self) -> viser.TransformControlsHandle:
        """Transform controls on the bracket (visible in kinesthetic mode)."""
        return self._stage.gizmo

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def show_ghost(self, mean: np.ndarray | None, band: np.ndarray | None = None) -> None:
        """Draw the predicted path ``mean`` (n, 3) [m] with its 2σ ``band`` (n,) [m]; None (or a
        replay holding the view) hides it."""
        if mean is None or band is None or self.replay.active:
            self.ghost.hide()
        else:
            self.ghost.show(mean, band)

    def stop(self) -> None:
        """Unsubscribe, stop the render and replay threads and close the viser server."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._unsubscribe()
        self._thread.join(timeout=2.0)
        self.replay.close()
        self.server.stop()

    def _notify(self, title: str, body: str) -> None:
        self.server.add_notification(title, body, color="red", auto_close_seconds=5.0)

    def _draw(self, frame: ViewFrame) -> None:
        if self._session.model is not self._stage.source:  # the scene was replaced
            self.replay.live()
            self.ghost.hide()
            self._stage = _Stage(
                self.server, self._session.model, config=self._config, drag=self.drag, reset=True
            )
            self.camera.look_at = self._stage.view.look_at
        if np.shape(frame.xpos)[0] != self._stage.view.model.nbody:
            return  # a frame of the previous scene still in flight
        self._stage.draw(frame)
        self.camera.follow()
        self.frames_drawn += 1

    def _run(self) -> None:
        period = 1.0 / self._config.max_rate_hz
        next_time = time.monotonic()
        while not self._stop.is_set():
            if not self._mailbox.event.wait(0.1):
                continue
            delay = next_time - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            frame = self._mailbox.take()
            if frame is None:
                continue
            try:
                if not self.replay.unless_active(partial(self._draw, frame)):
                    continue
                next_time = time.monotonic() + period
                self._last_error = None
            except Exception as exc:  # a bad frame must not kill the view
                message = f"{type(exc).__name__}: {exc}"
                log.exception("3D view: drawing a frame failed")
                if message != self._last_error:  # tell the user once per distinct problem
                    self._notify("3D view error", message)
                    self._last_error = message
                self._stop.wait(1.0)


class _Stage:
    """Everything built from one MjModel: the scene view and the bracket drag gizmo."""

    def __init__(
        self,
        server: viser.ViserServer,
        model: mujoco.MjModel,
        *,
        config: ViewConfig,
        drag: DragBridge,
        reset: bool = False,
    ) -> None:
        if reset:
            server.scene.reset()
        self.source = model
        self.view = SceneView(server, model, config=config)
        self._drag = drag
        self.gizmo = server.scene.add_transform_controls(
            "/bracket_drag", scale=GIZMO_SCALE_M, line_width=GIZMO_LINE_WIDTH, depth_test=False,
            visible=False,
        )  # fmt: skip

        @self.gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            source = event.client_id
            if event.phase == "start":
                drag.start(_pose_of(event.target), source=source)
            elif event.phase == "end":
                drag.end(source=source)
            else:
                drag.update(_pose_of(event.target), source=source)

    def draw(self, frame: ViewFrame) -> None:
        with self.view.server.atomic():
            self.view.show_bodies(frame.xpos, frame.xquat)
            self.view.show_wrenches(frame.tcp, frame.wrench)
            kinesthetic = frame.mode == "kinesthetic"
            if self.gizmo.visible != kinesthetic:
                self.gizmo.visible = kinesthetic
            self._drag.follow(frame)
            if not self._drag.dragging:
                pose = np.asarray(frame.bracket, dtype=float)
                if pose.shape == (7,) and np.all(np.isfinite(pose)):
                    self.gizmo.position = pose[:3]
                    self.gizmo.wxyz = pose[3:]


def _check_client_built() -> None:
    index = Path(_autobuild.build_dir) / "index.html"
    if not index.exists():
        raise ViserClientMissingError(
            f"viser's web client is not built ({index} missing); reinstall viser from a wheel"
        )


def start_ui(
    session: SessionLike,
    *,
    host: str = "127.0.0.1",
    port: int = 0,
    config: ViewConfig | None = None,
) -> UiHandle:
    """Start a viser server showing ``session.model`` and follow the session's frames."""
    config = config or ViewConfig()
    if config.max_rate_hz <= 0:
        raise ValueError(f"max_rate_hz must be > 0, got {config.max_rate_hz}")
    _check_client_built()
    server = viser.ViserServer(host=host, port=port, label="Bimanual", verbose=False)
    server.gui.configure_theme(show_logo=False, show_share_button=False)
    try:
        return UiHandle(session, server, config=config)
    except BaseException:
        server.stop()
        raise


def _pose_of(handle: viser.TransformControlsHandle) -> np.ndarray:
    return np.concatenate([np.asarray(handle.position), np.asarray(handle.wxyz)])
