"""REST of the predicted-path ghost and of the phase along a replay.

``GET /api/ghost`` reports the ghost (``server.ghost.GhostService.status``); ``POST /api/ghost``
switches it on for a catalogued model or off. ``GET /api/replay/phase?model_id=`` gives the phase
the model infers along the replayed demo (``server.phase_traces``): ``pending`` until the
background job is done, then the whole trace (the page draws it on the scrubber); a replayed
policy run answers with the phase trace stored with it (``server.run_traces``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

from server import schemas as s
from server.ghost import GhostService, GhostUnavailableError
from server.session import SessionStateError
from server.state import AppState, State

if TYPE_CHECKING:
    from learning.ghost import PredictedPath

_ERRORS: dict[int | str, dict[str, object]] = {
    404: {"model": s.ErrorBody},
    409: {"model": s.ErrorBody},
}


class GhostRequest(s._Strict):
    enabled: bool = Field(description="draw the ghost (true) or hide it (false)")
    model_id: s.CatalogId | None = Field(
        default=None, description="the enbip model whose prediction is drawn; needed to enable"
    )


class GhostStatus(BaseModel):
    enabled: bool
    model_id: int | None
    updates: int = Field(description="filter steps since the ghost was switched on")
    sim_t: float | None = Field(description="sim time of the last observation filtered [s]")
    hidden: str | None = Field(description="why no path is drawn now (None: drawn)")
    error: str | None
    rate_hz: float = Field(description="updates per second of wall time (at most)")
    path: dict[str, object] | None = Field(
        description="mean (n, 3) [m], band 2σ_max (n,) [m], phase_mean, phase_std, source"
    )


class PhaseAnswer(BaseModel):
    status: str = Field(description="pending, done or failed")
    source: str = Field(description="what the trace is of: demo (filtered now) or run (stored)")
    source_id: int
    model_id: int
    error: str | None
    trace: dict[str, list[float | None]] | None = Field(
        description="t [s] from the first sample, phase_mean, phase_std (each (N,); None: no phase)"
    )


def install_ghost(state: AppState) -> GhostService:
    """Start the ghost service of ``state.session``; its paths go to the 3D view when it runs."""
    ghost = GhostService(state.session)

    def draw(path: PredictedPath | None) -> None:
        ui = state.ui
        if ui is not None:
            ui.show_ghost(None if path is None else path.mean, None if path is None else path.band)

    ghost.sinks.append(draw)
    return ghost


def _ghost(st: AppState) -> GhostService:
    if st.ghost is None:
        raise SessionStateError("the ghost service is not running")
    return st.ghost


def ghost_router() -> APIRouter:
    """``/api/ghost`` and ``/api/replay/phase``."""
    r = APIRouter(prefix="/api", tags=["ghost"], responses=_ERRORS)

    @r.get("/ghost", response_model=GhostStatus)
    def status(st: State) -> dict[str, object]:
        return _ghost(st).status()

    @r.post("/ghost", response_model=GhostStatus)
    def switch(body: GhostRequest, st: State) -> dict[str, object]:
        ghost = _ghost(st)
        if not body.enabled:
            ghost.disable()
            return ghost.status()
        if body.model_id is None:
            raise GhostUnavailableError("model_id: expected the id of an enbip model, got none")
        from learning.registry import load_model

        record = st.catalog.get_model(body.model_id)  # 404 for an unknown id
        ghost.enable(load_model(st.catalog.path_of(record.file)), model_id=body.model_id)
        return ghost.status()

    @r.get("/replay/phase", response_model=PhaseAnswer, tags=["replay"])
    def replay_phase(
        st: State,
        model_id: Annotated[
            int | None, Query(ge=1, le=2**62, description="model id (a demo's replay)")
        ] = None,
    ) -> dict[str, object]:
        ui = st.ui
        replay = None if ui is None else ui.replay
        if replay is not None and replay.run_id is not None:  # a run carries its own trace
            run = st.catalog.get_run(replay.run_id)
            traces = st.session.run_traces
            assert traces is not None  # the app's session has a catalogue
            trace = traces.phase(run.id)
            return {"status": "done", "source": "run", "source_id": run.id,
                    "model_id": run.model_id, "error": None, "trace": trace}  # fmt: skip
        if replay is None or replay.demo_id is None:
            raise SessionStateError("nothing is being replayed: POST /api/replay first")
        if model_id is None:
            raise SessionStateError("model_id: expected the enbip model whose phase is shown")
        st.catalog.get_model(model_id)  # 404 for an unknown id
        assert st.phases is not None
        return st.phases.get(replay.demo_id, model_id)

    return r
