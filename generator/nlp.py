"""The Dircon program as one CasADi NLP, solved by IPOPT with the exact Hessian.

Drake's solvers see the program's nonlinear rows as black boxes with first derivatives
only: SNOPT builds a quasi-Newton Hessian, and Drake's IPOPT runs limited-memory.  The
rows are CasADi functions (``generator.transcription.RowBuilder``), so the Hessian of the
Lagrangian is available exactly; with it IPOPT solved the paper's cases from the
kinematic guess in 39-226 iterations, 4-21 s, to better optima than SNOPT's on stairs
(BENCHMARKS.md, "IPOPT with the exact Hessian").

The NLP is read off the Drake program (``Dircon.prog``), so both routes solve the same
problem: bounding boxes become IPOPT's variable bounds, linear rows, the CasADi rows and
the quadratic costs become ``g`` and ``f``, the program's variable scaling is applied
(IPOPT works on x / scale).  Every number that differs between gaits of the same
structure (the rows' parameters, the linear rows' coefficients, the costs' Q, b, c and
all bounds) is an input of the NLP, so one built solver (~10 s: CasADi differentiates
the Lagrangian twice) serves every gait of that structure in the process.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import casadi as ca
import numpy as np

# IPOPT settings beyond the tolerances (spec.tolerance): quiet, no banner.
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.mu_strategy": "adaptive",
}
# A warm start from a solved neighbour's primal and dual solution: keep the point where it
# is (bound pushes tiny) and start the barrier small.
WARM_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-5,
    "ipopt.warm_start_bound_push": 1e-8,
    "ipopt.warm_start_bound_frac": 1e-8,
    "ipopt.warm_start_slack_bound_push": 1e-8,
    "ipopt.warm_start_slack_bound_frac": 1e-8,
    "ipopt.warm_start_mult_bound_push": 1e-8,
}
_CACHE_SIZE = 8  # built solvers kept per process (one per program structure; a few hundred MB each)
_SOLVERS: OrderedDict = OrderedDict()
_VALUE: dict = {}
_BUILD_LOCK = threading.Lock()


@dataclass
class Outcome:
    """What a solve returned: the solution in the program's variable order and its verdict."""

    x: np.ndarray
    success: bool
    status: str  # IPOPT's return status, e.g. "Solve_Succeeded", "Infeasible_Problem_Detected"
    cost: float
    iterations: int
    build_s: float  # time spent building the solver in this call (0 when it was cached)
    timed_out: bool
    duals: dict | None = None  # {"key", "lam_x", "lam_g"}: multipliers for a neighbour's warm start
    warm_duals: bool = False  # this solve started from given multipliers


def _rows_of(f: ca.Function) -> tuple[ca.Function, str]:
    """The rows of ``f(z, p) -> (rows, d rows / d z)`` alone (their derivatives are CasADi's
    to take), and a digest of ``f`` that is the same in every process (its serialization)."""
    if f not in _VALUE:
        z, p = ca.SX.sym("z", f.size1_in(0)), ca.SX.sym("p", f.numel_in(1))
        rows = ca.Function(f.name() + "_rows", [z, p], [f(z, p)[0]])
        _VALUE[f] = (rows, hashlib.sha1(f.serialize().encode()).hexdigest())
    return _VALUE[f]


