"""Polish on demand, measured: seeded random off-grid points solved at the point itself (issue 16).

    python -m gaitlib.generator.polish_bench LIB.h5 [--points N] [--seed S] [--family F ...]
                                                    [--time-limit S] [--json OUT]

For each family, ``--points`` seeded random points inside the grid and off every grid value
(``generator.blend_bench.points``) are polished (``generator.polish.polish``: DIRCON at the
point, warm-started from the knot blend of its cell's corners, then from the nearest corner,
``--time-limit`` seconds for both), in one process, after one solver build per family
(``generator.polish.prebuild``, as the server does at start; its time is printed apart).
Each answer is then judged by the blends' dense judge (``generator.blend_check.judge``,
issue 16's thresholds): a polish that found no checked solution, or whose answer fails the
judge, is a failure; every point asked counts.  Printed: per family the successes, the
judge's passes, the wall time p50 / p90 / max, IPOPT iterations p50, which warm start
solved and whether it started from stored multipliers.  The default seed is used by no test.
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np
from gaitlib.generator.blend_bench import dump_json, families_asked, point_parser, points
from gaitlib.generator.blend_check import judge, terrain_of
from gaitlib.generator.polish import DEFAULT_TIME_LIMIT_S, PolishError, polish, prebuild
from gaitlib.library.interpolate import QueryError
from gaitlib.library.reader import Library

DEFAULT_SEED = 160_055


def _one(lib: Library, family: str, pt: dict[str, float], time_limit_s: float) -> dict:
    params = {k: v for k, v in pt.items() if k != "speed"}
    t0 = time.perf_counter()
    row: dict = {"family": family, "point": pt}
    try:
        out = polish(lib, family, params, pt.get("speed"), time_limit_s=time_limit_s)
    except (PolishError, QueryError) as e:
        row.update(status="failed", reason=str(e), wall_s=time.perf_counter() - t0,
                   attempts=getattr(e, "attempts", []))
        return row
    row.update(status="solved", wall_s=time.perf_counter() - t0, attempts=out.report["attempts"],
               warm_start=out.report["warm_start"])
    v = judge(out.answer, terrain_of(lib, out.answer))
    row.update(judged=v.passed, failures=v.failures, worst={k: w.value for k, w in v.figures.items()})
    return row


def _quantile(xs: list[float], q: float) -> float:
    return float(np.quantile(xs, q)) if xs else float("nan")


def report(rows: list[dict], builds: dict[str, float]) -> None:
    print("| family | points | polished | judge passed | wall p50 / p90 / max s | IPOPT iterations p50 "
          "| solved from | from multipliers | solver build s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for fam in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == fam]
        ok = [r for r in rs if r["status"] == "solved"]
        walls = [r["wall_s"] for r in rs]
        its = [a["iterations"] for r in ok for a in r["attempts"][-1:] if a.get("iterations") is not None]
        starts = {s: sum(r.get("warm_start") == s for r in ok) for s in {r.get("warm_start") for r in ok}}
        duals = sum(bool(r["attempts"][-1].get("warm_duals")) for r in ok if r["attempts"])
        print(f"| {fam} | {len(rs)} | {len(ok)} | {sum(bool(r.get('judged')) for r in ok)} | "
              f"{_quantile(walls, 0.5):.1f} / {_quantile(walls, 0.9):.1f} / {max(walls):.1f} | "
              f"{statistics.median(its) if its else float('nan'):.0f} | "
              f"{', '.join(f'{k} {v}' for k, v in sorted(starts.items(), key=str))} | {duals}/{len(ok)} | "
              f"{builds.get(fam, float('nan')):.1f} |")
    for r in rows:
        if r["status"] != "solved" or not r.get("judged"):
            why = r.get("reason") or f"judge failed: {r.get('failures')} {r.get('worst')}"
            print(f"  {r['family']} {r['point']}: {why}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    ap = point_parser("polish_bench", __doc__, 10, DEFAULT_SEED)
    ap.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S,
                    help=f"seconds per point for all warm starts (default {DEFAULT_TIME_LIMIT_S:g})")
    a = ap.parse_args(argv)
    if a.points < 1:
        ap.error(f"--points = {a.points} must be >= 1")
    if not a.time_limit > 0:
        ap.error(f"--time-limit = {a.time_limit} must be > 0 s")
    rng = np.random.default_rng(a.seed)
    rows, builds = [], {}
    with Library(a.library) as lib:
        for fam in families_asked(ap, lib, a.family):
            builds[fam] = prebuild(lib, fam)
            for pt in points(lib, fam, a.points, rng):
                rows.append(_one(lib, fam, pt, a.time_limit))
                print(json.dumps(rows[-1], default=str), file=sys.stderr, flush=True)
    report(rows, builds)
    dump_json(a.json, {"rows": rows, "builds_s": builds, "seed": a.seed})
    return 0


if __name__ == "__main__":
    sys.exit(main())
