"""The JSON and CSV bodies of the API, built from the library (no routing here).

Encoded with orjson straight from numpy (non-finite numbers become null).  The table
rows and the library summary are made once per library version (``LoadedLibrary.memo``),
the pydantic models in ``server/models.py`` document every shape.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response
from gaitlib.generator import families
from gaitlib.library.gait import Gait, GaitInfo
from gaitlib.library.interpolate import Blend
from gaitlib.library.reader import LibraryError
from gaitlib.library.route import Route
from gaitlib.server import models as M
from gaitlib.server.holder import LoadedLibrary, public_text

__all__ = ["ROW_FIELDS", "axis_unit", "blend_doc", "route_doc", "csv_response", "encode", "gait_doc", "gait_row", "json_response",
           "library_doc", "preload", "rows"]

ROW_FIELDS = tuple(M.GaitRow.model_fields)


def encode(obj: Any) -> bytes:
    """JSON bytes, numpy arrays included (non-finite numbers become null; an array that is a
    strided view, e.g. one column block of a trajectory's evaluation, is copied first)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY, default=_contiguous)


def _contiguous(obj: Any) -> Any:
    if isinstance(obj, np.ndarray) and not obj.flags.c_contiguous:
        return np.ascontiguousarray(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def json_response(obj: Any, status: int = 200) -> Response:
    return Response(encode(obj), status_code=status, media_type="application/json")


def csv_response(text: str, name: str) -> Response:
    """A CSV download named ``name.csv``."""
    return Response(text, media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{name}.csv"'})


def _finite_or_none(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if math.isfinite(x) else None


def gait_row(g: Gait) -> dict[str, Any]:
    """The table row of a gait (``M.GaitRow``): its identity and headline figures."""
    solver, check, sim = g.solver or {}, g.check or {}, g.simulation
    it, info = solver.get("iterations"), g.info()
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
        "walked": info.walked, "usable": info.usable,
    }


def rows(v: LoadedLibrary) -> list[dict[str, Any]]:
    """Every gait's table row (an unreadable gait is listed with why), once per library version."""
    out = v.memo.get("rows")
    if out is None:
        lib = v.library
        out = []
        for info in lib.list():
            try:
                out.append(gait_row(lib.get(info.gait_id, arrays=False)))
            except LibraryError as e:  # listed with why, rather than failing the whole table
                out.append({**{k: None for k in ROW_FIELDS}, **info.to_dict(), "warm_start": "",
                            "status": info.status, "reason": f"unreadable: {public_text(str(e), lib.path)}"})
        v.memo["rows"] = out
    return out


def _cells(cov: dict[str, Any] | None, axes: list[dict[str, Any]], index: dict[str, GaitInfo]) -> list[dict[str, Any]]:
    """The coverage cells of one family's grid, with the reason of each gait (or "not built") and
    whether it walked."""
    if cov is None:
        return []
    status, ids = np.array(cov["status"], dtype=object), np.array(cov["gait_id"], dtype=object)
    cells = []
    for idx in np.ndindex(*cov["shape"]):
        gid = ids[idx]
        info = index.get(gid) if gid else None
        cells.append({"index": list(idx), "grid": {a["name"]: a["values"][i] for a, i in zip(axes, idx)},
                      "status": status[idx], "gait_id": gid, "reason": info.reason if info else "not built",
                      "walked": info.walked if info else None, "usable": bool(info and info.usable),
                      "sim_reason": info.sim_reason if info else ""})
    return cells


def axis_unit(family: str, axis: str) -> str | None:
    """The unit of a family's grid axis, from the family registry (None if it does not know them)."""
    try:
        return families.family(family).axis_named(axis).unit
    except families.FamilyError:
        return None


def library_doc(v: LoadedLibrary) -> dict[str, Any]:
    """The library summary (``M.LibraryOut``): provenance, counts and coverage (each axis with its
    unit), once per version."""
    doc = v.memo.get("library")
    if doc is None:
        lib = v.library
        s = lib.summary()
        index = {i.gait_id: i for i in lib.list()}
        fams = {}
        for fam, entry in s["families"].items():
            axes = [{**a, "unit": axis_unit(fam, a["name"])} for a in entry.get("axes", [])]
            certs = lib.certificates(fam)  # None: the library is not certified
            fams[fam] = {"axes": axes, "counts": entry["counts"], "walks": entry["walks"], "total": entry["total"],
                         "cells": _cells(entry.get("coverage"), axes, index), "off_grid": entry["off_grid"],
                         "certificates": None if certs is None else [c.to_dict() for _, c in sorted(certs.items())]}
        doc = {"library": lib.path.name, **{k: s[k] for k in ("created", "generator_version", "git_commit",
                                                               "git_dirty", "robot_urdf_sha256")},
               "n_gaits": s["n_gaits"], "counts": s["counts"], "walks": s["walks"], "families": fams}
        v.memo["library"] = doc
    return doc


def preload(v: LoadedLibrary) -> None:
    """Build the table rows and the summary of a freshly loaded version (the holder's ``on_load``)."""
    rows(v)
    library_doc(v)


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


def blend_doc(b: Blend) -> dict[str, Any]:
    """An interpolated gait (``M.QueryOut``), its check and polish report not yet filled in."""
    return {"family": b.family, "point": b.point, "rate_hz": b.rate_hz, "duration_s": b.duration,
            "speed_mps": b.speed, "stride": b.stride, "exact": b.exact,
            "sources": [{"gait_id": g, "weight": w} for g, w in b.sources],
            "uncertified": [{"gait_id": g, "reason": why} for g, why in b.uncertified],
            "q_names": b.q_names, "u_names": b.u_names, "contact_names": b.contact_names,
            "method": b.method, "stance": b.stance, "touchdowns": b.touchdowns, "mode": b.mode,
            "footholds": b.footholds,
            "certificate": None if b.certificate is None else b.certificate.to_dict(),
            "t": b.t, "q": b.q, "v": b.v, "vdot": b.vdot, "u": b.u, "forces": b.forces, "check": None, "polish": None}


def route_doc(r: Route) -> dict[str, Any]:
    """A route's answer (``M.PlanOut``): its summary and the sample arrays with their names."""
    return {**r.summary(), "q_names": r.q_names, "u_names": r.u_names, "contact_names": r.contact_names,
            "stance": r.stance, "touchdowns": r.touchdowns, "mode": r.mode, "footholds": r.footholds,
            "t": r.t, "q": r.q, "v": r.v, "vdot": r.vdot, "u": r.u, "forces": r.forces}
