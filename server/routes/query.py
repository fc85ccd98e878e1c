"""GET /api/query and /api/query.csv: an interpolated gait at a point of a family's grid."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from gaitlib.library.export import trajectory_csv
from gaitlib.library.interpolate import RATE_RANGE, Blend, CellNotSolved, QueryError, query
from gaitlib.library.reader import LibraryError
from gaitlib.server import models as M
from gaitlib.server.documents import blend_doc, csv_response, encode, json_response
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.holder import LoadedLibrary
from gaitlib.server.state import app_state
from starlette.concurrency import run_in_threadpool

router = APIRouter()

QUERY_PARAMS = ("family", "speed", "rise", "gap", "rate_hz", "feasibility")


def query_point(
    family: str | None = Query(None, description="The terrain family (see /api/library)"),
    speed: float | None = Query(None, description="Forward speed, m/s, within the family's speed axis"),
    rise: float | None = Query(None, description="Stairs: rise per step, m (negative: down)"),
    gap: float | None = Query(None, description="Piles: gap between piles, m"),
    rate_hz: float = Query(100.0, description=f"Output rate, Hz, in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}]"),
) -> dict[str, Any]:
    """The parameters of an interpolated lookup (shared by /api/query and /api/query.csv)."""
    return {"family": family, "speed": speed, "rise": rise, "gap": gap, "rate_hz": rate_hz}


def _blend(v: LoadedLibrary, family: str | None, speed: float | None, rise: float | None,
           gap: float | None, rate_hz: float) -> Blend:
    fams = v.library.families()
    if family is None:
        raise ApiError(422, f"family is required; valid: {fams}", "family")
    params = {k: x for k, x in (("rise", rise), ("gap", gap)) if x is not None}
    if speed is None:
        axes = {a.name: a for a in v.library.axes(family)} if family in fams else {}
        rng = f" (valid range [{axes['speed'].range[0]:g}, {axes['speed'].range[1]:g}] m/s)" \
            if "speed" in axes else ""
        raise ApiError(422, f"speed is required{rng}", "speed")
    try:
        return query(v.library, family, params, speed, rate_hz)
    except CellNotSolved as e:
        raise ApiError(409, str(e)) from None
    except QueryError as e:
        raise ApiError(422, str(e), e.field) from None
    except LibraryError as e:
        raise ApiError(503, f"the library file is damaged: {e}") from None


def _feasibility(b: Blend) -> dict[str, Any]:
    from gaitlib.generator.check import trajectory_residual

    return trajectory_residual(b.q_names, b.u_names, b.q, b.v, b.vdot, b.u, b.forces)


@router.get("/api/query", response_model=M.QueryOut, responses=ERRORS, tags=["query"])
async def query_gait(
    request: Request,
    point: Annotated[dict, Depends(query_point)],
    feasibility: bool = Query(False, description="Also compute the blend's dynamics residual (slower)"),
) -> Response:
    """An interpolated gait: the solved gaits at the corners of the grid cell, blended in phase."""
    only(request, QUERY_PARAMS)
    st = app_state(request)
    with st.holder.lease() as v:
        key = ("query", *point.values())
        if not feasibility:
            return Response(v.cache.get_or_make(key, lambda: encode(blend_doc(_blend(v, **point)))),
                            media_type="application/json")
        b = _blend(v, **point)
    doc = blend_doc(b)
    async with st.checker_slots:  # the checker is CPU-bound: at most two at a time
        try:
            doc["feasibility"] = await run_in_threadpool(_feasibility, b)
        except Exception as e:  # e.g. the solver stack is not installed, or names Drake does not know
            raise ApiError(503, f"the feasibility check is unavailable: {type(e).__name__}: {e}",
                           "feasibility") from None
    return json_response(doc)


@router.get("/api/query.csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
            response_class=Response, tags=["query"])
async def query_csv(request: Request, point: Annotated[dict, Depends(query_point)]) -> Response:
    """The interpolated gait as CSV for controllers (columns in server/API.md)."""
    only(request, QUERY_PARAMS[:-1])
    with app_state(request).holder.lease() as v:
        b = _blend(v, **point)
    try:
        text = trajectory_csv(b.t, b.q, b.v, b.u, b.forces, b.q_names, b.u_names, b.contact_names)
    except ValueError as e:
        raise ApiError(503, f"the gaits of this cell are stored inconsistently: {e}") from None
    name = "-".join([b.family] + [f"{k}{x:g}" for k, x in b.point.items()] + [f"{b.rate_hz:g}hz"])
    return csv_response(text, name)
