"""Interpolation quality: the blend at cell centres against a direct solve there.

    python -m gaitlib.generator.interp_bench LIB.h5 [--family F ...] [--cells N] [--json OUT.json]

For up to ``--cells`` cells per family whose corners are all solved, take the cell
centre, blend the library there (``library.interpolate.query``), and solve the same
point directly (the spec the library's own sweep gives that point), warm-started from
the corner nearest the centre as a build would
(``generator.guess.guess_from_result``), then check it independently.  Printed per
cell: the joint-angle RMS and max difference between blend and direct solve in
normalized phase, and the dynamics residual (/ m g) of the blend and of the direct
solve at 100 Hz (``generator.check.trajectory_residual``).  Results go in BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys

import numpy as np
from gaitlib.generator.build import parse_sweep
from gaitlib.generator.check import trajectory_residual
from gaitlib.generator.guess import guess_from_result
from gaitlib.generator.pipeline import solve_gait
from gaitlib.generator.restore import DEFAULT_RATE_HZ
from gaitlib.generator.robot import default_robot
from gaitlib.generator.transcription import Dircon
from gaitlib.library.interpolate import query
from gaitlib.library.reader import Library

PHASES = 200  # points of normalized phase the joint angles are compared at


def _cells(lib: Library, family: str) -> list[tuple[dict[str, float], list[str]]]:
    """(centre, corner gait ids) of the family's cells whose corners are all solved, nearest
    the middle of the grid first.  An axis of one value is a cell of one value."""
    axes = lib.axes(family)
    lows = [range(max(len(a.values) - 1, 1)) for a in axes]
    out = []
    for lo in itertools.product(*lows):
        corners = itertools.product(*[(i, i + 1) if len(a.values) > 1 else (i,) for a, i in zip(axes, lo)])
        infos = [lib.at(family, c) for c in corners]
        if all(i is not None and i.status == "solved" for i in infos):
            centre = {a.name: 0.5 * (a.values[i] + a.values[min(i + 1, len(a.values) - 1)]) for a, i in zip(axes, lo)}
            out.append((centre, [i.gait_id for i in infos]))
    mid = {a.name: 0.5 * (a.values[0] + a.values[-1]) for a in axes}
    span = {a.name: (a.values[-1] - a.values[0]) or 1.0 for a in axes}
    out.sort(key=lambda c: sum(((c[0][n] - mid[n]) / span[n]) ** 2 for n in c[0]))
    return out


def _nearest_corner(lib: Library, family: str, centre: dict[str, float], corners: list[str]):
    """The corner of the cell nearest its centre (in grid-normalized distance), as a build would warm-start."""
    axes = lib.axes(family)
    span = {a.name: (a.values[-1] - a.values[0]) or 1.0 for a in axes}
    infos = [lib.get(g, arrays=False) for g in corners]
    best = min(infos, key=lambda i: (sum(((i.grid[n] - centre[n]) / span[n]) ** 2 for n in centre), i.gait_id))
    return lib.get(best.gait_id)


def _in_phase(t: np.ndarray, x: np.ndarray, n: int = PHASES) -> np.ndarray:
    s = (t - t[0]) / (t[-1] - t[0])
    at = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(at, s, x[:, j]) for j in range(x.shape[1])])


def measure(lib: Library, family: str, centre: dict[str, float], corners: list[str]) -> dict:
    corner = _nearest_corner(lib, family, centre, corners)
    spec = parse_sweep(lib.provenance["sweep"]).spec_at(family, centre)  # as the build would state it
    params = {k: v for k, v in centre.items() if k != "speed"}
    blend = query(lib, family, params, centre["speed"], rate_hz=DEFAULT_RATE_HZ, allow_uncertified=True)
    res_blend = trajectory_residual(blend.q_names, blend.u_names, blend.q, blend.v, blend.vdot, blend.u, blend.forces)
    d = Dircon(spec, default_robot())
    result, samples = solve_gait(spec, guess=guess_from_result(d, corner), warm_start=corner.gait_id, program=d)
    row = {"family": family, "point": centre, "warm_start": corner.gait_id, "status": result.status,
           "solve_s": result.solver.get("time_s"), "blend_residual_max": res_blend["max_dynamics_residual"],
           "blend_residual_median": res_blend["median_dynamics_residual"]}
    if result.status != "solved" or samples is None:
        row["reason"] = result.reason
        return row
    names = [n for n in blend.q_names if not n.startswith("base")]
    qb = _in_phase(blend.t, blend.q[:, [blend.q_names.index(n) for n in names]])
    qd = _in_phase(samples.t, samples.q[:, [result.q_names.index(n) for n in names]])
    diff = qb - qd
    res_direct = trajectory_residual(result.q_names, result.u_names, samples.q, samples.v, samples.vdot,
                                     samples.u, samples.forces)
    row.update(joint_rms_rad=float(np.sqrt(np.mean(diff**2))), joint_max_rad=float(np.abs(diff).max()),
               direct_residual_max=res_direct["max_dynamics_residual"], direct_residual_median=res_direct["median_dynamics_residual"],
               direct_speed_mps=result.summary()["speed_mps"], blend_speed_mps=blend.speed)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.generator.interp_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("library")
    ap.add_argument("--family", action="append", help="families to measure (default: all)")
    ap.add_argument("--cells", type=int, default=2, help="cells per family, nearest the grid's middle first")
    ap.add_argument("--json", help="write the rows to this file")
    a = ap.parse_args(argv)
    if a.cells < 1:
        ap.error(f"--cells = {a.cells} must be >= 1")
    rows = []
    with Library(a.library) as lib:
        fams = a.family or lib.families()
        bad = [f for f in fams if f not in lib.families()]
        if bad:
            ap.error(f"--family {bad[0]!r} is not in the library; valid: {lib.families()}")
        if not lib.provenance.get("sweep"):
            ap.error(f"{a.library} holds no sweep definition (it was not written by gaitlib build): "
                     "the direct solves need the sweep's specs")
        for fam in fams:
            cells = _cells(lib, fam)[: a.cells]
            if not cells:
                print(f"{fam}: no cell with all corners solved", file=sys.stderr)
            for centre, corners in cells:
                try:
                    row = measure(lib, fam, centre, corners)
                except Exception as e:  # one bad cell must not lose the others' figures
                    row = {"family": fam, "point": centre, "status": "error", "reason": f"{type(e).__name__}: {e}",
                           "blend_residual_max": float("nan"), "blend_residual_median": float("nan")}
                rows.append(row)
                print(json.dumps(row), file=sys.stderr)
    print("| family | cell centre | direct solve | joint RMS rad (max) | blend residual max (median) | direct residual max (median) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        pt = ", ".join(f"{k} {v:g}" for k, v in r["point"].items())
        if r["status"] != "solved":
            print(f"| {r['family']} | {pt} | {r['status']} | - | {r['blend_residual_max']:.2g} "
                  f"({r['blend_residual_median']:.2g}) | - |")
            continue
        print(f"| {r['family']} | {pt} | {r['solve_s']:.1f} s from {r['warm_start']} | {r['joint_rms_rad']:.3f} "
              f"({r['joint_max_rad']:.3f}) | {r['blend_residual_max']:.2g} ({r['blend_residual_median']:.2g}) | "
              f"{r['direct_residual_max']:.2g} ({r['direct_residual_median']:.2g}) |")
    ok = [r for r in rows if r["status"] == "solved"]
    if ok:
        print(f"median joint RMS {statistics.median(r['joint_rms_rad'] for r in ok):.3f} rad over {len(ok)} cells")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
