"""Files into the catalogue: import demo and model files.

- ``POST /api/dataset/import`` (body: an HDF5 demo file, any number of demos, e.g. from
  ``bimanual demos generate``): the file goes through the checks every file found in the data
  folder goes through at start-up (``sim.dataset.load_demos``: schema, sizes, no links), then
  each demo is stored as its own catalogued file (``server.recording.store_demo``), as
  ``server.recovery`` splits a several-demo file. Nothing is catalogued unless all demos read.
- ``POST /api/models/import`` (body: a model ``.npz`` from ``bimanual train``): read with
  ``learning.registry.load_model`` (its own checks), then catalogued with the observation
  groups its inputs come from and no training demos.

Export (robomimic or LeRobot) is ``server.export_routes``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import TypeVar

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from server import schemas as s
from server.frames import InvalidCommandError
from server.recording import store_demo
from server.state import AppState, app_state
from server.storage import save_via_temp

DEMO_IMPORT_PATH = "/api/dataset/import"
MODEL_IMPORT_PATH = "/api/models/import"
UPLOAD_PATHS = (DEMO_IMPORT_PATH, MODEL_IMPORT_PATH)
"""Paths whose bodies are files (``ServerSettings.max_upload_bytes`` applies)."""
T = TypeVar("T")


class ImportFileError(InvalidCommandError):
    """An uploaded file is not a demo or model file this app can use (422)."""


class Imported(BaseModel):
    demo_ids: list[int] = Field(description="catalogue ids of the imported demos, in file order")


async def _spooled(request: Request, folder: Path, suffix: str) -> Path:
    """The request body written to a temporary file in ``folder`` (the caller removes it)."""
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=".import-", suffix=suffix, dir=folder)
    size = 0
    with os.fdopen(fd, "wb") as f:
        async for chunk in request.stream():
            size += len(chunk)
            f.write(chunk)
    if size == 0:
        Path(name).unlink(missing_ok=True)
        raise ImportFileError("the request body is empty: send the file's bytes as the body")
    return Path(name)


@contextlib.asynccontextmanager
async def _upload(
    request: Request, st: AppState, name: str, suffix: str, load: Callable[[Path], T], what: str
) -> AsyncIterator[T]:
    """The request body spooled to a temporary file, read by ``load`` (``ImportFileError`` if it
    cannot), the file removed afterwards."""
    tmp = await _spooled(request, st.catalog.data_dir / "imports", suffix)
    try:
        try:
            loaded = load(tmp)
        except Exception as exc:
            raise ImportFileError(f"{name}: not a usable {what} ({_reason(exc, tmp)})") from None
        yield loaded
    finally:
        tmp.unlink(missing_ok=True)


def transfer_router() -> APIRouter:
    """Import endpoints."""
    r = APIRouter(tags=["demos"], responses={c: {"model": s.ErrorBody} for c in (404, 507)})

    @r.post(DEMO_IMPORT_PATH, response_model=Imported, status_code=201)
    async def import_demos(request: Request, name: str = "upload.hdf5") -> dict[str, object]:
        from sim.dataset import load_demos

        st = app_state(request)
        async with _upload(request, st, name, ".hdf5", load_demos, "demo file") as demos:
            return {"demo_ids": [store_demo(st.catalog, demo).id for demo in demos]}

    @r.post(MODEL_IMPORT_PATH, response_model=s.Model, status_code=201)
    async def import_model(request: Request, name: str = "upload.npz") -> dict[str, object]:
        from learning.features import OBSERVE_GROUPS
        from learning.registry import load_model

        st = app_state(request)
        async with _upload(request, st, name, ".npz", load_model, "model file") as model:
            keys = {n.split("[", 1)[0] for n in model.observed}
            observe = tuple(g for g, key in OBSERVE_GROUPS.items() if key in keys)
            record = st.catalog.add_model(
                kind=model.kind, observe=observe, demo_ids=(), suffix=".npz"
            )
            try:
                save_via_temp(st.catalog.path_of(record.file), model.save, "the model file")
            except BaseException:
                st.catalog.forget_model(record.id)
                raise
            return record.to_json()

    return r


def _reason(exc: Exception, tmp: Path) -> str:
    """The loader's message without the temporary file's path."""
    return str(exc).replace(str(tmp), "the file").replace(tmp.name, "the file")
