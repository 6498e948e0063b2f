"""``POST /api/demos/export``: catalogued demos as a LeRobot dataset, one zip download.

The body names the demos (catalogue ids, in episode order) and the format (``lerobot``); the
answer is ``application/zip`` holding the dataset folder (``sim.lerobot_export``), unpacked and
loaded with ``LeRobotDataset(repo_id, root=DIR)``. Demos that cannot share one dataset (mixed
recording rates or arm sets) answer 422 and nothing is kept on the server.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path
from typing import Literal

from fastapi import APIRouter
from fastapi.responses import Response
from pydantic import BaseModel, Field

from server import schemas as s
from server.frames import InvalidCommandError
from server.state import State
from server.transfer import MAX_EXPORT_DEMOS


class DemoExport(BaseModel):
    """Which demos to export, and how."""

    demo_ids: list[s.CatalogId] = Field(min_length=1, max_length=MAX_EXPORT_DEMOS,
                                        description="catalogue ids, in episode order")  # fmt: skip
    format: Literal["lerobot"] = Field("lerobot", description="dataset format")


def export_router() -> APIRouter:
    """``/api/demos/export``."""
    r = APIRouter(prefix="/api/demos", tags=["demos"])

    @r.post(
        "/export",
        response_class=Response,
        responses={200: {"content": {"application/zip": {}}}, 404: {"model": s.ErrorBody}},
    )
    def export(body: DemoExport, st: State) -> Response:
        from server.recording import load_demo
        from sim.lerobot_export import ExportError, export_lerobot

        ids = list(dict.fromkeys(body.demo_ids))  # each episode once, as the robomimic export
        demos = [load_demo(st.catalog, i) for i in ids]  # 404 for an unknown id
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
        disposition = f'attachment; filename="lerobot_{len(demos)}_demos.zip"'
        headers = {"Content-Disposition": disposition}
        return Response(buf.getvalue(), media_type="application/zip", headers=headers)

    return r
