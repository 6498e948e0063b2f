"""REST control of the 3D view's demo replay (``web.replay.ReplayPanel`` via ``UiHandle.replay``).

``POST /api/replay`` loads a catalogued demo or finished policy run (``server.run_traces``;
shown paused at its first sample),
``POST /api/replay/control`` plays, pauses, seeks, sets the speed or goes back to live, and
``GET /api/replay`` reports the replay state. All answer 409 while the 3D view is not running.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fastapi import APIRouter

from server import schemas as s
from server.session import SessionStateError
from server.state import AppState, State

if TYPE_CHECKING:
    from web.replay import ReplayPanel

_ERRORS: dict[int | str, dict[str, object]] = {
    404: {"model": s.ErrorBody},
    409: {"model": s.ErrorBody},
}


class ReplayUnavailableError(SessionStateError):
    """The replay cannot do what was asked (no 3D view, or the demo cannot be replayed)."""


def _replay(st: AppState) -> ReplayPanel:
    ui = st.ui
    if ui is None:
        why = f" ({st.ui_error})" if st.ui_error else ""
        raise ReplayUnavailableError(f"the 3D view is not running{why}; replay needs it")
    return ui.replay


def replay_router() -> APIRouter:
    """``/api/replay`` endpoints."""
    r = APIRouter(prefix="/api/replay", tags=["replay"], responses=_ERRORS)

    @r.get("", response_model=s.ReplayStatus)
    def status(st: State) -> dict[str, object]:
        return _replay(st).status()

    @r.post("", response_model=s.ReplayStatus)
    def load(body: s.ReplayLoad, st: State) -> dict[str, object]:
        from web.replay import ReplayError

        replay = _replay(st)
        try:
            if body.run_id is not None:
                st.catalog.get_run(body.run_id)  # 404 for an unknown id
                replay.load_run(body.run_id)
            else:
                assert body.demo_id is not None  # the request model guarantees one of them
                st.catalog.get_demo(body.demo_id)  # 404 for an unknown id
                replay.load(body.demo_id)
        except ReplayError as exc:
            raise ReplayUnavailableError(str(exc)) from None
        return replay.status()

    @r.post("/control", response_model=s.ReplayStatus)
    def control(body: s.ReplayControl, st: State) -> dict[str, object]:
        replay = _replay(st)
        if body.speed is not None:
            replay.set_speed(body.speed)
        if body.action == "live":
            replay.live()
            return replay.status()
        if not replay.active:
            raise ReplayUnavailableError("no demo loaded: POST /api/replay {demo_id} first")
        if body.action == "play":
            replay.play()
        elif body.action == "pause":
            replay.pause()
        else:
            assert body.t is not None  # the request model guarantees it
            replay.seek(body.t)
        return replay.status()

    return r
