"""GET /api/viewer: where the viser 3D viewer listens."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response
from gaitlib.server import models as M
from gaitlib.server.documents import json_response
from gaitlib.server.errors import only
from gaitlib.server.state import app_state

router = APIRouter()


@router.get("/api/viewer", response_model=M.ViewerOut, tags=["viewer"])
async def viewer_info(request: Request) -> Response:
    """Where the viser 3D viewer listens (null when the server runs without it)."""
    only(request, ())
    return json_response({"url": app_state(request).viewer_url(request)})
