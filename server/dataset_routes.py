"""The dataset as a whole: ``GET /api/dataset`` (per-demo quality figures and a summary,
``server.demo_quality``)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from server import schemas as s
from server.demo_quality import dataset_summary, to_json
from server.state import app_state


class DemoQualityRow(BaseModel):
    id: int
    inserted: bool | None = Field(description="all grommets seated at the end")
    duration_s: float
    path_m: float = Field(description="bracket path length [m]")
    ldlj: float | None = Field(description="log dimensionless jerk (higher = smoother)")
    peak_force_n: float
    mean_force_n: float
    error: str | None = Field(description="why the file could not be read")


class DatasetSummary(BaseModel):
    n_demos: int
    n_ok: int
    n_inserted: int
    total_s: float
    mean_duration_s: float | None
    mean_path_m: float | None
    mean_ldlj: float | None
    mean_peak_force_n: float | None
    n_unreadable: int


class Dataset(BaseModel):
    demos: list[DemoQualityRow]
    summary: DatasetSummary


def dataset_router() -> APIRouter:
    """``/api/dataset`` endpoints."""
    r = APIRouter(prefix="/api/dataset", tags=["demos"], responses={404: {"model": s.ErrorBody}})

    @r.get("", response_model=Dataset)
    def dataset(request: Request) -> dict[str, object]:
        st = app_state(request)
        rows = st.quality.rows(st.catalog)
        ok = {d.id: d.success for d in st.catalog.list_demos()}
        return {"demos": [to_json(x) for x in rows], "summary": dataset_summary(rows, ok)}

    return r
