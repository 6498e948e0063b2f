"""Replay of a saved demo in the 3D view: timeline scrubber, play/pause and speed.

The panel lives in the viser GUI. States come from ``session.load_demo_states(demo_id)`` as
``(t (N,), qpos (N, nq))``; the view is posed by forward kinematics on a private MjData, so the
running simulation is never touched.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import viser

from web.scene_view import SceneView

SPEEDS: tuple[str, ...] = ("0.25", "0.5", "1", "2", "4")
LoadStates = Callable[[int], tuple[np.ndarray, np.ndarray]]


class ReplayError(ValueError):
    """A demo's states cannot be replayed (empty, wrong shape or not finite)."""


class ReplayPanel:
    """GUI folder "Replay" plus the playback clock. ``active`` means live frames are ignored.

    ``view`` returns the current ``SceneView`` (it is rebuilt when the session's model changes).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        view: Callable[[], SceneView],
        load_states: LoadStates,
        *,
        load_run_states: LoadStates | None = None,
        rate_hz: float = 30.0,
    ) -> None:
        self._server = server
        self._view = view
        self._load_states = load_states
        self._load_run_states = load_run_states
        self._period = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._draw_lock = threading.Lock()  # one writer of the view at a time: replay or live
        self._t = np.zeros(0)
        self._qpos = np.zeros((0, 0))
        self._cursor = 0.0
        self._playing = False
        self._active = False
        self._demo_id: int | None = None
        self._run_id: int | None = None
        self._stop = threading.Event()

        with server.gui.add_folder("Replay", expand_by_default=False):
            self._demo_number = server.gui.add_number("Demo id", initial_value=1, min=1, step=1)
            self._load_button = server.gui.add_button("Load demo")
            self._status = server.gui.add_markdown("Live view")
            self._slider = server.gui.add_slider(
                "Time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0, disabled=True
            )
            self._play_button = server.gui.add_button("Play", disabled=True)
            self._speed = server.gui.add_dropdown("Speed", options=SPEEDS, initial_value="1")
            self._live_button = server.gui.add_button("Back to live", disabled=True)

        self._load_button.on_click(self._on_load_click)
        self._play_button.on_click(lambda _: self.pause() if self._playing else self.play())
        self._live_button.on_click(lambda _: self.live())
        self._slider.on_update(self._on_slider)
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self._thread.start()

    @property
    def active(self) -> bool:
        """True while a demo is shown instead of the live scene."""
        return self._active

    @property
    def demo_id(self) -> int | None:
        """The demo shown (None in the live view or while a run is shown)."""
        return self._demo_id if self._active else None

    @property
    def run_id(self) -> int | None:
        """The policy run shown (None in the live view or while a demo is shown)."""
        return self._run_id if self._active else None

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def cursor(self) -> float:
        """Current replay time [s] from the demo's first sample."""
        return self._cursor

    @property
    def duration(self) -> float:
        return float(self._t[-1] - self._t[0]) if len(self._t) else 0.0

    def status(self) -> dict[str, object]:
        """JSON-ready state, for a REST route that mirrors the panel."""
        return {
            "active": self._active,
            "demo_id": self.demo_id,
            "run_id": self.run_id,
            "playing": self._playing,
            "t": round(self._cursor, 4),
            "duration": round(self.duration, 4),
            "speed": float(self._speed.value),
        }

    def set_speed(self, speed: float) -> None:
        """Playback speed factor; one of ``SPEEDS``."""
        key = f"{float(speed):g}"
        if key not in SPEEDS:
            raise ReplayError(f"speed must be one of {list(SPEEDS)}, got {speed!r}")
        self._speed.value = key  # type: ignore[misc]  # viser: setter typed apart

    def load(self, demo_id: int) -> None:
        """Fetch a demo's states and show its first sample (paused)."""
        t, qpos = self._load_states(int(demo_id))
        self._show_states(f"demo {demo_id}", t, qpos, demo_id=int(demo_id), run_id=None)

    def load_run(self, run_id: int) -> None:
        """Fetch a finished policy run's states and show its first sample (paused)."""
        if self._load_run_states is None:
            raise ReplayError("this view cannot replay runs")
        t, qpos = self._load_run_states(int(run_id))
        self._show_states(f"run {run_id}", t, qpos, demo_id=None, run_id=int(run_id))

    def _show_states(
        self, what: str, t: np.ndarray, qpos: np.ndarray, *, demo_id: int | None,
        run_id: int | None,
    ) -> None:  # fmt: skip
        t = np.asarray(t, dtype=float)
        qpos = np.asarray(qpos, dtype=float)
        nq = self._view().model.nq
        if t.ndim != 1 or len(t) == 0 or qpos.shape != (len(t), nq):
            raise ReplayError(
                f"{what}: expected t (N,) and qpos (N, {nq}) with N > 0, "
                f"got {t.shape} and {qpos.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(qpos))):
            raise ReplayError(f"{what}: states contain NaN or inf")
        with self._lock:
            self._t, self._qpos = t, qpos
            self._demo_id, self._run_id = demo_id, run_id
            self._cursor = 0.0
            self._playing = False
            self._active = True
        self._slider.max = max(self.duration, 0.01)
        self._slider.value = 0.0  # type: ignore[misc]  # viser: setter typed apart
        self._slider.disabled = False
        self._play_button.disabled = False
        self._play_button.label = "Play"
        self._live_button.disabled = False
        self._status.content = f"Replaying **{what}** ({self.duration:.2f} s, {len(t)} samples)"
        self._show()

    def seek(self, t_s: float) -> None:
        """Show the sample at ``t_s`` [s] from the demo start (clipped to the demo)."""
        with self._lock:
            self._cursor = float(np.clip(t_s, 0.0, self.duration))
        if self._active:  # keep the panel's slider in step (its echo is ignored)
            self._slider.value = round(self._cursor, 2)  # type: ignore[misc]  # viser: setter typed apart
        self._show()

    def play(self) -> None:
        if not self._active:
            return
        with self._lock:
            if self._cursor >= self.duration:
                self._cursor = 0.0
            self._playing = True
        self._play_button.label = "Pause"

    def pause(self) -> None:
        self._playing = False
        self._play_button.label = "Play"

    def live(self) -> None:
        """Leave replay; the next live frame redraws the scene."""
        with self._lock:
            self._playing = False
            self._active = False
        self._slider.disabled = True
        self._play_button.disabled = True
        self._play_button.label = "Play"
        self._live_button.disabled = True
        self._status.content = "Live view"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _show(self) -> None:
        with self._lock:
            if not self._active or len(self._t) == 0:
                return
            target = self._t[0] + self._cursor
            i = int(np.clip(np.searchsorted(self._t, target), 0, len(self._t) - 1))
            qpos = self._qpos[i]
        with self._draw_lock:
            view = self._view()
            if not self._active or len(qpos) != view.model.nq:  # left, or the scene changed
                return
            view.show_qpos(qpos)
            view.show_wrenches(None, None)

    def unless_active(self, draw: Callable[[], None]) -> bool:
        """Run a live-view ``draw`` unless a replay holds the view; returns whether it ran.

        Serialised with the replay's own drawing, so a live frame that was already being drawn when
        a demo is loaded or sought can never land on top of the replayed pose.
        """
        with self._draw_lock:
            if self._active:
                return False
            draw()
            return True

    def _on_load_click(self, event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
        demo_id = int(self._demo_number.value)
        try:
            self.load(demo_id)
        except Exception as exc:  # every failure becomes a message, never a dead GUI
            target = event.client if event.client is not None else self._server
            target.add_notification(
                "Cannot replay", f"demo {demo_id}: {exc}", color="red", auto_close_seconds=6
            )

    def _on_slider(self, _: viser.GuiEvent[viser.GuiSliderHandle[float]]) -> None:
        # The playback thread writes the slider rounded to 0.01 s: ignore its own echo.
        if abs(float(self._slider.value) - self._cursor) > 0.006:
            self.seek(float(self._slider.value))

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(self._period):
            now = time.monotonic()
            dt, last = now - last, now
            if not (self._active and self._playing):
                continue
            with self._lock:
                self._cursor = min(self._cursor + dt * float(self._speed.value), self.duration)
                done = self._cursor >= self.duration
            self._show()
            self._slider.value = round(self._cursor, 2)  # type: ignore[misc]  # viser: setter typed apart
            if done:
                self.pause()
