"""GET /api/gaits (the table), /api/gaits/{gait_id} (one gait in full) and its CSV."""

from __future__ import annotations

from functools import partial

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from gaitlib.generator.families import FAMILIES
from gaitlib.library.export import to_csv
from gaitlib.library.gait import Gait
from gaitlib.library.reader import GaitNotFound, LibraryError
from gaitlib.library.schema import STATUSES
from gaitlib.server import models as M
from gaitlib.server.documents import ROW_FIELDS, csv_response, encode, gait_doc, rows
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.exports import FORMAT_DOC, check_format, gait_export
from gaitlib.server.holder import LoadedLibrary
from gaitlib.server.state import app_state

router = APIRouter()

MAX_LIMIT = 10000
LIST_PARAMS = ("family", "status", "walks", "sort", "order", "limit", "offset")
SORTABLE = tuple(f for f in ROW_FIELDS if f != "grid")  # a grid is a dict: no order


def _check_list(fams: list[str], family: str | None, status: str | None, sort: str, order: str) -> None:
    """422 naming the list parameter that is not valid, and what is."""
    if family is not None and family not in fams:
        raise ApiError(422, f"family {family!r} is unknown; valid: {fams}", "family")
    if status is not None and status not in STATUSES:
        raise ApiError(422, f"status {status!r} is unknown; valid: {list(STATUSES)}", "status")
    if sort not in SORTABLE:
        raise ApiError(422, f"sort {sort!r} is not a sortable field; valid: {list(SORTABLE)}", "sort")
    if order not in ("asc", "desc"):
        raise ApiError(422, f"order {order!r} must be 'asc' or 'desc'", "order")


@router.get("/api/gaits", response_model=M.GaitListOut, responses=ERRORS, tags=["gaits"])
async def list_gaits(
    request: Request,
    family: str | None = Query(None, description="Only this family", json_schema_extra={"enum": list(FAMILIES)}),
    status: str | None = Query(None, description=f"Only this status: one of {list(STATUSES)}",
                               json_schema_extra={"enum": list(STATUSES)}),
    walks: bool | None = Query(None, description="true: only the gaits that walked in their simulation; "
                                                 "false: every other gait (fell, not simulated, not solved)"),
    sort: str = Query("gait_id", description=f"Sort by this row field: one of {list(SORTABLE)}",
                      json_schema_extra={"enum": list(SORTABLE)}),
    order: str = Query("asc", description="asc or desc", json_schema_extra={"enum": ["asc", "desc"]}),
    limit: int = Query(1000, ge=1, le=MAX_LIMIT),
    offset: int = Query(0, ge=0),
) -> Response:
    """Gaits with their figures (solve time, peak torque, residual, simulation result)."""
    only(request, LIST_PARAMS)
    st = app_state(request)
    with st.holder.lease() as v:
        _check_list(v.library.families(), family, status, sort, order)
        key = ("table", family, status, walks, sort, order, limit, offset)
        recipe = partial(_table, family, status, walks, sort, order, limit, offset)
        return Response(await st.reads.cached(v, key, recipe), media_type="application/json")


def _table(family: str | None, status: str | None, walks: bool | None, sort: str, order: str, limit: int,
           offset: int, v: LoadedLibrary) -> bytes:
    """The table's answer (a recipe: module-level, so the checker can replay it on the next version)."""
    found = [r for r in rows(v) if (family is None or r["family"] == family) and (
        status is None or r["status"] == status) and (walks is None or (r["walked"] is True) == walks)]
    present = [r for r in found if r[sort] is not None]
    absent = [r for r in found if r[sort] is None]  # nulls last in both orders
    present.sort(key=lambda r: (r[sort], r["gait_id"]), reverse=order == "desc")
    found = present + absent
    return encode({"total": len(found), "gaits": found[offset:offset + limit]})


def _gait_body(gait_id: str, v: LoadedLibrary) -> bytes:
    """One gait's answer (a recipe, like :func:`_table`)."""
    return encode(gait_doc(_gait(v, gait_id)))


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
    st = app_state(request)
    with st.holder.lease() as v:
        if fmt is not None:  # read and encoded in the read pool, like every library read
            return await st.reads.run(v, lambda: gait_export(v.library, _gait(v, gait_id), fmt, rate_hz))
        body = await st.reads.cached(v, ("gait", gait_id), partial(_gait_body, gait_id))
        return Response(body, media_type="application/json")


@router.get("/api/gaits/{gait_id}/csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
            response_class=Response, tags=["gaits"])
async def get_gait_csv(request: Request, gait_id: str) -> Response:
    """The stored samples of a gait as CSV (columns in server/API.md)."""
    only(request, ())
    st = app_state(request)

    def make() -> str:
        g = _gait(v, gait_id)
        if g.samples is None:
            raise ApiError(409, f"gait {gait_id!r} is {g.status} and has no samples stored"
                           + (f": {g.reason}" if g.reason else ""), "gait_id")
        try:
            return to_csv(g.samples)
        except ValueError as e:
            raise ApiError(503, f"gait {gait_id!r} is stored inconsistently: {e}", "gait_id") from None

    with st.holder.lease() as v:
        return csv_response(await st.reads.run(v, make), gait_id)
