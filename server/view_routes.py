"""REST control of the 3D view's camera (``web.camera.CameraDirector`` via ``UiHandle.camera``).

``GET /api/view/camera`` says which preset was applied last and where screen-right points in
the world (of the view a person moved last), which the page needs to send pad and key input in
the camera's frame; ``PUT /api/view/camera`` applies a preset to every connected 3D view.
Without a 3D view the preset is remembered and its screen axes are still reported.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field

from server.state import app_state
from web.camera import CAMERA_PRESETS, CameraPreset, preset_offset, screen_right_of_offset


class CameraRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    preset: CameraPreset = Field(description="start, top, front (from −y), side (from +x), follow")


class CameraState(BaseModel):
    preset: str = Field(description="the preset applied last (a person may have orbited since)")
    presets: list[str]
    screen_right: list[float] = Field(description="unit world-xy vector pointing screen-right")
    live: bool = Field(description="a 3D view is running (presets move it)")


def _state(request: Request) -> dict[str, Any]:
    st = app_state(request)
    ui = st.ui
    if ui is not None:
        preset, right, live = ui.camera.preset, ui.camera.screen_right_xy(), True
    else:
        from web.scene_view import ViewConfig  # the start view's offset (mjviser: import late)

        preset = st.camera_preset
        right = screen_right_of_offset(preset_offset(preset, ViewConfig().camera_offset))
        live = False
    return {
        "preset": preset,
        "presets": list(CAMERA_PRESETS),
        "screen_right": [round(float(v), 6) for v in right],
        "live": live,
    }


def view_router() -> APIRouter:
    """``/api/view`` endpoints."""
    r = APIRouter(prefix="/api/view", tags=["view"])

    @r.get("/camera", response_model=CameraState)
    def get_camera(request: Request) -> dict[str, object]:
        return _state(request)

    @r.put("/camera", response_model=CameraState)
    def put_camera(body: CameraRequest, request: Request) -> dict[str, object]:
        st = app_state(request)
        ui = st.ui
        st.camera_preset = body.preset
        if ui is not None:
            ui.camera.apply(body.preset)
        return _state(request)

    return r
