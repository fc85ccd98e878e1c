"""The FastAPI app: REST lookups of one gait library, the browser page, the viser viewer.

``create_app(path, viewer_port=8080)`` builds the app for the library file at ``path``
(``LibraryError`` at once if it is not a valid library).  The routes are documented in
``server/API.md`` and at ``/docs``.  Design points:

* Hot reload: every request leases the current version from ``LibraryHolder``, which
  re-opens the file when it was replaced on disk (see ``server/holder.py``).
* Speed: the hot endpoints are ``async`` (no thread hop) and encode with orjson
  straight from numpy; encoded answers are cached per library version, so a repeated
  lookup costs a dict hit.  The pydantic models in ``server/models.py`` document the
  shapes.  The optional feasibility figure (Drake's plant, tens of ms) runs in the
  thread pool.
* Errors: every 4xx is ``{"detail", "field"}`` and names the parameter and what is
  valid; unknown parameters are refused rather than ignored.  A corrupt gait in the
  file is a 503 naming it, never a 500.
* The viewer (``server/viewer.py``) runs in the lifespan, on its own port, reading the
  same holder; ``viewer_port=None`` leaves it out.
"""

from __future__ import annotations

import asyncio
import math
import os
from collections.abc import Iterable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

import gaitlib.web
import numpy as np
import orjson
from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from gaitlib.library.export import trajectory_csv
from gaitlib.library.interpolate import RATE_RANGE, CellNotSolved, QueryError, query
from gaitlib.library.reader import Gait, GaitNotFound, LibraryError
from gaitlib.library.schema import STATUSES
from gaitlib.server import models as M
from gaitlib.server.holder import LibraryHolder, LoadedLibrary
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

__all__ = ["ApiError", "create_app"]

WEB_DIR = Path(gaitlib.web.__file__).resolve().parent
ROW_FIELDS = tuple(M.GaitRow.model_fields)
MAX_LIMIT = 10000
ERRORS = {s: {"model": M.ErrorOut} for s in (404, 409, 422, 503)}


class ApiError(Exception):
    """A request that cannot be answered: HTTP ``status``, a message and the field to blame."""

    def __init__(self, status: int, detail: str, field: str | None = None) -> None:
        super().__init__(detail)
        self.status, self.detail, self.field = status, detail, field


