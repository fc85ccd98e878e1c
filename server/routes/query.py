"""GET /api/query and /api/query.csv: an interpolated gait at a point of a family's grid."""

from __future__ import annotations

import contextlib
import inspect
from collections.abc import Iterator
from functools import partial
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from gaitlib.generator import families
from gaitlib.library.export import to_csv
from gaitlib.library.interpolate import RATE_RANGE, Blend, CellNotSolved, CornerNotCertified, QueryError, query
from gaitlib.library.reader import LibraryError
from gaitlib.server import models as M
from gaitlib.server.documents import blend_doc, csv_response, encode, json_response
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.exports import FORMAT_DOC, blend_export, check_format
from gaitlib.server.holder import LoadedLibrary
from gaitlib.server.polish import terrain_at
from gaitlib.server.state import app_state

router = APIRouter()

TERRAIN_AXES = families.terrain_axes()  # the query parameters besides speed, from the family registry
QUERY_PARAMS = ("family", families.SPEED.name, *TERRAIN_AXES, "rate_hz", "allow_uncertified")
ANSWER_PARAMS = ("check", "polish", "format")  # /api/query only


def _axis_description(axis: families.Axis) -> str:
    """``Stairs: stairs rise, m (negative: down)``: the family of a terrain axis and its label."""
    fams = [f.name for f in families.FAMILIES.values() if f.axis is not None and f.axis.name == axis.name]
    return f"{', '.join(fams).capitalize()}: {axis.label()}"


def query_point(**point: Any) -> dict[str, Any]:
    """The parameters of an interpolated lookup (shared by /api/query and /api/query.csv); its
    signature, which FastAPI reads, is :func:`_point_parameters`."""
    return point


def _point_parameters() -> list[inspect.Parameter]:
    """family, speed, every family's terrain axis (from the registry), rate_hz, allow_uncertified: the
    query parameters."""
    def param(name: str, annotation: Any, default: Any, description: str, **schema: Any) -> inspect.Parameter:
        return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=annotation,
                                 default=Query(default, description=description, json_schema_extra=schema or None))

    speed = families.SPEED
    return [param("family", str | None, None, "The terrain family (see /api/library)", enum=list(families.FAMILIES)),
            param(speed.name, float | None, None, f"{speed.label().capitalize()}, within the family's speed axis"),
            *(param(a.name, float | None, None, _axis_description(a)) for a in TERRAIN_AXES.values()),
            param("rate_hz", float, 100.0, f"Output rate, Hz, in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}]",
                  minimum=RATE_RANGE[0], maximum=RATE_RANGE[1]),
            param("allow_uncertified", bool, False, "Blend corners that did not walk in their simulation (fell, "
                                                    "or not simulated) instead of a 409; the answer lists them")]


query_point.__signature__ = inspect.Signature(_point_parameters(), return_annotation=dict[str, Any])


def _blend(v: LoadedLibrary, point: dict[str, Any]) -> Blend:
    """The blend at ``point`` (:func:`query_point`'s dict); ApiError naming the field otherwise."""
    _required(v, point)
    params = {k: point[k] for k in TERRAIN_AXES if point[k] is not None}
    with _named_errors():
        return query(v.library, point["family"], params, point[families.SPEED.name], point["rate_hz"],
                     allow_uncertified=point["allow_uncertified"])


def _required(v: LoadedLibrary, point: dict[str, Any]) -> None:
    """422 naming ``family`` or ``speed`` when it is missing (with the valid values)."""
    fams = v.library.families()
    family, speed = point["family"], point[families.SPEED.name]
    if family is None:
        raise ApiError(422, f"family is required; valid: {fams}", "family")
    if speed is None:
        name, unit = families.SPEED.name, families.SPEED.unit
        axes = {a.name: a for a in v.library.axes(family)} if family in fams else {}
        rng = f" (valid range [{axes[name].range[0]:g}, {axes[name].range[1]:g}] {unit})" if name in axes else ""
        raise ApiError(422, f"{name} is required{rng}", name)


@contextlib.contextmanager
def _named_errors() -> Iterator[None]:
    """A lookup's errors as the API answers them (409 not certified or not solved, 422 bad point,
    503 damaged file)."""
    try:
        yield
    except CornerNotCertified as e:
        raise ApiError(409, str(e), e.field) from None
    except CellNotSolved as e:
        raise ApiError(409, str(e)) from None
    except QueryError as e:
        raise ApiError(422, str(e), e.field) from None
    except LibraryError as e:
        raise ApiError(503, f"the library file is damaged: {e}") from None


