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
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from typing import Any

from gaitlib.library.certificates import CellKey, Certificate, cell_corners, cell_key, cells, check_points, to_json

__all__ = ["CertifyReport", "certify_cell", "certify_library"]


@dataclass
class CertifyReport:
    path: str
    cells: int
    passed: int
    wall_s: float
    families: dict[str, dict[str, Any]] = field(default_factory=dict)
    reused: int = 0  # cells whose certificate was known (``known``): not checked again
    # every cell's certificate by family and cell (not in ``to_dict``: the failed ones are in ``families``)
    certs: dict[str, dict[tuple[int, ...], Certificate]] = field(default_factory=dict, repr=False)

    def table(self) -> str:
        rows = [f"{'family':<8} {'cells':>5} {'passed':>6} {'failed':>6}", "-" * 28]
        for fam, r in self.families.items():
            rows.append(f"{fam:<8} {r['cells']:>5} {r['passed']:>6} {r['cells'] - r['passed']:>6}")
        rows.append(f"{self.passed}/{self.cells} cells certified in {self.wall_s:.1f} s")
        return "\n".join(rows)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("certs")
        return d


def certify_cell(path: str, family_name: str, cell: tuple[int, ...], strides: int,
                 walk: Callable | None = None) -> Certificate:
    """The certificate of one cell of ``family_name`` in the library at ``path`` (runs in a worker;
    ``walk(blend, terrain, strides) -> (walked, why)``, the Drake simulation by default)."""
    from gaitlib.generator.blend_check import judge, terrain_of
    from gaitlib.library.interpolate import QueryError, query
    from gaitlib.library.reader import Library

    walk = walk or _walk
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
            terrain = terrain_of(lib, blend)
            verdict = judge(blend, terrain)
            checks.append({"label": label, "point": point, "passed": verdict.passed,
                           "worst": verdict.to_dict()["figures"]})
            failures += [f"{label} {point}: {name} {verdict[name].value:.3g} at t={verdict[name].t:.3f} s"
                         + (f" ({verdict[name].which})" if verdict[name].which else "")
                         + f" beyond {verdict.thresholds[name][0]:g}" for name in verdict.failures]
            if label == "centre":
                centre = (blend, terrain, point)
        walked, walk_reason = None, ""
        if centre is not None:
            blend, terrain, point = centre
            walked, walk_reason = walk(blend, terrain, strides)
            if not walked:
                failures.append(f"centre {point}: fell in the simulation ({strides} strides): {walk_reason}")
    return Certificate(kind="cell", passed=not failures, cell=tuple(cell), failures=tuple(failures),
                       checks=tuple(checks), walked=walked, walk_reason=walk_reason)


def _walk(blend, terrain, strides: int) -> tuple[bool, str]:
    """Walk a blend ``strides`` strides in the Drake simulation (the default controller, as the
    grid gaits), its stance feet planned on the blend's footholds."""
    from gaitlib.generator.simulate import simulate

    try:
        rep = simulate(blend, terrain, tuple(blend.stride), strides=strides, footholds=blend.footholds,
                       stance=blend.stance)
    except Exception as e:  # a blend the simulation refuses does not walk
        return False, f"simulation error: {type(e).__name__}: {e}"
    return bool(rep.success), rep.failure_reason or ""


def cell_job(path: str, family_name: str, cell: tuple[int, ...], strides: int) -> dict:
    """One cell's certificate as a dict (what a worker returns; ``certify_library``'s default job)."""
    return certify_cell(path, family_name, cell, strides).to_dict()


def certify_library(path: str, *, strides: int = 10, workers: int = 1, progress: bool = False,
                    known: dict[str, dict[CellKey, Certificate]] | None = None,
                    job: Callable[[str, str, tuple[int, ...], int], dict] = cell_job) -> CertifyReport:
    """Certify every cell of the library at ``path`` and store the certificates in it (atomically).

    ``known``: certificates already judged, by family and corner values; a cell found there keeps
    it (refinement re-certifies only the cells it made).  ``job``: what judges one cell
    (picklable; ``cell_job`` by default)."""
    from gaitlib.generator.blend_check import THRESHOLDS
    from gaitlib.generator.simulate import DEFAULT_CONTROLLER
    from gaitlib.library.reader import Library
    from gaitlib.library.schema import TRANSITION_FAMILY
    from gaitlib.library.writer import rewrite_with_certificates

    t0 = time.perf_counter()
    known = known or {}
    results: dict[str, list[Certificate]] = {}
    jobs, reused = [], 0
    with Library(path) as lib:
        for fam in lib.families():
            if fam == TRANSITION_FAMILY:  # transitions are not on a grid: no cells
                continue
            values = [a.values for a in lib.axes(fam)]
            for c in cells([len(v) for v in values]):
                old = known.get(fam, {}).get(cell_key(c, values))
                if old is None:
                    jobs.append((fam, c))
                else:
                    results.setdefault(fam, []).append(replace(old, cell=tuple(c)))
                    reused += 1
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="cell", desc="certify")
    if workers <= 1 or len(jobs) <= 1:
        outs = (job(path, f, c, strides) for f, c in jobs)
    else:
        ex = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
        outs = ex.map(job, *zip(*[(path, f, c, strides) for f, c in jobs]))
    for (fam, _), d in zip(jobs, outs):
        results.setdefault(fam, []).append(Certificate.from_dict(d))
        if bar is not None:
            bar.update()
    if workers > 1 and len(jobs) > 1:
        ex.shutdown()
    if bar is not None:
        bar.close()
    meta = json.dumps({"thresholds": {k: v[0] for k, v in THRESHOLDS.items()}, "strides": strides, "controller": DEFAULT_CONTROLLER,
                       "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, sort_keys=True)
    results = {fam: sorted(cs, key=lambda c: c.cell) for fam, cs in results.items()}
    rewrite_with_certificates(path, {fam: (to_json(cs), meta) for fam, cs in results.items()})
    report = CertifyReport(path=str(path), cells=len(jobs) + reused,
                           passed=sum(c.passed for cs in results.values() for c in cs),
                           wall_s=time.perf_counter() - t0, reused=reused,
                           certs={fam: {c.cell: c for c in cs} for fam, cs in results.items()})
    for fam, cs in results.items():
        report.families[fam] = {"cells": len(cs), "passed": sum(c.passed for c in cs),
                                "failed": [{"cell": list(c.cell), "failures": list(c.failures)} for c in cs
                                           if not c.passed]}
    return report
