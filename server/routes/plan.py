"""GET /api/plan: a route (legs of steady walking joined by the library's stored transitions) as one
continuous trajectory, with its legs, touchdowns and junctions (``library.route``)."""

from __future__ import annotations

from functools import partial
from typing import Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from gaitlib.library.interpolate import RATE_RANGE
from gaitlib.library.reader import LibraryError
from gaitlib.library.route import SYNTAX, RouteError, RouteNotCertified, RouteNotServed, plan_route
from gaitlib.server import models as M
from gaitlib.server.documents import encode, route_doc
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.holder import LoadedLibrary
from gaitlib.server.state import app_state

router = APIRouter()

PLAN_PARAMS = ("route", "rate_hz", "allow_uncertified")


def _plan_body(params: dict[str, Any], v: LoadedLibrary) -> bytes:
    """The answer of /api/plan (a recipe: module-level, so the checker can replay it on the next version)."""
    try:
        r = plan_route(v.library, params["route"], params["rate_hz"], allow_uncertified=params["allow_uncertified"])
    except RouteNotCertified as e:
        raise ApiError(409, str(e), e.field) from None
    except RouteNotServed as e:
        raise ApiError(409, str(e), "route") from None
    except RouteError as e:
        raise ApiError(422, str(e), e.field) from None
    except LibraryError as e:
        raise ApiError(503, f"the library file is damaged: {e}") from None
    return encode(route_doc(r))


@router.get("/api/plan", response_model=M.PlanOut, responses=ERRORS, tags=["query"])
async def plan(
    request: Request,
    route: str | None = Query(None, description=f"The route: {SYNTAX}, e.g. "
                                                "flat:speed=0.4:strides=2;stairs:rise=0.04,speed=0.4:steps=4"),
    rate_hz: float = Query(100.0, description=f"Output rate, Hz, in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}]",
                           json_schema_extra={"minimum": RATE_RANGE[0], "maximum": RATE_RANGE[1]}),
    allow_uncertified: bool = Query(False, description="Use legs and transitions that did not walk in their "
                                                       "simulation (or whose cell certificate failed) instead of a "
                                                       "409; the answer lists them"),
) -> Response:
    """A route as one trajectory: each leg's steady strides (a grid point's gait, or the blend between
    grid points) and the stored transitions between legs, placed foot on foothold (server/API.md)."""
    only(request, PLAN_PARAMS)
    if route is None or not route.strip():
        raise ApiError(422, f"route is required: {SYNTAX}", "route")
    params = {"route": route, "rate_hz": rate_hz, "allow_uncertified": allow_uncertified}
    st = app_state(request)
    with st.holder.lease() as v:
        body = await st.reads.cached(v, ("plan", route, rate_hz, allow_uncertified), partial(_plan_body, params))
    return Response(body, media_type="application/json")
