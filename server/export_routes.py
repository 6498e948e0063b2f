"""``POST /api/dataset/export``: catalogued demos as one dataset download.

The body names the demos (catalogue ids, in episode order, each exported once) and the format:

- ``robomimic`` (default): one HDF5 file in robomimic's layout (``data/demo_<i>``,
  ``mask/successful`` from the catalogue's ok marks; ``sim.dataset.encode_demos``), the format
  ``bimanual demos generate`` writes and ``POST /api/dataset/import`` reads. Its demos must come
  from one scene (one file's arrays share their widths).
- ``lerobot``: a zip of a LeRobot v3.0 dataset folder (``sim.lerobot_export``), unpacked and
  loaded with ``LeRobotDataset(repo_id, root=DIR)``; its demos must share their recording rate
  and arms.

Demos that cannot share one dataset answer 422, an unknown id 404; nothing is kept on the
server. The route changes nothing, so the driver seat does not gate it (``server.seat_gate``).
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from fastapi import APIRouter
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field

from server import schemas as s
from server.frames import InvalidCommandError
from server.state import State

if TYPE_CHECKING:
    from sim.dataset import Demo

EXPORT_PATH = "/api/dataset/export"
MAX_EXPORT_DEMOS = 1000
"""Most demos one export request may name."""
ExportFormat = Literal["robomimic", "lerobot"]
"""Dataset formats of the export: robomimic HDF5 or a zipped LeRobot v3.0 folder."""
EXPORT_FORMATS: tuple[ExportFormat, ...] = get_args(ExportFormat)


class DemoExport(BaseModel):
    """Which demos to export, and how."""

    model_config = ConfigDict(extra="forbid")
    demo_ids: list[s.CatalogId] = Field(min_length=1, max_length=MAX_EXPORT_DEMOS,
                                        description="catalogue ids, in episode order")  # fmt: skip
    format: ExportFormat = Field(
        "robomimic", description="robomimic: one HDF5 file; lerobot: a zipped LeRobot v3.0 folder"
    )


def _robomimic(demos: Sequence[Demo], ids: Sequence[int]) -> Response:
    from sim.dataset import encode_demos

    scenes = {str(d.attrs.get("scene")) for d in demos}
    if len(scenes) > 1:  # one file's demos share their arrays' widths (robomimic)
        raise InvalidCommandError(
            f"demo_ids: the demos come from different scenes {sorted(scenes)};"
            " export the demos of one scene at a time"
        )
    filename = f"demos_{ids[0]}-{ids[-1]}_{len(ids)}.hdf5"
    return _download(encode_demos(demos), "application/x-hdf5", filename)


def _lerobot(demos: Sequence[Demo]) -> Response:
    from sim.lerobot_export import ExportError, export_lerobot

    with tempfile.TemporaryDirectory(prefix="bimanual-export-") as tmp:
        root = Path(tmp) / "lerobot"
        try:
            export_lerobot(demos, root)
        except ExportError as exc:
            raise InvalidCommandError(str(exc)) from None
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
    return _download(buf.getvalue(), "application/zip", f"lerobot_{len(demos)}_demos.zip")


def _download(content: bytes, media_type: str, filename: str) -> Response:
    headers = {"Content-Disposition": f'attachment; filename="{filename}"'}
    return Response(content, media_type=media_type, headers=headers)


def export_router() -> APIRouter:
    """``POST /api/dataset/export``."""
    r = APIRouter(tags=["demos"])

    @r.post(
        EXPORT_PATH,
        response_class=Response,
        responses={
            200: {"content": {"application/x-hdf5": {}, "application/zip": {}}},
            404: {"model": s.ErrorBody},
        },
    )
    def export(body: DemoExport, st: State) -> Response:
        from server.recording import load_demo

        ids = list(dict.fromkeys(body.demo_ids))  # each episode once
        demos = [load_demo(st.catalog, i) for i in ids]  # 404 names an unknown id
        return _robomimic(demos, ids) if body.format == "robomimic" else _lerobot(demos)

    return r
