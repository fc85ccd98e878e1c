"""Exports (issue 20): how fast, and how exact the exact trajectory and a blend's trajectory are.

    python -m gaitlib.generator.export_bench LIB.h5 [--gait ID] [--rate 1000] [--repeats 9] [--json OUT.json]
    python -m gaitlib.generator.export_bench LIB.h5 --family F [--at AXIS=VALUE ...] [--rate 1000] ...

For one solved gait (the first, unless ``--gait``), or with ``--family`` one blend (at
``--at``; by default the centre of the family's first cell whose certificate passed):

* the time of ``library.export.select`` + ``export`` at ``--rate``, per format, from an open
  library (median and min wall time, and median CPU time of this process, of ``--repeats``
  runs; the first read of a gait, which checks its digest, is left out), each run paired with
  one of a fixed reference operation just before it (``np.savetxt`` of a 1001 x 40 array:
  ``reference_ms``, ``reference_cpu_ms``) and ``ratio`` the median of the pairs' wall-time
  ratios (steadier than the wall time on a shared machine: ``ratio x reference_cpu_ms``
  estimates the export's wall time on an idle one);
* the dense dynamics residual (/ m g, ``generator.check.trajectory_residual``) of the
  trajectory (``Gait.trajectory()`` or ``Blend.trajectory()``) at several rates, against the
  check's figure on the solver's own trajectory (``check.max_dense_dynamics_residual``; for a
  blend, each corner's) and, for a gait, against a linear resample of the stored samples to
  1 kHz (what other rates were before issue 20); for a blend also the dense judge
  (``generator.blend_check``) at 1 kHz and the cell's certificate.

Results go in BENCHMARKS.md ("Exports (issue 20)").
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import time
from typing import Any

import numpy as np
from gaitlib.generator.check import trajectory_residual
from gaitlib.library import export as X
from gaitlib.library.certificates import cells, check_points
from gaitlib.library.interpolate import blend_trajectory
from gaitlib.library.reader import Library
from gaitlib.library.trajectory import Trajectory

RATES = (100.0, 333.0, 1000.0, 2000.0, 5000.0)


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


REFERENCE = np.random.default_rng(0).normal(size=(1001, 40))


def reference() -> None:
    """The reference operation: ``np.savetxt`` of a fixed 1001 x 40 array (a formatting load like
    the text exports', single-threaded)."""
    np.savetxt(io.StringIO(), REFERENCE, delimiter=",", fmt="%.9g")


def _timed(fn: Any) -> tuple[float, float, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def _export(lib: Library, what: dict[str, Any], rate: float, fmt: str) -> int:
    traj, meta = X.select(lib, rate_hz=rate, **what)
    return len(X.export(traj, fmt, meta))


def timings(lib: Library, what: dict[str, Any], rate: float, repeats: int) -> dict[str, Any]:
    """Per format the time of ``select(**what)`` + ``export`` (module docstring); each run is paired
    with a run of ``reference`` just before it, and ``ratio`` is the median of the pairs' ratios."""
    X.select(lib, rate_hz=rate, **what)  # the first read checks the gaits' digests: not part of an export's cost
    out: dict[str, Any] = {}
    ref_wall, ref_cpu = [], []
    for fmt in X.FORMATS:
        ts, cpu, ratios, size = [], [], [], 0
        for _ in range(repeats):
            rw, rc, _ = _timed(reference)
            w, c, size = _timed(lambda fmt=fmt: _export(lib, what, rate, fmt))
            ts.append(w)
            cpu.append(c)
            ratios.append(w / rw)
            ref_wall.append(rw)
            ref_cpu.append(rc)
        out[fmt] = {"median_ms": 1e3 * statistics.median(ts), "min_ms": 1e3 * min(ts),
                    "median_cpu_ms": 1e3 * statistics.median(cpu), "bytes": size,
                    "ratio": statistics.median(ratios)}
    out["reference_ms"] = 1e3 * statistics.median(ref_wall)
    out["reference_cpu_ms"] = 1e3 * statistics.median(ref_cpu)
    return out


def certified_centre(lib: Library, family: str) -> dict[str, float]:
    """The centre of ``family``'s first cell whose certificate passed (ValueError when none did)."""
    axes = lib.axes(family)
    stored = lib.certificates(family) or {}
    for c in cells([len(a.values) for a in axes]):
        if c in stored and stored[c].passed:
            _, values = check_points(c, [a.values for a in axes])[0]  # ("centre", point)
            return {a.name: float(v) for a, v in zip(axes, values)}
    raise ValueError(f"no cell of family {family!r} has a certificate that passed")


def gait_report(lib: Library, gid: str, rate: float, repeats: int) -> dict[str, Any]:
    g = lib.get(gid)
    exact = g.trajectory()
    return {"gait": gid, "duration_s": g.duration, "knots": len(g.t), "rate_hz": rate,
            "export": timings(lib, {"gait": gid}, rate, repeats),
            "residual": {"solver_check": g.check.get("max_dense_dynamics_residual"),
                         **{f"exact_{r:g}hz": _residual(exact.at(r)) for r in RATES},
                         f"linear_from_{g.samples.rate_hz:g}hz_to_1000hz": _residual(
                             linear_resample(g.samples, exact.at(1000.0).t))}}


def blend_report(lib: Library, family: str, point: dict[str, float], rate: float, repeats: int) -> dict[str, Any]:
    from gaitlib.generator.blend_check import judge, terrain_of

    params = {k: v for k, v in point.items() if k != "speed"}
    what = {"family": family, "params": params, "speed": point.get("speed"), "allow_uncertified": True}
    tr = blend_trajectory(lib, family, params, point.get("speed"), allow_uncertified=True)
    dense = tr.at(1000.0)
    verdict = judge(dense, terrain_of(lib, dense))
    return {"family": family, "point": point, "sources": dense.sources, "duration_s": dense.duration,
            "rate_hz": rate, "certificate": dense.certificate.to_dict(),
            "export": timings(lib, what, rate, repeats),
            "residual": {"corners_solver_check": {g: lib.get(g).check.get("max_dense_dynamics_residual")
                                                  for g, _ in dense.sources},
                         **{f"blend_{r:g}hz": _residual(tr.at(r)) for r in RATES}},
            "judge_1000hz": {k: w.value for k, w in verdict.figures.items()}, "judge_passed": verdict.passed}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", metavar="LIB.h5")
    p.add_argument("--gait", help="a solved gait id (default: the first)")
    p.add_argument("--family", help="measure a blend of this family instead of a gait")
    p.add_argument("--at", action="append", default=[], metavar="AXIS=VALUE",
                   help="the blend's point (default: the centre of the first certified cell)")
    p.add_argument("--rate", type=float, default=1000.0, help="export rate, Hz")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args(argv)
    with Library(args.library) as lib:
        if args.family:
            point = ({k: float(v) for k, v in (a.split("=", 1) for a in args.at)} if args.at
                     else certified_centre(lib, args.family))
            rep = blend_report(lib, args.family, point, args.rate, args.repeats)
        else:
            rep = gait_report(lib, args.gait or lib.list(status="solved")[0].gait_id, args.rate, args.repeats)
    print(json.dumps(rep, indent=2, default=str))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rep, f, indent=2, default=str)
    return rep


if __name__ == "__main__":
    main()
