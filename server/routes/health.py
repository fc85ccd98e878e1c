"""GET /api/health: liveness and which version of the library file is served."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response
from gaitlib.server import models as M
from gaitlib.server.documents import json_response
from gaitlib.server.errors import ERRORS, only
from gaitlib.server.state import app_state

router = APIRouter()


@router.get("/api/health", response_model=M.HealthOut, responses=ERRORS, tags=["library"])
async def health(request: Request) -> Response:
    """Liveness and which version of the library file is served."""
    only(request, ())
    st = app_state(request)
    with st.holder.lease() as v:  # reads nothing from the file: it answers while a read is stuck
        p = v.library.provenance
        return json_response({"status": "ok", "library": v.library.path.name, "n_gaits": v.n_gaits,
                              "generation": v.generation, "loaded_at": v.loaded_at, "created": p["created"],
                              "reload_error": st.holder.reload_error, "viewer_url": st.viewer_url(request)})