def _blend_body(point: dict[str, Any], v: LoadedLibrary) -> bytes:
    """The answer of /api/query at ``point`` (a recipe: module-level, so the checker can replay it on
    the next version)."""
    return encode(blend_doc(_blend(v, point)))


@router.get("/api/query", response_model=M.QueryOut, responses=ERRORS, tags=["query"])
async def query_gait(
    request: Request,
    point: Annotated[dict, Depends(query_point)],
    check: bool = Query(False, description="Also run the independent dense check (Drake's plant, every sample: "
                                           "residual, stance drift and speed, swing-foot force, penetration, "
                                           "friction, limits) on the answer at its exact point; slower"),
    polish: bool = Query(False, description="Solve DIRCON at the exact point, warm-started from the blend, and "
                                            "answer with that gait once its independent check passed (seconds; "
                                            "method 'polished'); a 409 says why when it cannot"),
    fmt: str | None = Query(None, alias="format", description=FORMAT_DOC),
) -> Response:
    """An interpolated gait: the solved gaits at the corners of the grid cell, blended in phase
    (with ``format``: in that controller format, a grid point as its gait's exact trajectory;
    with ``polish``: a gait solved at the point itself)."""
    only(request, (*QUERY_PARAMS, *ANSWER_PARAMS))
    st = app_state(request)
    if polish:
        return await _polished(st, point, check, fmt)
    with st.holder.lease() as v:
        if check_format(fmt) is not None:
            return await st.reads.run(v, lambda: blend_export(v.library, _blend(v, point), fmt))
        key = ("query", *point.values())
        if not check:
            return Response(await st.reads.cached(v, key, partial(_blend_body, point)),
                            media_type="application/json")
        await st.solvers.ensure("check")
        b, terrain = await st.reads.run(v, lambda: _with_terrain(v, _blend(v, point)))
    doc = blend_doc(b)
    doc["check"] = await st.solvers.check(b, terrain)
    return json_response(doc)


def _with_terrain(v: LoadedLibrary, b: Blend) -> tuple[Blend, Any]:
    return b, terrain_at(v.library, b)


async def _polished(st: Any, point: dict[str, Any], check: bool, fmt: str | None) -> Response:
    """The polished answer (``server/polish.py``): cached per library version, never a 500."""
    from_cache = fmt is None and not check
    key = ("polish", *point.values())
    await st.solvers.ensure("polish")
    with st.holder.lease() as v:
        hit = v.cache.get(key) if from_cache else None
        if hit is not None:
            return Response(hit, media_type="application/json")
        job = await st.reads.run(v, lambda: _prepare(v, point))
        terrain = await st.reads.run(v, lambda: terrain_at(v.library, job.blend)) if check else None
        polished = await st.solvers.polish(lambda: _run_polish(job))
        if check_format(fmt) is not None:
            return await st.reads.run(v, lambda: blend_export(v.library, polished.answer, fmt))
        doc = blend_doc(polished.answer)
        doc["polish"] = polished.report
        if check:
            doc["check"] = await st.solvers.check(polished.answer, terrain)
        body = encode(doc)
        if from_cache:
            v.cache.put(key, body)
    return Response(body, media_type="application/json")


def _prepare(v: LoadedLibrary, point: dict[str, Any]) -> Any:
    from gaitlib.generator.polish import PolishError, prepare

    _required(v, point)
    params = {k: point[k] for k in TERRAIN_AXES if point[k] is not None}
    try:
        with _named_errors():
            return prepare(v.library, point["family"], params, point[families.SPEED.name], point["rate_hz"])
    except PolishError as e:
        raise ApiError(409, str(e), "polish") from None


def _run_polish(job: Any) -> Any:
    from gaitlib.generator.polish import PolishError, run

    try:
        return run(job)
    except PolishError as e:
        raise ApiError(409, str(e), "polish") from None


@router.get("/api/query.csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
            response_class=Response, tags=["query"])
async def query_csv(request: Request, point: Annotated[dict, Depends(query_point)]) -> Response:
    """The interpolated gait as CSV for controllers (columns in server/API.md)."""
    only(request, QUERY_PARAMS)
    st = app_state(request)

    def make() -> tuple[Blend, str]:
        b = _blend(v, point)
        try:
            return b, to_csv(b)
        except ValueError as e:
            raise ApiError(503, f"the gaits of this cell are stored inconsistently: {e}") from None

    with st.holder.lease() as v:
        b, text = await st.reads.run(v, make)
    name = "-".join([b.family] + [f"{k}{x:g}" for k, x in b.point.items()] + [f"{b.rate_hz:g}hz"])
    return csv_response(text, name)
