"""Exports (issue 20): how fast, and how exact the exact trajectory is.

    python -m gaitlib.generator.export_bench LIB.h5 [--gait ID] [--rate 1000] [--repeats 9] [--json OUT.json]

For one solved gait (the first, unless ``--gait``):

* the time of ``library.export.select`` + ``export`` of its exact trajectory at ``--rate``, per
  format, from an open library (median and min wall time, and median CPU time of this process, of
  ``--repeats`` runs; the first read of the gait, which checks its digest, is left out);
* the dense dynamics residual (/ m g, ``generator.check.trajectory_residual``) of the exact
  trajectory (``Gait.trajectory()``) at 1 kHz and other rates, against the check's figure on the
  solver's own trajectory (``check.max_dense_dynamics_residual``) and against a linear resample
  of the stored samples to 1 kHz (what other rates were before issue 20).

Results go in BENCHMARKS.md ("Exports (issue 20)").
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from gaitlib.generator.check import trajectory_residual
from gaitlib.library import export as X
from gaitlib.library.reader import Library
from gaitlib.library.trajectory import Trajectory


def _residual(tr: Trajectory) -> dict[str, float]:
    r = trajectory_residual(tr.q_names, tr.u_names, tr.q, tr.v, tr.vdot, tr.u, tr.forces)
    return {"max": r["max_dynamics_residual"], "median": r["median_dynamics_residual"], "samples": r["samples"]}


def linear_resample(s: Trajectory, times: np.ndarray) -> Trajectory:
    """The stored samples linearly interpolated to ``times`` (every column on its own)."""
    lin = lambda a: np.stack([np.interp(times, s.t, col) for col in a.reshape(len(s.t), -1).T], 1)
    n = len(times)
    return Trajectory(times, lin(s.q), lin(s.v), lin(s.vdot), lin(s.u), lin(s.forces).reshape(n, -1, 2),
                      q_names=s.q_names, u_names=s.u_names, contact_names=s.contact_names, stance=s.stance,
                      touchdowns=s.touchdowns)


def timings(lib: Library, gait_id: str, rate: float, repeats: int) -> dict[str, dict[str, float]]:
    lib.get(gait_id)  # the first read checks the gait's digest: not part of an export's cost
    out = {}
    for fmt in X.FORMATS:
        ts, cpu, size = [], [], 0
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            traj, meta = X.select(lib, gait=gait_id, rate_hz=rate)
            size = len(X.export(traj, fmt, meta))
            ts.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        out[fmt] = {"median_ms": 1e3 * statistics.median(ts), "min_ms": 1e3 * min(ts),
                    "median_cpu_ms": 1e3 * statistics.median(cpu), "bytes": size}
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", metavar="LIB.h5")
    p.add_argument("--gait", help="a solved gait id (default: the first)")
    p.add_argument("--rate", type=float, default=1000.0, help="export rate, Hz")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args(argv)
    with Library(args.library) as lib:
        gid = args.gait or lib.list(status="solved")[0].gait_id
        g = lib.get(gid)
        exact = g.trajectory()
        dense = exact.at(1000.0)
        rep = {"gait": gid, "duration_s": g.duration, "knots": len(g.t), "rate_hz": args.rate,
               "export": timings(lib, gid, args.rate, args.repeats),
               "residual": {"solver_check": g.check.get("max_dense_dynamics_residual"),
                            **{f"exact_{r:g}hz": _residual(exact.at(r)) for r in (1000.0, 2000.0, 333.0)},
                            f"linear_from_{g.samples.rate_hz:g}hz_to_1000hz": _residual(
                                linear_resample(g.samples, dense.t))}}
    print(json.dumps(rep, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rep, f, indent=2)
    return rep


if __name__ == "__main__":
    main()
