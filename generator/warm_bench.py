"""Warm-start cost: re-solve a library's gaits from a stored neighbour, with either guess.

    python -m gaitlib.generator.warm_bench LIB.h5 [TARGET=NEIGHBOUR ...] [--steps N]
                                  [--guess predict|copy] [--repeats R] [--json OUT.json]

Each step re-solves gait TARGET (its spec as the library's own sweep states it) from
gait NEIGHBOUR's stored solution, as a build would (``generator.guess.guess_from_result``):
``--guess predict`` (the default: the configurations and footholds move by the change
of the kinematic guess) or ``--guess copy`` (the neighbour's solution shifted onto the
new treads only).  Without explicit pairs, up to ``--steps`` solved grid-neighbour pairs
per family are taken, one grid step along one axis and within one stairs regime, spread
over the grid.  Printed: solve time (median of ``--repeats``), SNOPT evaluations and
cost per step, and the total.  Run the two guesses side by side (two processes on the
two cores) to compare them under the same load.  Results go in BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys

from gaitlib.generator.build import parse_sweep
from gaitlib.generator.families import family as family_named
from gaitlib.generator.guess import guess_from_result
from gaitlib.generator.robot import default_robot
from gaitlib.generator.solve import solve
from gaitlib.generator.transcription import Dircon
from gaitlib.library.reader import Library


def auto_steps(lib: Library, family: str, n: int) -> list[tuple[str, str]]:
    """Up to ``n`` (target, neighbour) pairs of solved gaits one grid step apart, spread over the grid."""
    axes = lib.axes(family)
    fam = family_named(family)
    pairs = []
    for info in sorted(lib.list(family, status="solved"), key=lambda i: i.gait_id):
        idx = tuple(min(range(len(a.values)), key=lambda i: abs(a.values[i] - info.grid[a.name])) for a in axes)
        for j in range(len(axes)):
            nxt = list(idx)
            nxt[j] += 1
            if nxt[j] >= len(axes[j].values):
                continue
            other = lib.at(family, tuple(nxt))
            if other is not None and other.status == "solved" and fam.regime(other.grid) == fam.regime(info.grid):
                pairs.append((other.gait_id, info.gait_id))
    if len(pairs) <= n:
        return pairs
    return [pairs[round(i * (len(pairs) - 1) / max(n - 1, 1))] for i in range(n)]


def measure(lib: Library, target: str, neighbour: str, predict: bool, repeats: int) -> dict:
    tgt = lib.get(target, arrays=False)
    nb = lib.get(neighbour)
    spec = parse_sweep(lib.provenance["sweep"]).spec_at(tgt.family, tgt.grid)
    times = []
    for _ in range(repeats):
        d = Dircon(spec, default_robot())
        r = solve(spec, guess=guess_from_result(d, nb, predict=predict), warm_start=neighbour, program=d)
        times.append(r.solver["time_s"])
    return {"target": target, "neighbour": neighbour, "guess": "predict" if predict else "copy",
            "status": r.status, "solve_s": statistics.median(times), "solve_s_all": times,
            "evaluations": r.solver["iterations"], "cost": r.solver["cost"], "neighbour_cost": nb.solver.get("cost")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.generator.warm_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("library")
    ap.add_argument("pairs", nargs="*", metavar="TARGET=NEIGHBOUR", help="gait ids (default: --steps per family)")
    ap.add_argument("--steps", type=int, default=3, help="pairs per family when none are given")
    ap.add_argument("--guess", choices=("predict", "copy"), default="predict")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", help="write the rows to this file")
    a = ap.parse_args(argv)
    if a.steps < 1 or a.repeats < 1:
        ap.error(f"--steps ({a.steps}) and --repeats ({a.repeats}) must be >= 1")
    rows = []
    with Library(a.library) as lib:
        if not lib.provenance.get("sweep"):
            ap.error(f"{a.library} holds no sweep definition (it was not written by gaitlib build): "
                     "the re-solves need the sweep's specs")
        infos = {i.gait_id: i for i in lib.list()}
        pairs = []
        for p in a.pairs:
            target, sep, neighbour = p.partition("=")
            if not sep or target not in infos or neighbour not in infos:
                ap.error(f"{p!r}: expected TARGET=NEIGHBOUR, two gait ids of {a.library} "
                         f"(`gaitlib info {a.library}` lists them)")
            if infos[neighbour].status != "solved":
                ap.error(f"{p!r}: the neighbour {neighbour} is {infos[neighbour].status}, not solved")
            pairs.append((target, neighbour))
        if not pairs:
            for fam in lib.families():
                pairs += auto_steps(lib, fam, a.steps)
        for target, neighbour in pairs:
            try:
                row = measure(lib, target, neighbour, a.guess == "predict", a.repeats)
            except Exception as e:  # one bad step must not lose the others' figures
                row = {"target": target, "neighbour": neighbour, "guess": a.guess, "status": "error",
                       "reason": f"{type(e).__name__}: {e}"}
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    print(f"| step (guess: {a.guess}) | status | solve s | evaluations | cost |")
    print("|---|---|---|---|---|")
    for r in rows:
        if r["status"] == "error":
            print(f"| {r['neighbour']} -> {r['target']} | error: {r['reason']} | - | - | - |")
            continue
        print(f"| {r['neighbour']} -> {r['target']} | {r['status']} | {r['solve_s']:.1f} | {r['evaluations']} "
              f"| {r['cost']:.4f} |")
    ok = [r for r in rows if r["status"] != "error"]
    if ok:
        print(f"total {sum(r['solve_s'] for r in ok):.1f} s, {sum(r['evaluations'] for r in ok)} evaluations "
              f"over {len(ok)} steps")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
