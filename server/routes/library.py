"""GET /api/library: provenance, counts and the coverage of every family's grid."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response
from gaitlib.server import models as M
from gaitlib.server.documents import json_response, library_doc
from gaitlib.server.errors import ERRORS, only
from gaitlib.server.state import app_state

router = APIRouter()


@router.get("/api/library", response_model=M.LibraryOut, responses=ERRORS, tags=["library"])
async def library_summary(request: Request) -> Response:
    """Provenance, counts per status and the coverage of every family's grid (with failure reasons)."""
    only(request, ())
    st = app_state(request)
    with st.holder.lease() as v:
        doc = v.memo.get("library")
        return json_response(doc if doc is not None else await st.reads.run(v, lambda: library_doc(v)))
