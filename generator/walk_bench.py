"""Walking benchmark: simulate every solved gait of a library under each controller, count walked/fell per regime.

    python -m gaitlib.generator.walk_bench LIB.h5 [LIB.h5 ...] [--controllers phase,pd+ff,pd] [--strides 5,10]
        [--gaits ID,ID] [--push N] [--mass-error F] [--terrain-error M] [--seed S] [--workers 2] [--json OUT]

Regimes: flat, piles, stairs level / up / down (by the rise's sign).  Prints one table row per
(regime, controller, strides) and, with ``--json``, every run's outcome, failure reason, foothold
error and wall time.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context


def regime(family: str, grid: dict) -> str:
    from gaitlib.generator.families import family as registry_family

    return registry_family(family).regime_label(grid)


def _run_one(path: str, gait_id: str, controller: str, strides: int, perturbation: dict) -> dict:
    from gaitlib.generator.sim_model import Perturbation
    from gaitlib.generator.simulate import simulate
    from gaitlib.generator.terrain import terrain_from_dict
    from gaitlib.library.reader import Library

    with Library(path) as lib:
        g = lib.get(gait_id)
    w0 = time.perf_counter()
    try:
        rep = simulate(g.samples, terrain_from_dict(g.spec["terrain"]), tuple(g.stride), strides=strides,
                       controller=controller, footholds=g.footholds, stance=g.stance,
                       perturbation=Perturbation(**perturbation))
        out = {"success": rep.success, "reason": rep.failure_reason, "strides_completed": rep.strides_completed,
               "max_foothold_error_m": rep.max_foothold_error_m, "sim_wall_s": rep.sim_wall_time_s}
    except Exception as e:  # a benchmark row, not a crash
        out = {"success": False, "reason": f"error: {type(e).__name__}: {e}", "strides_completed": 0}
    out.update(library=path, gait_id=gait_id, regime=regime(g.family, g.grid), grid=g.grid, controller=controller,
               strides=strides, wall_s=time.perf_counter() - w0)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", nargs="+")
    p.add_argument("--controllers", default="phase,pd+ff")
    p.add_argument("--strides", default="5")
    p.add_argument("--gaits", help="comma-separated gait ids (default: every solved gait)")
    p.add_argument("--push", type=float, default=0.0)
    p.add_argument("--mass-error", type=float, default=0.0)
    p.add_argument("--terrain-error", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", help="write every run here")
    a = p.parse_args(argv)
    from gaitlib.library.reader import Library

    gaits = []
    for path in a.library:
        with Library(path) as lib:
            gaits += [(path, i.gait_id) for i in lib.list(status="solved")
                      if not a.gaits or i.gait_id in a.gaits.split(",")]
    pert = {"push_n": a.push, "mass_error": a.mass_error, "terrain_error_m": a.terrain_error, "seed": a.seed}
    jobs = [(path, gid, c, int(n), pert) for path, gid in gaits for c in a.controllers.split(",")
            for n in a.strides.split(",")]
    w0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers, mp_context=get_context("spawn")) as ex:
        rows = list(ex.map(_run_one, *zip(*jobs)))
    wall = time.perf_counter() - w0
    table = defaultdict(lambda: [0, 0, 0.0])
    for r in rows:
        for reg in (r["regime"], "all"):
            cell = table[(reg, r["controller"], r["strides"])]
            cell[0] += 1
            cell[1] += bool(r["success"])
            cell[2] += r["wall_s"]
    print("| regime | controller | strides | gaits | walked | fell | mean s per run |")
    print("|---|---|---|---|---|---|---|")
    for (reg, c, n), (tot, ok, ws) in sorted(table.items()):
        print(f"| {reg} | {c} | {n} | {tot} | {ok} | {tot - ok} | {ws / tot:.1f} |")
    print(f"{len(rows)} runs in {wall:.0f} s wall ({a.workers} workers)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"argv": argv, "wall_s": wall, "runs": rows}, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