def _encode(obj: Any) -> bytes:
    """JSON bytes, numpy arrays included (non-finite numbers become null)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def _json(obj: Any, status: int = 200) -> Response:
    return Response(_encode(obj), status_code=status, media_type="application/json")


def _error(status: int, detail: str, field: str | None = None) -> Response:
    return _json({"detail": detail, "field": field}, status)


def _finite_or_none(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if math.isfinite(x) else None


# ---------------------------------------------------------------------- rows and documents
def gait_row(g: Gait) -> dict[str, Any]:
    """The table row of a gait (``M.GaitRow``): its identity and headline figures."""
    solver, check, sim = g.solver or {}, g.check or {}, g.simulation
    it = solver.get("iterations")
    return {
        "gait_id": g.gait_id, "family": g.family, "grid": g.grid, "status": g.status, "reason": g.reason,
        "warm_start": g.warm_start, "solve_time_s": _finite_or_none(solver.get("time_s")),
        "iterations": int(it) if isinstance(it, (int, float)) and math.isfinite(it) else None,
        "cost": _finite_or_none(solver.get("cost")),
        "peak_torque_nm": _finite_or_none(check.get("peak_torque_nm")),
        "max_dynamics_residual": _finite_or_none(check.get("max_dynamics_residual")),
        "duration_s": g.duration, "speed_mps": g.speed,
        "sim_success": bool(sim["success"]) if sim and "success" in sim else None,
        "sim_reason": str(sim.get("failure_reason", "")) if sim else None,
    }


def _rows(v: LoadedLibrary) -> list[dict[str, Any]]:
    rows = v.memo.get("rows")
    if rows is None:
        lib = v.library
        rows = []
        for info in lib.list():
            try:
                rows.append(gait_row(lib.get(info.gait_id, arrays=False)))
            except LibraryError as e:  # listed with why, rather than failing the whole table
                rows.append({**{k: None for k in ROW_FIELDS}, **info.to_dict(), "warm_start": "",
                             "status": info.status, "reason": f"unreadable: {e}"})
        v.memo["rows"] = rows
    return rows


def _library_doc(v: LoadedLibrary) -> dict[str, Any]:
    doc = v.memo.get("library")
    if doc is None:
        lib = v.library
        s = lib.summary()
        reasons = {i.gait_id: i.reason for i in lib.list()}
        fams = {}
        for fam, entry in s["families"].items():
            cells = []
            cov = entry.get("coverage")
            axes = entry.get("axes", [])
            if cov is not None:
                status, ids = np.array(cov["status"], dtype=object), np.array(cov["gait_id"], dtype=object)
                for idx in np.ndindex(*cov["shape"]):
                    gid = ids[idx]
                    cells.append({"index": list(idx), "grid": {a["name"]: a["values"][i] for a, i in zip(axes, idx)},
                                  "status": status[idx], "gait_id": gid,
                                  "reason": reasons.get(gid, "") if gid else "not built"})
            fams[fam] = {"axes": axes, "counts": entry["counts"], "total": entry["total"], "cells": cells,
                         "off_grid": entry["off_grid"]}
        doc = {"library": lib.path.name, **{k: s[k] for k in ("created", "generator_version", "git_commit",
                                                               "git_dirty", "robot_urdf_sha256")},
               "n_gaits": s["n_gaits"], "counts": s["counts"], "families": fams}
        v.memo["library"] = doc
    return doc


def _arrays(obj: Any, names: Iterable[str]) -> dict[str, Any]:
    return {n: getattr(obj, n) for n in names}


def gait_doc(g: Gait) -> dict[str, Any]:
    """One gait in full (``M.GaitOut``)."""
    doc = {**gait_row(g), "spec": g.spec, "solver": g.solver, "check": g.check, "simulation": g.simulation,
           "slacks": g.slacks, "q_names": g.q_names, "u_names": g.u_names, "contact_names": g.contact_names,
           "force_components": g.force_components, "stance": g.stance,
           "stride": g.stride, "footholds": g.footholds, "knots": None, "samples": None}
    if g.has_arrays:
        doc["knots"] = _arrays(g, ("t", "mode", "virtual", "q", "v", "vdot", "u", "forces"))
    if g.samples is not None:
        doc["samples"] = {"rate_hz": g.samples.rate_hz, **_arrays(g.samples, ("t", "q", "v", "vdot", "u", "forces"))}
    return doc


def query_point(
    family: str | None = Query(None, description="The terrain family (see /api/library)"),
    speed: float | None = Query(None, description="Forward speed, m/s, within the family's speed axis"),
    rise: float | None = Query(None, description="Stairs: rise per step, m (negative: down)"),
    gap: float | None = Query(None, description="Piles: gap between piles, m"),
    rate_hz: float = Query(100.0, description=f"Output rate, Hz, in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}]"),
) -> dict[str, Any]:
    """The parameters of an interpolated lookup (shared by /api/query and /api/query.csv)."""
    return {"family": family, "speed": speed, "rise": rise, "gap": gap, "rate_hz": rate_hz}


# ---------------------------------------------------------------------- the app
def create_app(path: str | os.PathLike, viewer_port: int | None = 8080, host: str = "127.0.0.1",
               web_dir: str | os.PathLike = WEB_DIR) -> FastAPI:
    """The app serving the library at ``path`` (see the module docstring)."""
    holder = LibraryHolder(path, on_load=lambda v: (_rows(v), _library_doc(v)))
    state: dict[str, Any] = {"viewer": None}
    checker_slots = asyncio.Semaphore(2)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if viewer_port is not None:
            from gaitlib.server.viewer import Viewer

            viewer = Viewer(holder.current, host=host, port=viewer_port)
            viewer.start()
            state["viewer"] = viewer
        try:
            yield
        finally:
            if state["viewer"] is not None:
                state["viewer"].stop()
                state["viewer"] = None
            holder.close()

    app = FastAPI(
        title="gaitlib", version="0.1.0", lifespan=lifespan,
        description="Gait library lookups: coverage, gaits with their figures, interpolated gaits and CSV "
                    "trajectories for controllers. Errors are `{detail, field}` with a 4xx status.",
    )
    app.state.holder = holder
    app.state.viewer = state

    # ------------------------------------------------------------------ errors
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> Response:
        return _error(exc.status, exc.detail, exc.field)

    @app.exception_handler(LibraryError)
    async def _damaged(request: Request, exc: LibraryError) -> Response:
        return _error(503, f"the library file is damaged: {exc}")

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        errs = exc.errors()
        e = errs[0] if errs else {}
        loc = [str(x) for x in e.get("loc", ()) if x not in ("query", "path", "body")]
        field = ".".join(loc) or None
        got = e.get("input")
        msg = f"{field}: {e.get('msg', 'invalid value')}" + (f" (got {got!r})" if got is not None else "")
        return _error(422, msg, field)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 404:
            detail = f"no such path {request.url.path!r}; the API is listed at /docs"
        return _error(exc.status_code, detail)

    def _only(request: Request, allowed: tuple[str, ...]) -> None:
        extra = sorted(set(request.query_params) - set(allowed))
        if extra:
            raise ApiError(422, f"unknown parameter(s) {extra}; valid: {list(allowed)}", extra[0])

    def _viewer_url(request: Request) -> str | None:
        viewer = state["viewer"]
        if viewer is None:
            return None
        host_name = request.url.hostname or host
        if ":" in host_name:  # an IPv6 address goes in brackets
            host_name = f"[{host_name}]"
        return f"http://{host_name}:{viewer.port}/"

    # ------------------------------------------------------------------ routes
    @app.get("/api/health", response_model=M.HealthOut, responses=ERRORS, tags=["library"])
    async def health(request: Request) -> Response:
        """Liveness and which version of the library file is served."""
        _only(request, ())
        with holder.lease() as v:
            p = v.library.provenance
            return _json({"status": "ok", "library": v.library.path.name, "n_gaits": len(v.library),
                          "generation": v.generation, "loaded_at": v.loaded_at, "created": p["created"],
                          "reload_error": holder.reload_error, "viewer_url": _viewer_url(request)})

    @app.get("/api/library", response_model=M.LibraryOut, responses=ERRORS, tags=["library"])
    async def library_summary(request: Request) -> Response:
        """Provenance, counts per status and the coverage of every family's grid (with failure reasons)."""
        _only(request, ())
        with holder.lease() as v:
            return _json(_library_doc(v))

    @app.get("/api/gaits", response_model=M.GaitListOut, responses=ERRORS, tags=["gaits"])
    async def list_gaits(
        request: Request,
        family: str | None = Query(None, description="Only this family"),
        status: str | None = Query(None, description=f"Only this status: one of {list(STATUSES)}"),
        sort: str = Query("gait_id", description=f"Sort by this row field: one of {list(ROW_FIELDS)}"),
        order: str = Query("asc", description="asc or desc"),
        limit: int = Query(1000, ge=1, le=MAX_LIMIT),
        offset: int = Query(0, ge=0),
    ) -> Response:
        """Gaits with their figures (solve time, peak torque, residual, simulation result)."""
        _only(request, ("family", "status", "sort", "order", "limit", "offset"))
        with holder.lease() as v:
            fams = v.library.families()
            if family is not None and family not in fams:
                raise ApiError(422, f"family {family!r} is unknown; valid: {fams}", "family")
            if status is not None and status not in STATUSES:
                raise ApiError(422, f"status {status!r} is unknown; valid: {list(STATUSES)}", "status")
            if sort not in ROW_FIELDS or sort == "grid":
                valid = [f for f in ROW_FIELDS if f != "grid"]
                raise ApiError(422, f"sort {sort!r} is not a sortable field; valid: {valid}", "sort")
            if order not in ("asc", "desc"):
                raise ApiError(422, f"order {order!r} must be 'asc' or 'desc'", "order")
            rows = [r for r in _rows(v) if (family is None or r["family"] == family)
                    and (status is None or r["status"] == status)]
            present = [r for r in rows if r[sort] is not None]
            absent = [r for r in rows if r[sort] is None]  # nulls last in both orders
            present.sort(key=lambda r: (r[sort], r["gait_id"]), reverse=order == "desc")
            rows = present + absent
            return _json({"total": len(rows), "gaits": rows[offset:offset + limit]})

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

    @app.get("/api/gaits/{gait_id}", response_model=M.GaitOut, responses=ERRORS, tags=["gaits"])
    async def get_gait(request: Request, gait_id: str) -> Response:
        """One gait in full: spec, figures, knots and the uniformly sampled trajectory."""
        _only(request, ())
        with holder.lease() as v:
            def make() -> bytes:
                return _encode(gait_doc(_gait(v, gait_id)))

            body = v.cache.get_or_make(("gait", gait_id), make)
            return Response(body, media_type="application/json")

    @app.get("/api/gaits/{gait_id}/csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
             response_class=Response, tags=["gaits"])
    async def get_gait_csv(request: Request, gait_id: str) -> Response:
        """The stored samples of a gait as CSV (columns in server/API.md)."""
        _only(request, ())
        with holder.lease() as v:
            g = _gait(v, gait_id)
            if g.samples is None:
                raise ApiError(409, f"gait {gait_id!r} is {g.status} and has no samples stored"
                               + (f": {g.reason}" if g.reason else ""), "gait_id")
            s = g.samples
            try:
                text = trajectory_csv(s.t, s.q, s.v, s.u, s.forces, g.q_names, g.u_names, g.contact_names)
            except ValueError as e:
                raise ApiError(503, f"gait {gait_id!r} is stored inconsistently: {e}", "gait_id") from None
            return _csv(text, gait_id)

    QUERY_PARAMS = ("family", "speed", "rise", "gap", "rate_hz", "feasibility")

    def _blend(v: LoadedLibrary, family: str | None, speed: float | None, rise: float | None,
               gap: float | None, rate_hz: float):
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

    def _blend_doc(b) -> dict[str, Any]:
        return {"family": b.family, "point": b.point, "rate_hz": b.rate_hz, "duration_s": b.duration,
                "speed_mps": b.speed, "stride": b.stride, "exact": b.exact,
                "sources": [{"gait_id": g, "weight": w} for g, w in b.sources],
                "q_names": b.q_names, "u_names": b.u_names, "contact_names": b.contact_names,
                "t": b.t, "q": b.q, "v": b.v, "vdot": b.vdot, "u": b.u, "forces": b.forces, "feasibility": None}

    @app.get("/api/query", response_model=M.QueryOut, responses=ERRORS, tags=["query"])
    async def query_gait(
        request: Request,
        point: Annotated[dict, Depends(query_point)],
        feasibility: bool = Query(False, description="Also compute the blend's dynamics residual (slower)"),
    ) -> Response:
        """An interpolated gait: the solved gaits at the corners of the grid cell, blended in phase."""
        _only(request, QUERY_PARAMS)
        with holder.lease() as v:
            key = ("query", *point.values())
            if not feasibility:
                return Response(v.cache.get_or_make(
                    key, lambda: _encode(_blend_doc(_blend(v, **point)))),
                    media_type="application/json")
            b = _blend(v, **point)
        doc = _blend_doc(b)
        async with checker_slots:  # the checker is CPU-bound: at most two at a time
            try:
                doc["feasibility"] = await run_in_threadpool(_feasibility, b)
            except Exception as e:  # e.g. the solver stack is not installed, or names Drake does not know
                raise ApiError(503, f"the feasibility check is unavailable: {type(e).__name__}: {e}",
                               "feasibility") from None
        return _json(doc)

    @app.get("/api/query.csv", responses={200: {"content": {"text/csv": {}}}, **ERRORS},
             response_class=Response, tags=["query"])
    async def query_csv(request: Request, point: Annotated[dict, Depends(query_point)]) -> Response:
        """The interpolated gait as CSV for controllers (columns in server/API.md)."""
        _only(request, QUERY_PARAMS[:-1])
        with holder.lease() as v:
            b = _blend(v, **point)
        try:
            text = trajectory_csv(b.t, b.q, b.v, b.u, b.forces, b.q_names, b.u_names, b.contact_names)
        except ValueError as e:
            raise ApiError(503, f"the gaits of this cell are stored inconsistently: {e}") from None
        name = "-".join([b.family] + [f"{k}{x:g}" for k, x in b.point.items()] + [f"{b.rate_hz:g}hz"])
        return _csv(text, name)

    @app.get("/api/viewer", response_model=M.ViewerOut, tags=["viewer"])
    async def viewer_info(request: Request) -> Response:
        """Where the viser 3D viewer listens (null when the server runs without it)."""
        _only(request, ())
        return _json({"url": _viewer_url(request)})

    # ------------------------------------------------------------------ the page
    web = Path(web_dir)

    @app.get("/", include_in_schema=False)
    async def index() -> Response:
        page = web / "index.html"
        if not page.is_file():
            raise ApiError(404, f"the page is not installed ({page} is missing)")
        return FileResponse(page, media_type="text/html")

    if web.is_dir():
        app.mount("/static", StaticFiles(directory=web), name="static")
    return app


def _csv(text: str, name: str) -> Response:
    return Response(text, media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{name}.csv"'})


def _feasibility(b) -> dict[str, Any]:
    from gaitlib.generator.check import trajectory_residual

    return trajectory_residual(b.q_names, b.u_names, b.q, b.v, b.vdot, b.u, b.forces)
