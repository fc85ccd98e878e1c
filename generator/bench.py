"""Benchmark: solve the paper's experiments several times and print the figures.

    python -m gaitlib.generator.bench [--repeats 3] [--experiments flat,stairs,stairs_down,piles]
                              [--solver ipopt|snopt|ipopt-lbfgs] [--simulate] [--json OUT.json]

Prints, per experiment, the median (over repeats) solve time (with SNOPT on stairs
including the solve of its stepping stone, ``generator.spec.stepping_stone``), the first
repeat's (with IPOPT it includes building the solver, once per program structure and
process) and the figures of the solution: iterations (SNOPT: function evaluations),
cost, peak torque, max dynamics residual (knots and collocation points, and dense),
achieved speed, check verdict and, with --simulate,
the closed-loop result under PD + feed-forward and under plain PD.  The solver is
deterministic, so repeats measure timing noise; report medians.  Results go in
BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

from gaitlib.generator.pipeline import solve_gait
from gaitlib.generator.spec import EXPERIMENTS, SOLVERS


def run(names: list[str], repeats: int, simulate: bool, solver: str | None = None) -> list[dict]:
    rows = []
    for name in names:
        times, last = [], None
        spec = EXPERIMENTS[name] if solver is None else EXPERIMENTS[name].with_(solver=solver)
        for _ in range(repeats):
            t0 = time.perf_counter()
            result, samples = solve_gait(spec)
            times.append(time.perf_counter() - t0)
            last = (result, samples)
            dg = result.solver.get("default_guess")
            via = f" (of which {dg['time_s']:.1f} s its stepping stone, rise {dg['stepping_stone']['rise']:+g})" if dg else ""
            print(f"  {name}: {result.status} in {result.solver.get('time_s', 0):.1f} s{via}", file=sys.stderr)
        result, samples = last
        s = result.summary()
        row = {
            "experiment": name,
            "repeats": repeats,
            "status": s["status"],
            "reason": s["reason"],
            "solver": spec.solver,
            "median_solve_s": statistics.median(times),
            # the first repeat: with IPOPT it includes building the solver (once per program structure)
            "first_solve_s": times[0],
            "min_solve_s": min(times),
            "max_solve_s": max(times),
            "evaluations": s["iterations"],
            "cost": s["cost"],
            "peak_torque_nm": s["peak_torque_nm"],
            "max_dynamics_residual": s["max_dynamics_residual"],
            "max_dense_dynamics_residual": s["max_dense_dynamics_residual"],
            "min_swing_clearance_m": s["min_swing_clearance_m"],
            "speed_mps": s["speed_mps"],
            "duration_s": s["duration_s"],
            "check_passed": s["check_passed"],
            # stairs: the solve of the gait whose solution was the default guess (generator.spec.stepping_stone)
            "stepping_stone": result.solver.get("default_guess"),
        }
        if simulate and result.status == "solved":
            from gaitlib.generator.simulate import simulate_result

            for ctrl in ("pd+ff", "pd"):
                rep = simulate_result(result, samples, strides=5, controller=ctrl)
                row[f"sim_{ctrl}"] = {
                    "success": rep.success,
                    "strides_completed": rep.strides_completed,
                    "distance_m": rep.distance_m,
                    "planned_distance_m": rep.planned_distance_m,
                    "max_tracking_error_rad": max(rep.tracking_max_rad.values()),
                    "peak_torque_nm": rep.peak_torque_nm,
                    "wall_time_s": rep.wall_time_s,
                    "failure_reason": rep.failure_reason,
                }
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    head = ("| experiment | solver | status | median solve s (min-max) | first s | iterations | cost | peak Nm | residual "
            "| dense residual | clearance m | speed m/s | check |")
    out = [head, "|" + "---|" * 13]
    for r in rows:
        out.append(
            f"| {r['experiment']} | {r['solver']} | {r['status']} | {r['median_solve_s']:.1f} "
            f"({r['min_solve_s']:.1f}-{r['max_solve_s']:.1f}) | {r['first_solve_s']:.1f} "
            f"| {r['evaluations']} | {r['cost']:.4f} | {r['peak_torque_nm']:.1f} | {_g(r['max_dynamics_residual'])} "
            f"| {_g(r['max_dense_dynamics_residual'])} | {_g(r['min_swing_clearance_m'])} | {r['speed_mps']:.3f} "
            f"| {'pass' if r['check_passed'] else 'FAIL'} |"
        )
    if any("sim_pd+ff" in r for r in rows):
        out += ["", "| experiment | controller | walked | strides | distance m (plan) | max track err rad | peak Nm | wall s |",
                "|" + "---|" * 8]
        for r in rows:
            for ctrl in ("pd+ff", "pd"):
                s = r.get(f"sim_{ctrl}")
                if s:
                    out.append(
                        f"| {r['experiment']} | {ctrl} | {'yes' if s['success'] else 'no: ' + s['failure_reason'][:60]} "
                        f"| {s['strides_completed']} | {s['distance_m']:.2f} ({s['planned_distance_m']:.2f}) "
                        f"| {s['max_tracking_error_rad']:.3f} | {s['peak_torque_nm']:.1f} | {s['wall_time_s']:.1f} |"
                    )
    return "\n".join(out)


def _g(x) -> str:
    return "-" if x is None else f"{x:.2g}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--experiments", default=",".join(EXPERIMENTS))
    p.add_argument("--simulate", action="store_true")
    p.add_argument("--solver", choices=list(SOLVERS), help="default: the spec's (ipopt)")
    p.add_argument("--json", help="also write the rows to this JSON file")
    a = p.parse_args(argv)
    names = [n for n in a.experiments.split(",") if n]
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad or a.repeats < 1:
        p.error(f"unknown experiments {bad}; valid: {sorted(EXPERIMENTS)}" if bad else "--repeats must be >= 1")
    rows = run(names, a.repeats, a.simulate, a.solver)
    print(f"machine: {platform.machine()}, {platform.python_version()}, repeats={a.repeats}")
    print(table(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
