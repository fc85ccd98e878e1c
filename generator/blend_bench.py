"""Blend quality: seeded random off-grid lookups judged densely on Drake's plant (issue 16).

    python -m gaitlib.generator.blend_bench LIB.h5 [--points N] [--seed S] [--family F ...]
                                                   [--old] [--allow-uncertified] [--lookup-only]
                                                   [--walk N] [--strides N] [--cells] [--cold] [--json OUT]

For each family, ``--points`` seeded random points inside the grid and off every grid value
are looked up (``library.interpolate.query`` at 100 Hz) and judged by
``generator.blend_check.judge`` against its ``THRESHOLDS`` (stance drift <= 1 mm, stance-foot
speed <= 1 cm/s, <= 1 N on a non-stance foot, penetration >= -1 mm, residual <= 5e-3, friction,
torque and joint-speed limits).  Every point asked counts: a refused lookup (a 409 in the
REST API: a corner not solved or not walked, or corners that cannot be blended) or an error
is a failure.  ``--old`` judges the pre-issue-16 blend in one global phase instead.  Printed:
per family the pass count, the refusals, how often each figure failed and its worst value
(where: point, time, which); then the in-process lookup time (p50, p90) of the mode-aligned
and of the global-phase blend over the same points (``--lookup-only``: only these times, no
judge; ``--cold``: each point asked once, on the Library this run opened with its default
cache, so the first reads of the cells' gaits from the file count: the cost of random lookups
over a whole family).  ``--walk N``: the first N served answers of each family also walk ``--strides``
strides (default 10) in the Drake simulation under the default controller, as a cell
certificate's centre does (``generator.certify``); printed as walked / walked-for, with the
reasons of the falls.  ``--cells``: instead of random points, every cell's certificate check
points (its centre and edge middles, ``library.certificates.check_points``), judged only (no
walk, no lookup timing, nothing written): how many pass, per family.  The default seed is used
by no test.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import numpy as np
from gaitlib.generator.blend_check import THRESHOLDS, judge, terrain_of
from gaitlib.library.interpolate import QueryError, query
from gaitlib.library.reader import Library

DEFAULT_SEED = 160_016
RATE_HZ = 100.0


def points(lib: Library, family: str, n: int, rng: np.random.Generator) -> list[dict[str, float]]:
    """``n`` uniform random points of ``family``'s grid, none on a grid value of an axis of more
    than one value (an axis of one value is held at it)."""
    axes = lib.axes(family)
    out: list[dict[str, float]] = []
    while len(out) < n:
        pt = {}
        for a in axes:
            lo, hi = a.range
            pt[a.name] = float(rng.uniform(lo, hi)) if hi > lo else float(lo)
        if all(len(a.values) == 1 or a.index_of(pt[a.name]) is None for a in axes):
            out.append(pt)
    return out


def point_parser(module: str, doc: str, points: int, seed: int) -> argparse.ArgumentParser:
    """The arguments every seeded off-grid benchmark over a library takes: LIB.h5, ``--points``,
    ``--seed``, ``--family`` (repeatable) and ``--json``."""
    ap = argparse.ArgumentParser(prog=f"python -m gaitlib.generator.{module}", description=doc.split("\n\n")[0])
    ap.add_argument("library")
    ap.add_argument("--points", type=int, default=points, help=f"random off-grid points per family (default {points})")
    ap.add_argument("--seed", type=int, default=seed, help=f"random seed (default {seed})")
    ap.add_argument("--family", action="append", help="families to measure (default: all)")
    ap.add_argument("--json", help="write the rows to this file")
    return ap


def families_asked(ap: argparse.ArgumentParser, lib: Library, asked: list[str] | None) -> list[str]:
    """The ``--family`` values (all the library's when none), or the parser's error naming a
    family the library does not hold (shared by the benchmarks over a library)."""
    fams = asked or lib.families()
    bad = [f for f in fams if f not in lib.families()]
    if bad:
        ap.error(f"--family {bad[0]!r} is not in the library; valid: {lib.families()}")
    return fams


def dump_json(path: str | None, obj: dict) -> None:
    """Write a benchmark's rows to ``path`` (nothing when None)."""
    if path:
        with open(path, "w") as f:
            json.dump(obj, f, indent=1, default=str)


def _lookup(lib: Library, family: str, pt: dict[str, float], method: str, allow: bool):
    params = {k: v for k, v in pt.items() if k != "speed"}
    return query(lib, family, params, pt.get("speed"), RATE_HZ, allow_uncertified=allow, _method=method)


def measure(lib: Library, family: str, pts: list[dict[str, float]], method: str, allow: bool, walk: int = 0,
            strides: int = 10) -> dict:
    """Judge every point, and walk the first ``walk`` served answers; returns the family's row
    (counts, failed figures, worst figures, walks and falls)."""
    from gaitlib.generator.certify import _walk

    row = {"family": family, "method": method, "points": len(pts), "passed": 0, "refused": 0, "errors": 0,
           "failed": Counter(), "worst": {}, "refusals": Counter(), "walks": 0, "walked": 0, "falls": []}
    for pt in pts:
        try:
            b = _lookup(lib, family, pt, method, allow)
        except QueryError as e:  # a 409 (or 422) in the REST API
            row["refused"] += 1
            row["refusals"][type(e).__name__] += 1
            continue
        try:
            terrain = terrain_of(lib, b)
            v = judge(b, terrain)
        except Exception as e:  # one bad point must not lose the others' figures
            row["errors"] += 1
            row["refusals"][f"{type(e).__name__}: {e}"] += 1
            continue
        if row["walks"] < walk:
            ok, why = _walk(b, terrain, strides)
            row["walks"] += 1
            row["walked"] += ok
            if not ok:
                row["falls"].append({"point": pt, "why": why})
        row["passed"] += v.passed
        row["failed"].update(v.failures)
        for name, w in v.figures.items():
            sense = THRESHOLDS[name][1]
            cur = row["worst"].get(name)
            if cur is None or (w.value > cur["value"] if sense == "max" else w.value < cur["value"]):
                row["worst"][name] = {"value": w.value, "t": w.t, "which": w.which, "point": pt}
    return row


def cell_points(lib: Library, family: str) -> list[dict[str, float]]:
    """Every cell's check points of ``family`` (centre, edge middles), as a certificate checks them."""
    from gaitlib.library.certificates import cells, check_points

    axes = lib.axes(family)
    values = [a.values for a in axes]
    return [{a.name: float(x) for a, x in zip(axes, pt)}
            for cell in cells([len(v) for v in values]) for _, pt in check_points(cell, values)]


def lookup_times(lib: Library, family: str, pts: list[dict[str, float]], method: str,
                 repeats: int = 5, warm: bool = True) -> list[tuple[float, float]]:
    """(wall s, CPU s of this process) of each lookup (without any check), ``repeats`` per point
    after one warm-up lookup (the CPU time is the steadier figure on a busy machine); without
    ``warm`` (``--cold``), each point's one lookup, no warm-up.  Refused points are left out."""
    out = []
    for pt in pts:
        if warm:
            try:
                _lookup(lib, family, pt, method, True)
            except QueryError:
                continue
        for _ in range(repeats if warm else 1):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                _lookup(lib, family, pt, method, True)
            except QueryError:
                break
            out.append((time.perf_counter() - t0, time.process_time() - c0))
    return out


def _fmt_point(pt: dict[str, float]) -> str:
    return " ".join(f"{k} {v:.4g}" for k, v in pt.items())


def report(rows: list[dict], times: dict[str, list[float]]) -> None:
    if rows:
        _report_rows(rows)
    for method, ts in times.items():
        if ts:
            ms = np.asarray(ts) * 1e3
            print(f"lookup ({method}, {RATE_HZ:g} Hz, no check): wall p50 {np.percentile(ms[:, 0], 50):.3f} ms, "
                  f"p90 {np.percentile(ms[:, 0], 90):.3f} ms; CPU p50 {np.percentile(ms[:, 1], 50):.3f} ms "
                  f"over {len(ms)} lookups")


def _report_rows(rows: list[dict]) -> None:
    print("| family | blend | passed | refused (409) / errors | failed figures | worst figures (point, t, which) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        failed = ", ".join(f"{k} {n}" for k, n in r["failed"].most_common()) or "-"
        worst = "; ".join(
            f"{k} {w['value']:.3g} ({_fmt_point(w['point'])}, t={w['t']:.2f}{', ' + w['which'] if w['which'] else ''})"
            for k, w in r["worst"].items() if k in ("residual", "stance_drift", "stance_speed", "swing_force",
                                                   "penetration", "friction", "torque", "joint_speed"))
        print(f"| {r['family']} | {r['method']} | {r['passed']}/{r['points']} | {r['refused']} / {r['errors']} | "
              f"{failed} | {worst or '-'} |")
        if r["walks"]:
            print(f"  {r['family']}: walked {r['walked']}/{r['walks']} served answers", file=sys.stderr)
        for f in r["falls"]:
            print(f"  {r['family']}: fell at {_fmt_point(f['point'])}: {f['why']}", file=sys.stderr)
        for why, n in r["refusals"].items():
            print(f"  {r['family']}: {n} x {why}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    ap = point_parser("blend_bench", __doc__, 50, DEFAULT_SEED)
    ap.add_argument("--old", action="store_true", help="judge the old global-phase blend instead")
    ap.add_argument("--allow-uncertified", action="store_true",
                    help="blend corners that did not walk instead of counting the point as refused")
    ap.add_argument("--lookup-only", action="store_true",
                    help="only time the lookups (no dense judge): the in-process lookup p50")
    ap.add_argument("--walk", type=int, default=0,
                    help="walk the first N served answers of each family in the simulation (default 0)")
    ap.add_argument("--strides", type=int, default=10, help="strides each walk (default 10)")
    ap.add_argument("--cells", action="store_true",
                    help="judge every cell's certificate check points instead of random points")
    ap.add_argument("--cold", action="store_true",
                    help="with --lookup-only: time each point's one lookup on this run's fresh Library (no warm-up)")
    a = ap.parse_args(argv)
    if a.points < 1:
        ap.error(f"--points = {a.points} must be >= 1")
    if a.cold and (not a.lookup_only or a.cells):
        ap.error("--cold times lookups only: give it with --lookup-only and without --cells")
    if a.walk < 0 or a.strides < 1:
        ap.error(f"--walk = {a.walk} must be >= 0 and --strides = {a.strides} >= 1")
    method = "global-phase" if a.old else "mode-aligned"
    rng = np.random.default_rng(a.seed)
    rows, times = [], {"mode-aligned, cold" if a.cold else "mode-aligned": [], "global-phase": []}
    with Library(a.library) as lib:
        for fam in families_asked(ap, lib, a.family):
            pts = cell_points(lib, fam) if a.cells else points(lib, fam, a.points, rng)
            if not a.lookup_only:
                rows.append(measure(lib, fam, pts, method, a.allow_uncertified, a.walk, a.strides))
            if a.cold:
                times["mode-aligned, cold"] += lookup_times(lib, fam, pts, "mode-aligned", warm=False)
                continue
            for m in times if not a.cells else ():
                times[m] += lookup_times(lib, fam, pts, m)
    report(rows, times)
    dump_json(a.json, {"rows": rows, "lookup_s": times, "seed": a.seed})
    return 0


if __name__ == "__main__":
    sys.exit(main())
