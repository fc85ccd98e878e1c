"""Certify a library's cells (issue 16 item 3): the blends between grid points checked before they are served.

For every cell of every family (``library.certificates.cells``) the blend is checked at its centre
and at the middles of its edges (``check_points``) by the independent dense check
(``generator.blend_check``), and the centre's blend walks ``strides`` strides in the Drake
simulation under the default controller, as the grid gaits do.  A cell passes when every corner
is usable (solved and walked), every check point passes and the centre walks.  The certificates
go into the library (``library.writer.rewrite_with_certificates``: one atomic replace; a kill
leaves the library as it was, without certificates).

    gaitlib certify LIB.h5 [--workers N] [--strides N] [--json]

``certify_library`` is what the build runs after assembling a library and what the command runs.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np
from gaitlib.library.certificates import Certificate, cell_corners, cells, check_points, to_json

__all__ = ["CertifyReport", "Thresholds", "certify_cell", "certify_library"]


@dataclass(frozen=True)
class Thresholds:
    """What an answer between grid points must meet (issue 16; the dense check's normalization)."""

    stance_drift_m: float = 1e-3  # the stance foot's drift from where it touched down
    stance_speed_mps: float = 1e-2  # the stance foot's speed
    swing_force_n: float = 1.0  # force on a foot that is not in stance
    penetration_m: float = -1e-3  # lowest foot point against the treads and riser corners
    residual: float = 5e-3  # dense dynamics residual, normalized by m g


@dataclass
class CertifyReport:
    path: str
    cells: int
    passed: int
    wall_s: float
    families: dict[str, dict[str, Any]] = field(default_factory=dict)

    def table(self) -> str:
        rows = [f"{'family':<8} {'cells':>5} {'passed':>6} {'failed':>6}", "-" * 28]
        for fam, r in self.families.items():
            rows.append(f"{fam:<8} {r['cells']:>5} {r['passed']:>6} {r['cells'] - r['passed']:>6}")
        rows.append(f"{self.passed}/{self.cells} cells certified in {self.wall_s:.1f} s")
        return "\n".join(rows)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _terrain(lib, family_name: str, corner_gait, point: dict[str, float]):
    """The terrain at ``point``: the family's terrain with the corner's fixed parameter."""
    from gaitlib.generator.families import family
    from gaitlib.generator.terrain import terrain_from_dict

    fam = family(family_name)
    corner = terrain_from_dict(corner_gait.spec["terrain"])
    if fam.axis is None:
        return corner
    return fam.terrain_at(point, getattr(corner, fam.fixed.name))


def _footholds(lib, sources: list[tuple[str, float]]) -> np.ndarray | None:
    """The blend's footholds: the corners' weighted (the blend puts its stance feet there)."""
    fh = [(lib.get_shared(gid).footholds, w) for gid, w in sources]
    if any(f is None for f, _ in fh):
        return None
    return sum(w * np.asarray(f, float) for f, w in fh)


def certify_cell(path: str, family_name: str, cell: tuple[int, ...], strides: int,
                 thresholds: Thresholds = Thresholds(), judge: Callable | None = None,
                 walk: Callable | None = None) -> Certificate:
    """The certificate of one cell of ``family_name`` in the library at ``path`` (runs in a worker)."""
    from gaitlib.library.interpolate import QueryError, query
    from gaitlib.library.reader import Library

    judge = judge or _default_judge
    walk = walk or _default_walk
    with Library(path) as lib:
        axes = lib.axes(family_name)
        sizes = [len(a.values) for a in axes]
        failures: list[str] = []
        for idx in cell_corners(cell, sizes):
            info = lib.at(family_name, idx)
            if info is None:
                failures.append(f"corner {list(idx)} holds no gait")
            elif not info.usable:
                failures.append(f"corner {info.gait_id} is not usable: {info.why_unusable}")
        if failures:  # a blend of an unusable corner certifies nothing
            return Certificate(kind="cell", passed=False, cell=tuple(cell), failures=tuple(failures))
        checks, centre = [], None
        for label, values in check_points(cell, [a.values for a in axes]):
            point = {a.name: float(v) for a, v in zip(axes, values)}
            try:
                blend = query(lib, family_name, point, allow_uncertified=True)
            except QueryError as e:
                failures.append(f"{label} {point}: cannot blend: {e}")
                continue
            terrain = _terrain(lib, family_name, lib.get_shared(blend.sources[0][0]), point)
            ok, why, worst = judge(blend, terrain, thresholds)
            checks.append({"label": label, "point": point, "passed": bool(ok), "worst": worst})
            failures += [f"{label} {point}: {w}" for w in why]
            if label == "centre":
                centre = (blend, terrain, point)
        walked, walk_reason = None, ""
        if centre is not None:
            blend, terrain, point = centre
            walked, walk_reason = walk(blend, terrain, _footholds(lib, blend.sources), strides)
            if not walked:
                failures.append(f"centre {point}: fell in the simulation ({strides} strides): {walk_reason}")
    return Certificate(kind="cell", passed=not failures, cell=tuple(cell), failures=tuple(failures),
                       checks=tuple(checks), walked=walked, walk_reason=walk_reason)


def _default_judge(blend, terrain, thresholds: Thresholds) -> tuple[bool, list[str], dict]:
    from gaitlib.generator.blend_check import judge

    return judge(blend, terrain, thresholds)


def _default_walk(blend, terrain, footholds, strides: int) -> tuple[bool, str]:
    from gaitlib.generator.simulate import simulate

    try:
        rep = simulate(blend, terrain, tuple(blend.stride), strides=strides, footholds=footholds, stance=blend.stance)
    except Exception as e:  # a blend the simulation refuses does not walk
        return False, f"simulation error: {type(e).__name__}: {e}"
    return bool(rep.success), rep.failure_reason or ""


def _cell_job(path: str, family_name: str, cell: tuple[int, ...], strides: int) -> dict:
    return certify_cell(path, family_name, cell, strides).to_dict()


def certify_library(path: str, *, strides: int = 10, workers: int = 1, progress: bool = False,
                    thresholds: Thresholds = Thresholds()) -> CertifyReport:
    """Certify every cell of the library at ``path`` and store the certificates in it (atomically)."""
    from gaitlib.generator.control import DEFAULT_CONTROLLER
    from gaitlib.library.reader import Library
    from gaitlib.library.writer import rewrite_with_certificates

    t0 = time.perf_counter()
    with Library(path) as lib:
        jobs = [(fam, c) for fam in lib.families() for c in cells([len(a.values) for a in lib.axes(fam)])]
    results: dict[str, list[Certificate]] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="cell", desc="certify")
    if workers <= 1:
        outs = (_cell_job(path, f, c, strides) for f, c in jobs)
    else:
        ex = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
        outs = ex.map(_cell_job, *zip(*[(path, f, c, strides) for f, c in jobs]))
    for (fam, _), d in zip(jobs, outs):
        results.setdefault(fam, []).append(Certificate.from_dict(d))
        if bar is not None:
            bar.update()
    if workers > 1:
        ex.shutdown()
    if bar is not None:
        bar.close()
    meta = json.dumps({"thresholds": asdict(thresholds), "strides": strides, "controller": DEFAULT_CONTROLLER,
                       "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, sort_keys=True)
    rewrite_with_certificates(path, {fam: (to_json(cs), meta) for fam, cs in results.items()})
    report = CertifyReport(path=str(path), cells=len(jobs), passed=sum(c.passed for cs in results.values() for c in cs),
                           wall_s=time.perf_counter() - t0)
    for fam, cs in results.items():
        report.families[fam] = {"cells": len(cs), "passed": sum(c.passed for c in cs),
                                "failed": [{"cell": list(c.cell), "failures": list(c.failures)} for c in cs
                                           if not c.passed]}
    return report
