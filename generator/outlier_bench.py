"""Benchmark of the build's cost-outlier pass (``generator.build.outliers``) on a finished library.

    python -m gaitlib.generator.outlier_bench LIB.h5 OUT.h5 [--workers N] [--tolerance X]

Runs the pass a build runs after its grid, with the build's own functions (``find``, ``better``,
``OutlierState`` and its rounds, ``build.task.solve_task`` with the walk and the walk retry), over
every gait of ``LIB.h5`` (refined values included), then writes ``OUT.h5``: the same gaits with the
kept replacements, its cells certified (``generator.certify``), reusing ``LIB.h5``'s certificate of
every cell whose corners were not replaced.  Prints each re-solve, the counts and the
certification table; ``OUT.h5.json`` holds the summary.  Compare the two files' off-grid answers
with ``generator.blend_bench``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from gaitlib.generator.build import parse_sweep
from gaitlib.generator.build.outliers import ROUNDS, OutlierState, better, cost_of, find
from gaitlib.generator.build.task import solve_task


def _sweep_of(lib):
    """The library's sweep with the values refinement added (its axes' values the sweep lacks)."""
    sw = parse_sweep(lib.provenance["sweep"])
    base = {fs.family: sw.axes_of(fs) for fs in sw.families}
    added = {f: {x.name: [v for v in x.values if all(abs(v - b) > 1e-9 for b in base[f][x.name])]
                 for x in lib.axes(f)} for f in lib.families() if f in base}
    return sw.with_refined(added)


def resolve(lib, workers: int, tolerance: float, log=print) -> tuple[dict, dict, OutlierState]:
    """The pass over ``lib``'s gaits: (records after it, {gait_id: samples} of the replaced, state)."""
    sw = _sweep_of(lib)
    pts = sw.points()
    by_id = {p.gait_id: p for p in pts}
    recs = {p.gait_id: lib.get(p.gait_id) for p in pts if p.gait_id in lib}
    samples, st = {}, OutlierState()
    with ProcessPoolExecutor(workers) as ex:
        while st.rounds < ROUNDS:
            todo = find(sw, pts, recs, tolerance, st.tried, st.last_replaced())
            if not todo:
                break
            st.rounds += 1
            log(f"round {st.rounds}: {len(todo)} to solve again")
            futs = [(o, ex.submit(solve_task, by_id[o.gait_id].spec.to_dict(), o.gait_id,
                                  [(n, recs[n]) for n in o.neighbours], 100.0, None, by_id[o.gait_id].time_limit_s,
                                  True, None, sw.walk_strides, sw.retry_margins())) for o in todo]
            for o, f in futs:
                r = f.result()
                res = r["result"]
                keep, why = better(recs[o.gait_id], res)
                log(f"  {o.gait_id}: {o.why()}: {o.cost:.4g} -> {cost_of(res)}, " + ("kept" if keep else why))
                if keep:
                    res.solver["replaced"] = {"cost": o.cost, "warm_start": recs[o.gait_id].warm_start, "why": o.why()}
                    recs[o.gait_id], samples[o.gait_id] = res, r["samples"]
                st.record(o.gait_id, o, cost_of(res), keep, why or o.why())
    return recs, samples, st


def main(argv: list[str] | None = None) -> int:
    from gaitlib.generator.certify import certify_library
    from gaitlib.generator.pipeline import gait_provenance
    from gaitlib.library.certificates import cell_corners, cell_key
    from gaitlib.library.reader import Library, LibraryError
    from gaitlib.library.writer import LibraryWriter, output_problem

    ap = argparse.ArgumentParser(prog="outlier_bench", description=__doc__.split("\n")[0])
    ap.add_argument("library")
    ap.add_argument("out")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tolerance", type=float, default=0.1)
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error(f"--workers = {a.workers} must be >= 1")
    if not 0.0 < a.tolerance <= 10.0:
        ap.error(f"--tolerance = {a.tolerance:g} must be in (0, 10] (the fraction above the neighbours' line)")
    problem = output_problem(a.out, "OUT")  # before the half hour of solving that fills it
    if problem is not None:
        ap.error(problem)
    t0 = time.perf_counter()
    try:
        lib = Library(a.library)
    except LibraryError as e:
        ap.error(str(e))
    with lib:
        recs, samples, st = resolve(lib, a.workers, a.tolerance)
        wall = time.perf_counter() - t0
        with LibraryWriter(a.out, gait_provenance(lib.provenance["sweep"])) as w:
            fams = [f for f in lib.families() if f != "transition"]
            for f in fams:
                w.add_family(f, {x.name: list(x.values) for x in lib.axes(f)})
            for gid, rec in recs.items():
                if gid in samples:
                    g = lib.get(gid, arrays=False)
                    w.add_gait(gid, rec, samples[gid], g.family, g.grid)
                else:
                    w.add_from_file(a.library, [gid])
        known = {}
        for f in fams:
            values = [x.values for x in lib.axes(f)]
            sizes = [len(v) for v in values]
            for c, cert in (lib.certificates(f) or {}).items():
                ids = {i.gait_id for i in (lib.at(f, idx) for idx in cell_corners(c, sizes)) if i is not None}
                if not ids & set(samples):
                    known.setdefault(f, {})[cell_key(c, values)] = cert
    rep = certify_library(a.out, workers=a.workers, known=known)
    print(f"{len(samples)} replaced of {len(st.tried)} solved again in {st.rounds} rounds, {wall:.0f} s")
    print(rep.table())
    with open(a.out + ".json", "w") as fh:
        json.dump({**st.summary(), "wall_s": wall, "certified": rep.to_dict()}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
