"""GET /api/gaits (the table), /api/gaits/{gait_id} (one gait in full) and its CSV."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from gaitlib.library.export import to_csv
from gaitlib.library.reader import Gait, GaitNotFound, LibraryError
from gaitlib.library.schema import STATUSES
from gaitlib.server import models as M
from gaitlib.server.documents import ROW_FIELDS, csv_response, encode, gait_doc, json_response, rows
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.exports import FORMAT_DOC, check_format, gait_export
from gaitlib.server.holder import LoadedLibrary
from gaitlib.server.state import app_state

router = APIRouter()

MAX_LIMIT = 10000
LIST_PARAMS = ("family", "status", "walks", "sort", "order", "limit", "offset")


def _check_list(fams: list[str], family: str | None, status: str | None, sort: str, order: str) -> None:
    """422 naming the list parameter that is not valid, and what is."""
    if family is not None and family not in fams:
        raise ApiError(422, f"family {family!r} is unknown; valid: {fams}", "family")
    if status is not None and status not in STATUSES:
        raise ApiError(422, f"status {status!r} is unknown; valid: {list(STATUSES)}", "status")
    if sort not in ROW_FIELDS or sort == "grid":
        valid = [f for f in ROW_FIELDS if f != "grid"]
        raise ApiError(422, f"sort {sort!r} is not a sortable field; valid: {valid}", "sort")
    if order not in ("asc", "desc"):
        raise ApiError(422, f"order {order!r} must be 'asc' or 'desc'", "order")


@router.get("/api/gaits", response_model=M.GaitListOut, responses=ERRORS, tags=["gaits"])
async def list_gaits(
    request: Request,
    family: str | None = Query(None, description="Only this family"),
    status: str | None = Query(None, description=f"Only this status: one of {list(STATUSES)}"),
    walks: bool | None = Query(None, description="true: only the gaits that walked in their simulation; "
                                                 "false: every other gait (fell, not simulated, not solved)"),
    sort: str = Query("gait_id", description=f"Sort by this row field: one of {list(ROW_FIELDS)}"),
    order: str = Query("asc", description="asc or desc"),
    limit: int = Query(1000, ge=1, le=MAX_LIMIT),
    offset: int = Query(0, ge=0),
) -> Response:
    """Gaits with their figures (solve time, peak torque, residual, simulation result)."""
    only(request, LIST_PARAMS)
    with app_state(request).holder.lease() as v:
        _check_list(v.library.families(), family, status, sort, order)
        found = [r for r in rows(v) if (family is None or r["family"] == family)
                 and (status is None or r["status"] == status) and (walks is None or (r["walked"] is True) == walks)]
        present = [r for r in found if r[sort] is not None]
        absent = [r for r in found if r[sort] is None]  # nulls last in both orders
        present.sort(key=lambda r: (r[sort], r["gait_id"]), reverse=order == "desc")
        found = present + absent
        return json_response({"total": len(found), "gaits": found[offset:offset + limit]})


def _gait(v: LoadedLibrary, gait_id: str) -> Gait:
    if gait_id not in v.library:
        raise ApiError(404, f"no gait {gait_id!r} in the library ({len(v.library)} gaits; list them at "
                            "/api/gaits)", "gait_id")
    try:
        return v.library.get_shared(gait_id)
    except GaitNotFound as e:
        raise ApiError(404, str(e), "gait_id") from None
    except LibraryError as e:
        raise ApiError(503, f"the library file is damaged: {e}", "gait_id") from None


@router.get("/api/gaits/{gait_id}", response_model=M.GaitOut, responses=ERRORS, tags=["gaits"])
async def get_gait(request: Request, gait_id: str, fmt: str | None = Query(None, alias="format", description=FORMAT_DOC),
                   rate_hz: float = Query(100.0, description="With format: the rate, Hz, in [1, 10000]")) -> Response:
    """One gait in full: spec, figures, knots and the uniformly sampled trajectory (or, with
    ``format``, its exact trajectory at ``rate_hz`` in that controller format)."""
    only(request, ("format", "rate_hz") if check_format(fmt) else ())
    with app_state(request).holder.lease() as v:
        if fmt is not None:
            return gait_export(v.library, _gait(v, gait_id), fmt, rate_hz)
        def make() -> bytes:
            return encode(gait_doc(_gait(v, gait_id)))

        body = v.cache.get_or_make(("gait", gait_id), make)
        return Response(body, media_type="application/json")


@router.get("/api/gaits/{gait_id}/csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
            response_class=Response, tags=["gaits"])
async def get_gait_csv(request: Request, gait_id: str) -> Response:
    """The stored samples of a gait as CSV (columns in server/API.md)."""
    only(request, ())
    with app_state(request).holder.lease() as v:
        g = _gait(v, gait_id)
        if g.samples is None:
            raise ApiError(409, f"gait {gait_id!r} is {g.status} and has no samples stored"
                           + (f": {g.reason}" if g.reason else ""), "gait_id")
        s = g.samples
        try:
            text = to_csv(s)
        except ValueError as e:
            raise ApiError(503, f"gait {gait_id!r} is stored inconsistently: {e}", "gait_id") from None
        return csv_response(text, gait_id)
