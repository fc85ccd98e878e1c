"""Solve one gait: build the program, set the guess, run the solver, extract.

The solver is the spec's (``generator.spec.SOLVERS``): IPOPT with the exact Hessian
(``generator.nlp``, the default), Drake's SNOPT, or Drake's limited-memory IPOPT.

``solve(spec)`` returns a ``GaitResult`` whose status is the solver's verdict only
until the independent check (``generator.check``) has run; ``solve_and_check`` runs
both, and a gait counts as solved only when the check passes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from gaitlib.generator.guess import default_guess, guess_from_result, set_guess
from gaitlib.generator.nlp import solve_exact
from gaitlib.generator.result import GaitResult
from gaitlib.generator.robot import default_robot
from gaitlib.generator.rows import IMPULSE_SCALE
from gaitlib.generator.spec import GaitSpec, stepping_stone
from gaitlib.generator.transcription import Dircon, SolveTimeLimit
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

robot = default_robot

def _split(rows: np.ndarray, scale: float, side: str) -> np.ndarray:
    """Stance rows (t, n_toe, n_heel) -> per-point (tangential, normal) for the 4 points."""
    out = np.zeros((4, 2))
    t, ntoe, nheel = rows * scale
    total = ntoe + nheel
    wt = 0.5 if total <= 1e-12 else ntoe / total
    i = 0 if side == "left" else 2
    out[i] = (t * wt, ntoe)
    out[i + 1] = (t * (1 - wt), nheel)
    return out


def snopt_options(spec: GaitSpec) -> SolverOptions:
    """SNOPT settings.  "Scale option" 1 (with the program's variable scaling) took the
    stairs case from 130-160 s to ~45-50 s; the limits that were tried and did not help
    are listed in BENCHMARKS.md."""
    opts = SolverOptions()
    sid = SnoptSolver().solver_id()
    for k, v in {
        "Major feasibility tolerance": spec.tolerance,
        "Major optimality tolerance": max(spec.tolerance, 1e-5),
        "Major iterations limit": spec.max_iterations,
        "Iterations limit": 200000,
        "Superbasics limit": 4000,
        "Scale option": 1,
        "Hessian updates": 10,
    }.items():
        opts.SetOption(sid, k, v)
    return opts


def solve(spec: GaitSpec, guess: dict | None = None, warm_start: str = "default",
          program: Dircon | None = None, time_limit_s: float | None = None) -> GaitResult:
    """Solve the hybrid DIRCON program of ``spec`` from ``guess`` (default guess if None).

    With SNOPT, the default guess of stairs is a solved easier staircase (``stepping_stone``): its
    solve counts in ``solver["time_s"]`` and is described in ``solver["default_guess"]``;
    if it does not solve, the kinematic guess is used.

    ``program``: the unsolved ``Dircon(spec, robot())`` the guess was made for, if the
    caller has built it already; a program whose solve failed or timed out may be passed
    again with another guess (``generator.polish`` tries its warm starts on one program), one
    that solved may not (ValueError).
    ``time_limit_s``: wall-clock budget from this call (or from the program's build, if
    the caller built it and this is its first solve); past it the solver is stopped and
    ``SolveTimeLimit`` raised.
    The check is one iteration late at most (IPOPT: ~0.1 s; SNOPT: one QP, seconds)."""
    if time_limit_s is not None and not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise ValueError(f"time_limit_s must be a positive number of seconds, got {time_limit_s!r}")
    r = robot()
    t0 = time.perf_counter()
    if program is not None and (program.spec != spec or program.robot is not r):
        raise ValueError("program was built for another spec or robot")
    if program is not None and program.solved:
        raise ValueError("program has been solved already: build a new Dircon (only a failed solve may be re-run)")
    first = stepping_stone(spec) if guess is None else None
    if first is not None:
        return _solve_from(first, spec, warm_start, program, time_limit_s)
    d = program if program is not None else Dircon(spec, r)
    t_prior = d.build_s if program is not None and d.solves == 0 else 0.0  # built by the caller, for this solve
    d.solves += 1
    d.evaluations.reset()
    g = guess if guess is not None else default_guess(d)
    x0 = set_guess(d, g)
    deadline = None if time_limit_s is None else t0 - t_prior + time_limit_s
    t_build = time.perf_counter() - t0 + t_prior
    run = _run(d, x0, g, deadline, time_limit_s)
    d.solved = run.ok
    t_build += run.build_s
    t_solve = time.perf_counter() - t0 - (t_build - t_prior)
    status = "solved" if run.ok else ("infeasible" if run.infeasible else "failed")
    reason = "" if run.ok else f"{run.result_name} (solver info {run.info}); {worst_violations(d, run.x)}"
    solver = {
        "name": spec.solver,
        "time_s": t_solve,
        "build_s": t_build,
        # IPOPT: its iterations.  Drake's bundled SNOPT reports no iteration count:
        # there, the number of function-and-gradient evaluations (>= major iterations).
        "iterations": run.iterations,
        "cost": run.cost,
        "info": run.info,
        "result": run.result_name,
        "warm_duals": run.warm_duals,  # IPOPT started from the neighbour's multipliers too
    }
    return _result(d, spec, run.x, status, reason, solver, warm_start, run.duals)


@dataclass
class _Run:
    """What a solver returned, in one shape for IPOPT (exact Hessian) and Drake's solvers."""

    x: np.ndarray
    ok: bool
    result_name: str
    cost: float
    iterations: int
    info: int
    infeasible: bool
    duals: dict | None = None
    warm_duals: bool = False
    build_s: float = 0.0  # time spent building IPOPT's solver (counts as build time)


def _run(d: Dircon, x0: np.ndarray, g: dict, deadline: float | None, time_limit_s: float | None) -> _Run:
    """The spec's solver on ``d`` from ``x0`` (``g``: the guess, whose duals IPOPT may take)."""
    spec = d.spec
    if spec.solver == "ipopt":
        out = solve_exact(d.prog, d.casadi_rows, x0, spec.tolerance, spec.max_iterations, deadline,
                          duals=g.get("duals"))
        if out.timed_out or (deadline is not None and time.perf_counter() > deadline and not out.success):
            raise SolveTimeLimit(f"no solution within the time limit of {time_limit_s:g} s "
                                 f"({out.iterations} IPOPT iterations)")
        return _Run(out.x, out.success, out.status, out.cost, out.iterations, 0 if out.success else -1,
                    out.status == "Infeasible_Problem_Detected", out.duals, out.warm_duals, out.build_s)
    x, ok, result_name, cost, info = _solve_drake(d, x0, spec, deadline, time_limit_s)
    infeasible = info in (11, 12, 13, 14, 15, 16)  # SNOPT's infeasibility exits
    return _Run(x, ok, result_name, cost, d.evaluations.count, info, infeasible)


def _result(d: Dircon, spec: GaitSpec, x: np.ndarray, status: str, reason: str, solver: dict, warm_start: str,
            duals: dict | None) -> GaitResult:
    """The solution ``x`` of ``d`` (built for ``spec``) read out per knot, interval, touchdown and mode."""
    r, prog = d.robot, d.prog

    def X(v):
        v = np.asarray(v)
        if v.ndim == 0:
            return float(x[prog.FindDecisionVariableIndex(v.item())])
        return x[prog.FindDecisionVariableIndices(v.ravel())].reshape(v.shape)

    t = np.zeros(d.K)
    h = X(d.h)
    for k in range(1, d.K):
        t[k] = t[k - 1] + (0.0 if d.virtual[k] else h[d.mode_of[k - 1]])
    stance = [p.stance for p in d.plans]
    forces = np.array([_split(X(d.lam[k]), r.mg, stance[d.mode_of[k]]) for k in range(d.K)])
    forces_c = np.array([_split(X(d.lam_c[c]), r.mg, stance[d.mode_of[k0]]) for c, (k0, _) in enumerate(d.intervals)])
    impulses = np.array(
        [_split(X(d.Lam[i]), r.mg * IMPULSE_SCALE, stance[d.mode_of[k + 1]]) for i, k in enumerate(d.impacts)]
    )
    footholds = np.array([[X(d.xf[p.index]), p.tread_z] for p in d.plans])
    slacks = {f"mode{p.index}_riser{j}": float(X(d.slack[p.index][j])) for p in d.plans for j in range(len(p.rows))}
    return GaitResult(
        spec=spec,
        status=status,
        reason=reason,
        q_names=list(r.q_names),
        u_names=list(r.u_names),
        stance=stance,
        t=t,
        mode=d.mode_of.copy(),
        virtual=d.virtual.copy(),
        q=np.array([X(d.q[k]) for k in range(d.K)]),
        v=X(d.v),
        vdot=X(d.vd),
        u=X(d.u),
        forces=forces,
        interval_knot=np.array([k0 for k0, _ in d.intervals]),
        forces_c=forces_c,
        gamma_c=X(d.gam),
        impact_knot=np.array(d.impacts),
        impulses=impulses,
        footholds=footholds,
        stride=(float(X(d.stride)), float(d.dz)),
        solver=solver,
        slacks=slacks,
        warm_start=warm_start,
        duals=duals,
    )


def _solve_from(first: GaitSpec, spec: GaitSpec, warm_start: str, program: Dircon | None,
                time_limit_s: float | None) -> GaitResult:
    """Solve ``first`` from its default guess, then ``spec`` from that solution (one time limit)."""
    t0 = time.perf_counter()
    pre = solve(first, time_limit_s=time_limit_s)
    spent = time.perf_counter() - t0
    rest = None if time_limit_s is None else time_limit_s - spent
    if rest is not None and rest <= 0:
        raise SolveTimeLimit(f"no solution within the time limit of {time_limit_s:g} s (its stepping stone took it)")
    d = program if program is not None else Dircon(spec, robot())
    ok = pre.status == "solved"
    res = solve(spec, guess=guess_from_result(d, pre) if ok else default_guess(d), warm_start=warm_start,
                program=d, time_limit_s=rest)
    res.solver["time_s"] += pre.solver["time_s"]
    # what the guess came from: the stepping stone if it solved, else the kinematic guess
    res.solver["default_guess"] = {
        "stepping_stone": first.terrain.to_dict(), "status": pre.status, "used": ok,
        "time_s": pre.solver["time_s"], "iterations": pre.solver["iterations"], "cost": pre.solver["cost"]}
    return res


def _solve_drake(d: Dircon, x0: np.ndarray, spec: GaitSpec, deadline: float | None,
                 time_limit_s: float | None) -> tuple[np.ndarray, bool, str, float, int]:
    """SNOPT or Drake's IPOPT (limited-memory: Drake supplies no Hessian) on ``d.prog``:
    (x, success, result name, cost, solver info)."""
    if spec.solver == "snopt":
        solver, opts = SnoptSolver(), snopt_options(spec)
    else:
        solver, opts = IpoptSolver(), SolverOptions()
        sid = solver.solver_id()
        opts.SetOption(sid, "tol", spec.tolerance)
        opts.SetOption(sid, "max_iter", spec.max_iterations)
        opts.SetOption(sid, "hessian_approximation", "limited-memory")
    d.evaluations.deadline = deadline
    try:
        res = solver.Solve(d.prog, x0, opts)
    except RuntimeError:
        if not d.evaluations.expired:
            raise
    finally:
        d.evaluations.deadline = None
    if d.evaluations.expired:  # raised through SNOPT, or swallowed by a solver (IPOPT may)
        raise SolveTimeLimit(f"no solution within the time limit of {time_limit_s:g} s "
                             f"({d.evaluations.count} evaluations)")
    details = res.get_solver_details()
    info = int(getattr(details, "info", getattr(details, "status", -1)))
    return (res.get_x_val(), res.is_success(), res.get_solution_result().name, float(res.get_optimal_cost()), info)


def worst_violations(d: Dircon, x: np.ndarray, top: int = 3) -> str:
    """The most violated constraints at the solver's last point ``x``, by description and row."""
    worst = []
    for b in d.prog.GetAllConstraints():
        e = b.evaluator()
        val = d.prog.EvalBinding(b, x)
        viol = np.maximum(e.lower_bound() - val, 0) + np.maximum(val - e.upper_bound(), 0)
        if viol.size and viol.max() > 1e-6:
            i = int(np.argmax(viol))
            worst.append((float(viol[i]), f"{e.get_description() or type(e).__name__}[{i}]"))
    worst.sort(reverse=True)
    return "worst violations: " + (", ".join(f"{n}={v:.2g}" for v, n in worst[:top]) or "none")
