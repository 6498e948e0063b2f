"""REST routes under ``/api`` (see docs/architecture.md, "Server ⇄ web contract").

Handlers that may wait for the world lock or the catalogue are plain ``def``, so FastAPI runs
them on its thread pool without blocking the event loop that serves the websockets. The reads the
page polls (health, scene, disturbance and the catalogue's lists) need neither: they build their
body from published state (the latest ``Frame``, the session config) or take the catalogue's
cached JSON (``server.listings``), on the event loop, with no hop through the (40-thread) pool
whose threads would also take the GIL from the sim thread, and are answered before FastAPI's
routing (``server.hot_reads``); so a burst of them neither queues nor slows the sim
(``python -m bench.load``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated

from fastapi import APIRouter, Path
from fastapi.responses import FileResponse

from server import schemas as s
from server.errors import NotFoundError
from server.frames import InvalidCommandError
from server.hot_reads import HotReads, json_bytes
from server.jobs import ProgressFn
from server.recording import load_demo, mark_demo_success
from server.state import AppState, State
from server.storage import need_space, save_via_temp
from sim.vocabulary import PUSH_DIRECTIONS, PUSH_TRIGGERS

Id = Annotated[int, Path(ge=1, le=2**62, description="catalogue id")]
MIN_TRAIN_DEMOS = 2
"""Fewest distinct demos a model is trained on (``learning.registry.train`` needs two)."""
_ERRORS: dict[int | str, dict[str, object]] = {
    code: {"model": s.ErrorBody} for code in (404, 409, 413, 507)
}


def _scene_json(st: AppState) -> dict[str, object]:
    c = st.session.config.scene
    return {
        "scene": c.scene,
        "tolerance_mm": c.resolved_tolerance_mm(),
        "start_margin_m": c.start_margin_m,
        "seed": c.seed,
    }


def api_router(hot: HotReads) -> APIRouter:
    """All REST endpoints; the page's polling reads are registered in ``hot`` too
    (``server.hot_reads``)."""
    r = APIRouter(prefix="/api", responses=_ERRORS)

    @hot.route(r, "/health", response_model=s.Health, tags=["session"])
    async def health(st: AppState) -> bytes:
        f = st.session.latest()
        return json_bytes(
            {
                "status": "ok",
                "sim_running": st.session.running,
                "t": float(f.t),
                "rtf": float(f.rtf),
                "scene": st.session.config.scene.scene,
                "ui": st.ui_port() is not None,  # the port itself is never revealed
                "spacemouse": st.spacemouse_status(),
            }
        )

    @hot.route(r, "/scene", response_model=s.Scene, tags=["session"])
    async def get_scene(st: AppState) -> bytes:
        return json_bytes(_scene_json(st))

    @r.put("/scene", response_model=s.Scene, tags=["session"])
    def put_scene(body: s.Scene, st: State) -> dict[str, object]:
        current = st.session.config.scene
        scene = replace(
            current,
            scene=body.scene,
            tolerance_mm=body.tolerance_mm,
            start_margin_m=body.start_margin_m,
            seed=body.seed,
        )
        scene.validate()
        st.change_scene(scene)
        return _scene_json(st)

    @r.post("/reset", response_model=s.Ok, tags=["session"])
    def reset(st: State, body: s.ResetRequest | None = None) -> dict[str, object]:
        st.session.reset(None if body is None else body.seed)
        return {"ok": True}

    # ---------------------------------------------------------------- demos
    @hot.route(r, "/demos", response_model=list[s.Demo], tags=["demos"])
    async def list_demos(st: AppState) -> bytes:
        return await st.listings.body("demos")

    @r.get("/demos/{demo_id}", response_model=s.Demo, tags=["demos"])
    def get_demo(demo_id: Id, st: State) -> dict[str, object]:
        return st.catalog.get_demo(demo_id).to_json()

    @r.get(
        "/demos/{demo_id}/file",
        tags=["demos"],
        response_class=FileResponse,
        responses={200: {"content": {"application/x-hdf5": {}}}},
    )
    def demo_file(demo_id: Id, st: State) -> FileResponse:
        cat = st.catalog
        record = cat.get_demo(demo_id)
        path = cat.path_of(record.file)  # never a link (UnsafePathError → 409)
        if not path.is_file():
            raise NotFoundError(f"demo {demo_id}: its file is missing from the data folder")
        return FileResponse(
            path,
            media_type="application/x-hdf5",
            filename=f"demo_{record.id:06d}.hdf5",
        )

    @r.delete("/demos/{demo_id}", response_model=s.Demo, tags=["demos"])
    def delete_demo(demo_id: Id, st: State) -> dict[str, object]:
        return st.catalog.delete_demo(demo_id).to_json()

    @r.patch("/demos/{demo_id}", response_model=s.Demo, tags=["demos"])
    def patch_demo(demo_id: Id, body: s.DemoPatch, st: State) -> dict[str, object]:
        return mark_demo_success(st.catalog, demo_id, body.success).to_json()

    # ------------------------------------------------------------ recording
    @r.post("/recording/start", response_model=s.RecordingState, tags=["recording"])
    def start_recording(st: State, body: s.RecordingStart | None = None) -> dict[str, object]:
        session = st.session
        body = body or s.RecordingStart()
        session.start_recording(body.operator, stop_on_success=body.stop_on_success)
        f = session.latest()
        return {"recording": True, "n_samples": f.n_samples, "rec_duration": f.rec_duration}

    @r.post("/recording/stop", response_model=s.Demo, tags=["recording"])
    def stop_recording(st: State) -> dict[str, object]:
        return st.session.stop_recording().to_json()

    @r.post("/recording/discard", response_model=s.Ok, tags=["recording"])
    def discard_recording(st: State) -> dict[str, object]:
        st.session.discard_recording()
        return {"ok": True}

    # --------------------------------------------------------------- models
    @hot.route(r, "/models", response_model=list[s.Model], tags=["models"])
    async def list_models(st: AppState) -> bytes:
        return await st.listings.body("models")

    @r.post("/models", response_model=s.JobRef, status_code=202, tags=["models"])
    def train_model(body: s.TrainRequest, st: State) -> dict[str, object]:
        demo_ids = tuple(dict.fromkeys(body.demo_ids))
        for i in demo_ids:
            st.catalog.get_demo(i)  # 404 now rather than a failed job later
        if len(demo_ids) < MIN_TRAIN_DEMOS:  # every model kind fits across demos
            raise InvalidCommandError(
                f"demo_ids: training needs at least {MIN_TRAIN_DEMOS} demos,"
                f" got {len(demo_ids)} (ids {list(demo_ids)}); record or pick another demo"
            )
        observe = tuple(dict.fromkeys(body.observe))

        def job(progress: ProgressFn) -> int:
            from learning.registry import train

            demos = [load_demo(st.catalog, i) for i in demo_ids]
            progress(0.05)
            model = train(
                body.kind, demos, observe=observe, progress=lambda p: progress(0.05 + 0.9 * p)
            )
            record = st.catalog.add_model(
                kind=body.kind, observe=observe, demo_ids=demo_ids, suffix=".npz"
            )
            try:
                save_via_temp(st.catalog.path_of(record.file), model.save, "the model file")
            except BaseException:
                st.catalog.forget_model(record.id)
                raise
            return record.id

        need_space(st.catalog.data_dir / "models", 0, "a new model file")  # 507 now, not later
        return {"job_id": st.jobs.submit(job).id}

    @r.get("/jobs/{job_id}", response_model=s.JobState, tags=["models"])
    def get_job(job_id: Id, st: State) -> dict[str, object]:
        return st.jobs.get(job_id).to_json()

    @r.delete("/models/{model_id}", response_model=s.Model, tags=["models"])
    def delete_model(model_id: Id, st: State) -> dict[str, object]:
        if st.session.run_model_id == model_id:
            st.stop_run()
        return st.catalog.delete_model(model_id).to_json()

    # ----------------------------------------------------------------- runs
    @r.post("/runs", response_model=s.Run, tags=["runs"])
    def start_run(body: s.RunRequest, st: State) -> dict[str, object]:
        return st.start_run(body.model_id).to_json()

    @r.post("/runs/stop", response_model=s.Run | None, tags=["runs"])
    def stop_run(st: State) -> dict[str, object] | None:
        record = st.stop_run()
        return None if record is None else record.to_json()

    @hot.route(r, "/runs", response_model=list[s.Run], tags=["runs"])
    async def list_runs(st: AppState) -> bytes:
        return await st.listings.body("runs")

    # ---------------------------------------------------------- disturbance
    @hot.route(r, "/disturbance", response_model=s.Disturbances, tags=["disturbance"])
    async def disturbances(st: AppState) -> bytes:
        session = st.session
        c = session.config
        return json_bytes(
            {  # the tighter of the session's limits and the request schema's
                "max_push_n": float(min(c.max_push_n, s.PUSH_CEILING_N)),
                "max_push_s": float(min(c.max_push_s, s.PUSH_CEILING_S)),
                "directions": list(PUSH_DIRECTIONS),
                "triggers": list(PUSH_TRIGGERS),
                "obstruction": bool(session.world.obstruction),
                "push_armed": session.teleop.armed.armed,
            }
        )

    @r.post("/disturbance/push", response_model=s.Ok, tags=["disturbance"])
    def push(body: s.PushRequest, st: State) -> dict[str, object]:
        st.session.push(
            body.target,
            force_n=body.force_n,
            duration_s=body.duration_s,
            direction=body.direction,
            trigger=body.trigger,
        )
        return {"ok": True}

    @r.delete("/disturbance/push", response_model=s.Disarmed, tags=["disturbance"])
    def cancel_armed_push(st: State) -> dict[str, object]:
        return {"was_armed": st.session.cancel_armed_push()}

    @r.post("/disturbance/obstruction", response_model=s.Ok, tags=["disturbance"])
    def obstruction(body: s.ObstructionRequest, st: State) -> dict[str, object]:
        st.session.set_obstruction(body.enabled)
        return {"ok": True}

    return r