def _pattern(M: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    """The non-zero pattern of a coefficient matrix and its values in CasADi's order: a
    matrix of parameters with a dense pattern would make the Hessian (the costs' Q) and
    the Jacobian dense there, and IPOPT's factorizations slow."""
    S = ca.sparsify(ca.DM(np.atleast_2d(M)))
    return S.sparsity(), np.asarray(S.nonzeros(), dtype=float)


class Layout:
    """The program read off once: its structure (the cache key) and its numbers (the NLP's inputs)."""

    def __init__(self, prog, rows: list[tuple[ca.Function, np.ndarray]]):
        self.n = n = prog.num_vars()
        self.scale = np.ones(n)
        for i, s in prog.GetVariableScaling().items():
            self.scale[i] = s
        self.lbx, self.ubx = np.full(n, -np.inf), np.full(n, np.inf)
        for b in prog.bounding_box_constraints():
            idx = prog.FindDecisionVariableIndices(b.variables())
            e = b.evaluator()
            np.maximum.at(self.lbx, idx, e.lower_bound())
            np.minimum.at(self.ubx, idx, e.upper_bound())
        generic = list(prog.generic_constraints())
        if len(generic) != len(rows):
            raise ValueError(f"the program has {len(generic)} generic constraints but {len(rows)} CasADi rows")
        key, params, lbg, ubg = [n, self.scale.tobytes()], [], [], []
        self.generic = []
        for b, (f, par) in zip(generic, rows):
            idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
            if f.size1_in(0) != idx.size:
                raise ValueError(f"constraint {b.evaluator().get_description()!r}: {idx.size} variables, "
                                 f"its CasADi function takes {f.size1_in(0)}")
            self.generic.append((f, idx, len(par)))
            key.append(("g", _rows_of(f)[1], idx.tobytes()))
            params.append(np.asarray(par, dtype=float).ravel())
            lbg.append(b.evaluator().lower_bound())
            ubg.append(b.evaluator().upper_bound())
        self.linear = []
        for b in list(prog.linear_constraints()) + list(prog.linear_equality_constraints()):
            idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
            e = b.evaluator()
            sp, values = _pattern(e.GetDenseA())
            self.linear.append((idx, sp))
            key.append(("l", sp.serialize(), idx.tobytes()))
            params.append(values)
            lbg.append(e.lower_bound())
            ubg.append(e.upper_bound())
        self.costs = []
        for b in prog.quadratic_costs():
            idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
            e = b.evaluator()
            sp, values = _pattern(e.Q())
            self.costs.append((idx, sp))
            key.append(("q", sp.serialize(), idx.tobytes()))
            params += [values, e.b(), [e.c()]]
        n_costs = len(prog.GetAllCosts())
        if n_costs != len(self.costs):
            raise ValueError(f"the program has {n_costs} costs of which {len(self.costs)} quadratic: "
                             "only quadratic costs can be read off")
        n_cons = len(prog.GetAllConstraints())
        if n_cons != len(generic) + len(self.linear) + len(prog.bounding_box_constraints()):
            raise ValueError("the program has constraints other than bounding boxes, linear and CasADi rows")
        # The structure, the same in every process: programs with this key share a built
        # solver, and the multipliers of one fit another row for row.
        self.key = hashlib.sha1(repr(key).encode()).hexdigest()
        self.p = np.concatenate([np.asarray(v, dtype=float).ravel() for v in params]) if params else np.zeros(0)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)

    def expressions(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """(y, p, f, g): the scaled variables (x = scale * y), the parameters, cost and rows
        (the generic constraints in the program's order, then the linear ones)."""
        y = ca.SX.sym("y", self.n)
        x = y * ca.DM(self.scale)
        p = ca.SX.sym("p", self.p.size)
        at = 0

        def take(k: int):
            nonlocal at
            out = p[at:at + k]
            at += k
            return out

        g = []
        for f, idx, n_par in self.generic:
            g.append(_rows_of(f)[0](x[idx.tolist()], take(n_par)))
        for idx, sp in self.linear:
            g.append(ca.mtimes(ca.SX(sp, take(sp.nnz())), x[idx.tolist()]))
        cost = 0
        for idx, sp in self.costs:
            xi = x[idx.tolist()]
            Q, b, c = ca.SX(sp, take(sp.nnz())), take(idx.size), take(1)
            cost = cost + 0.5 * ca.bilin(Q, xi, xi) + ca.dot(b, xi) + c
        assert at == self.p.size
        return y, p, cost, ca.vertcat(*g)

    def build(self, tolerance: float, max_iterations: int, warm: bool = False) -> tuple[ca.Function, _Deadline]:
        """The IPOPT solver of this structure, taking the numbers as its parameter ``p``,
        and the iteration callback that stops it at a deadline.  ``warm``: IPOPT starts
        from the given multipliers too, its barrier small (``WARM_OPTIONS``)."""
        y, p, cost, g = self.expressions()
        stop = _Deadline(self.n, g.shape[0], self.p.size)
        opts = dict(IPOPT_OPTIONS, iteration_callback=stop)
        opts.update({"ipopt.tol": tolerance, "ipopt.constr_viol_tol": tolerance, "ipopt.max_iter": max_iterations})
        if warm:
            opts.update(WARM_OPTIONS)
        return ca.nlpsol("dircon", "ipopt", {"x": y, "p": p, "f": cost, "g": g}, opts), stop


class _Deadline(ca.Callback):
    """IPOPT's iteration callback: stops the solve once ``deadline`` (a ``time.perf_counter()``
    value) has passed, so the time limit holds inside the worker (IPOPT then returns
    "User_Requested_Stop")."""

    def __init__(self, nx: int, ng: int, n_par: int):
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": n_par, "lam_p": n_par, "f": 1}
        self.deadline: float | None = None
        self.expired = False
        self.construct("deadline", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg):
        self.expired = self.deadline is not None and time.perf_counter() > self.deadline
        return [1 if self.expired else 0]


def _in_own_thread(fn, *args):
    """``fn(*args)`` run in a thread of its own, and waited for.

    The build allocates and frees millions of small SX nodes and keeps some: in the main
    thread's malloc arena that left a heap on which Drake's simulation of a gait, later in
    the same worker, ran 2x slower (glibc's ``unlink_chunk`` and ``malloc_consolidate``,
    BENCHMARKS.md).  glibc gives another thread another arena, so the fragments stay there."""
    out: dict = {}

    def run():
        try:
            out["value"] = fn(*args)
        except BaseException as e:  # re-raised in the caller's thread
            out["error"] = e

    t = threading.Thread(target=run, name="ipopt-build", daemon=True)
    t.start()
    t.join()
    if "error" in out:
        raise out["error"]
    return out["value"]


def _solver(lay: Layout, tolerance: float, max_iterations: int, warm: bool) -> tuple[ca.Function, _Deadline]:
    """The built solver of ``lay``'s structure, built on a miss.  One build at a time per process
    (``_BUILD_LOCK``), so two threads never build one structure twice (a server's warm-up and
    a polish); a built solver is used by one solve at a time."""
    key = (lay.key, tolerance, max_iterations, warm)
    with _BUILD_LOCK:
        entry = _SOLVERS.get(key)
        if entry is None:
            entry = _in_own_thread(lay.build, tolerance, max_iterations, warm)
            _SOLVERS[key] = entry
            while len(_SOLVERS) > _CACHE_SIZE:
                _SOLVERS.popitem(last=False)
        else:
            _SOLVERS.move_to_end(key)
    return entry


def prebuild(prog, rows: list[tuple[ca.Function, np.ndarray]], tolerance: float, max_iterations: int,
             duals_key: str | None = None) -> float:
    """Build (and cache) the solver of ``prog``'s structure without solving: the one a solve
    from multipliers of layout ``duals_key`` uses when that is this structure's key
    (``WARM_OPTIONS``), else the one a solve without them uses; the seconds it took (about 0
    when it was built already)."""
    t0 = time.perf_counter()
    lay = Layout(prog, rows)
    _solver(lay, tolerance, max_iterations, duals_key is not None and duals_key == lay.key)
    return time.perf_counter() - t0


def solve_exact(prog, rows: list[tuple[ca.Function, np.ndarray]], x0: np.ndarray, tolerance: float,
                max_iterations: int, deadline: float | None = None, duals: dict | None = None) -> Outcome:
    """Solve ``prog`` (whose generic constraints are the CasADi ``rows``, in order) from ``x0``.

    ``deadline``: a ``time.perf_counter()`` value past which IPOPT is stopped (checked
    once per iteration; the build of a new solver counts against it too).
    ``duals``: a solved neighbour's ``Outcome.duals``; used (a warm start of the primal
    and dual point) when its program has this one's structure, else ignored."""
    t0 = time.perf_counter()
    lay = Layout(prog, rows)
    warm = duals is not None and duals.get("key") == lay.key
    solver, stop = _solver(lay, tolerance, max_iterations, warm)
    build_s = time.perf_counter() - t0
    s = lay.scale
    args = dict(x0=np.asarray(x0, dtype=float) / s, p=lay.p, lbx=lay.lbx / s, ubx=lay.ubx / s, lbg=lay.lbg, ubg=lay.ubg)
    if warm:
        args.update(lam_x0=duals["lam_x"], lam_g0=duals["lam_g"])
    stop.deadline, stop.expired = deadline, False
    try:
        sol = solver(**args)
    finally:
        stop.deadline = None
    st = solver.stats()
    return Outcome(
        x=np.asarray(sol["x"]).ravel() * s,
        success=bool(st["success"]),
        status=str(st["return_status"]),
        cost=float(sol["f"]),
        iterations=int(st.get("iter_count", 0)),
        build_s=build_s,
        timed_out=stop.expired,
        duals={"key": lay.key, "lam_x": np.asarray(sol["lam_x"]).ravel(),
               "lam_g": np.asarray(sol["lam_g"]).ravel()},
        warm_duals=warm,
    )
