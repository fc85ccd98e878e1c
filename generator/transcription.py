"""Hybrid DIRCON as one MathematicalProgram: modes, virtual knots, constraints, costs.

The program (METHOD.md) for the LSP-RSP-LSP sequence of a ``GaitSpec``:

* per knot k: q, v, vdot, u and the stance force rows lambda (scaled by m g); the
  dynamics hold implicitly, ``M vdot + C = B u + J^T lambda``, with
  ``phi(q) = foothold``, ``J v = 0`` and ``J vdot + Jdot v = 0``;
* per interval: Hermite-Simpson collocation with the collocation force lambda_c and
  DIRCON's velocity slack gamma (``qdot_c = v_c + J^T gamma``);
* per touchdown: the virtual knot shares q with the last knot of the mode before and
  carries v_post; ``M (v_post - v_pre) = J_new^T Lambda``, ``J_new v_post = 0``;
* per mode: a time step h, the stance foot's foothold x (in its safe tread, eq. 8),
  the slacks of the swing-foot constraints (eqs. 10-13);
* friction cones (linear), torque, joint and speed limits (also at collocation
  points, where the restored trajectory would otherwise overshoot), the gait-shaping
  limits of ``spec.limits``, the wide boxes of ``spec.bounds`` and periodicity (end =
  start shifted by the stride).

Nonlinear rows are CasADi functions (exact Jacobians) wrapped as Drake constraints,
one per knot and one per interval; linear rows and quadratic costs are Drake's own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from gaitlib.generator.clearance import dense_riser_rows
from gaitlib.generator.robot import Robot
from gaitlib.generator.spec import GaitSpec
from gaitlib.generator.terrain import Riser
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram

COMPLEMENTARITY_SCALE = 100.0  # 1/m^2
IMPULSE_SCALE = 0.05  # s: impulses are decision variables in units of m g x this
N_ROWS = 3  # stance rows per foot: toe x, toe z, heel z
VARIABLE_SCALING = True  # Drake variable scaling of vdot, u, h, v (see Dircon._scaling)


def stance_sequence() -> list[str]:
    return ["left", "right", "left"]


@dataclass
class SwingRow:
    """One riser's slacked complementarity constraint for the swing foot of a mode."""

    riser: Riser
    up: bool
    s_lo: float
    s_hi: float
    s_target: float | None  # slack induction target (K_high term), or None
    liftoff: bool = False  # the riser stepped down right after lift-off
    landing: bool = False  # the riser stepped up right before touchdown


@dataclass
class ModePlan:
    """What a mode needs to know about its terrain."""

    index: int
    stance: str
    swing: str
    knots: int
    tread_z: float
    safe: tuple[float, float]  # foothold interval of the stance foot centre
    z_low: float  # lowest terrain the swing foot can meet (simple lower bound)
    z_apex: float  # higher of the tread under mid-swing (stance) and the landing tread
    x_span: tuple[float, float] | None = None  # the swing foot stays over [lift-off tread start, landing tread end]
    rows: list[SwingRow] = field(default_factory=list)


def plan_modes(spec: GaitSpec, robot: Robot) -> list[ModePlan]:
    """Tread, foothold interval and swing-foot constraint parameters for every mode."""
    foot = robot.foot_geometry["length"]
    terrain = spec.terrain
    terrain.validate_foot(foot)
    lim = spec.limits
    plans = []
    for m, (stance, n) in enumerate(zip(stance_sequence(), spec.knots)):
        swing = "right" if stance == "left" else "left"
        tread = terrain.tread(m)
        before, after = terrain.tread(m - 1), terrain.tread(m + 1)
        lo, hi = tread.safe_interval(foot)
        if hi - lo > 2 * lim.foothold_margin:
            lo, hi = lo + lim.foothold_margin, hi - lim.foothold_margin
        plan = ModePlan(
            index=m,
            stance=stance,
            swing=swing,
            knots=n,
            tread_z=tread.z,
            safe=(lo, hi),
            z_low=min(before.z, tread.z, after.z),
            z_apex=max(tread.z, after.z),  # mid-swing is over the stance tread, heading for the next
        )
        if terrain.risers_around(m):  # stairs: do not overshoot past the treads it moves between
            plan.x_span = (before.x0, after.x1)
        for r in terrain.risers_around(m):
            w = r.width_low
            if r.up:  # eq. 10: rise above d* once past e1 - s0, s0 in [c w, w)
                target = r.x == tread.x1
                if target:
                    plan.rows.append(SwingRow(r, True, lim.slack_c * w, spec.bounds.landing_slack_max * w, lim.slack_c * w,
                                              landing=True))
                else:  # the riser the foot crosses right after lift-off: above d* from edge_lead
                    # before its edge on.  With a lead of 0 the product vanishes at the riser's x
                    # whatever the height, and the toe rode up the riser's face (BENCHMARKS.md).
                    # Rows hold at knots and midpoints from the second knot after lift-off, so
                    # a path between them may still cut the corner: the check then fails the gait.
                    s_hi = lim.slack_c * w
                    plan.rows.append(SwingRow(r, True, min(lim.edge_lead, s_hi), s_hi, None))
            else:  # eqs. 11-13: stay above d* until past b0 + s, then go below
                plan.rows.append(SwingRow(r, False, lim.slack_c * foot / 2, w - foot / 2, None,
                                          liftoff=r.x == tread.x0))
        plans.append(plan)
    return plans


# --------------------------------------------------------------------------- CasADi rows
# The CasADi functions depend on a mode's terrain numbers only through a parameter vector
# (``ModePlan`` -> ``_plan_params``), so one function per structure serves every gait a
# process solves: building them (symbolic Jacobians) cost ~1 s per program otherwise.
_FUNCTIONS: dict = {}


def _plan_params(plan: ModePlan, lim) -> np.ndarray:
    """The numbers of a mode the rows take as parameters: tread z, lowest tread, apex tread,
    the foot's x span, and per riser row its edge x and safe height d*."""
    span = plan.x_span if plan.x_span is not None else (0.0, 0.0)
    rows = [v for row in plan.rows
            for v in (row.riser.x, row.riser.z_top + (lim.edge_margin if row.up else lim.edge_margin_down))]
    return np.array([plan.tread_z, plan.z_low, plan.z_apex, span[0], span[1], *rows], dtype=float)


def _plan_shape(plan: ModePlan) -> tuple:
    """What the rows of a mode look like (the cache key part that is not a parameter)."""
    return (plan.stance, plan.swing, tuple(row.up for row in plan.rows), plan.x_span is not None,
            tuple(row.liftoff for row in plan.rows), tuple(row.landing for row in plan.rows))


class RowBuilder:
    """The CasADi functions of the knot, interval and impact constraints, cached per process.

    Each function is ``f(z, p) -> (rows, d rows / d z)`` for a binding's variables ``z``
    and the mode's parameters ``p`` (``_plan_params``); the cache is keyed by the robot,
    the limits of the spec and the shape of the rows.
    """

    def __init__(self, robot: Robot, spec: GaitSpec):
        self.r = robot
        self.spec = spec
        self.lim = spec.limits
        base = _FUNCTIONS.get(("robot", id(robot)))
        if base is None:
            nq = robot.nq
            q = ca.SX.sym("q", nq)
            stance_fun, swing_fun = {}, {}
            for side in ("left", "right"):
                rows = robot.stance_rows(side, q)
                stance_fun[side] = ca.Function(f"stance_{side}", [q], [rows, ca.jacobian(rows, q)])
                toe, heel = (robot.point_expr(f, q) for f in robot.contact_frames[side])
                swing_fun[side] = ca.Function(f"swing_{side}", [q], [ca.vertcat(toe, heel)])
            base = (robot, stance_fun, swing_fun)  # the robot is kept so its id is not reused
            _FUNCTIONS[("robot", id(robot))] = base
        _, self.stance_fun, self.swing_fun = base
        self.id_fun = robot.f_inverse_dynamics
        self.B = ca.DM(robot.B)
        self.mg = robot.mg
        self.half_foot = robot.foot_geometry["length"] / 2

    def _cached(self, key: tuple, make):
        key = (id(self.r), self.lim) + key
        if key not in _FUNCTIONS:
            _FUNCTIONS[key] = make()
        return _FUNCTIONS[key]

    def _dyn(self, side, q, v, vd, u, lam):
        _, J = self.stance_fun[side](q)
        return (self.id_fun(q, v, vd) - ca.mtimes(self.B, u) - ca.mtimes(J.T, lam) * self.mg) / self.mg

    @staticmethod
    def _params(shape: tuple):
        """The parameter symbol of a mode of this shape (layout of ``_plan_params``)."""
        return ca.SX.sym("p", 5 + 2 * len(shape[2]))

    @staticmethod
    def _unpack(p, shape: tuple):
        """tread z, lowest tread, apex tread, x span, [(edge x, d*) per riser row]."""
        rows = [(p[5 + 2 * j], p[6 + 2 * j]) for j in range(len(shape[2]))]
        return p[0], p[1], p[2], (p[3], p[4]), rows

    def _swing_rows(self, shape: tuple, p, q, slacks, interior: bool, apex: bool, clear: bool = False,
                    lifting: bool = False, landing: bool = False):
        """Rows >= 0 on the swing foot's toe and heel.

        ``interior``: not a lift-off or touch-down knot (complementarity rows apply);
        ``clear``: at least two knots from both (the swing clearance applies);
        ``apex``: the mid-swing knot (apex clearance applies);
        ``lifting``: the first knot after lift-off, or the interval that follows it: the
        row of a riser stepped down right after lift-off asks for the top of the tread the
        foot has just left, not d* above it (``SwingRow.liftoff``);
        ``landing``: the last knot before touchdown: the row of the riser stepped up right
        before it asks for the landing tread + ``limits.landing_margin`` instead of d*
        (``SwingRow.landing``; the same row by default).
        """
        lim = self.lim
        _, z_low, z_apex, span, rows = self._unpack(p, shape)
        ups, has_span, liftoffs, landings = shape[2], shape[3], shape[4], shape[5]
        pts = self.swing_fun[shape[1]](q)
        out = []
        for i in range(2):
            x, z = pts[2 * i], pts[2 * i + 1]
            out.append(z - z_low - (lim.swing_clearance if clear else 0.0))
            if interior:
                for j, ((e, dstar), up, liftoff, lands) in enumerate(zip(rows, ups, liftoffs, landings)):
                    s = slacks[j]
                    if lifting and liftoff and not up:
                        # The foot leaves this tread at rest: d* one knot later asked for
                        # accelerations of up to 10 g (fast stairs down were infeasible).
                        dstar = dstar - lim.edge_margin_down
                    if landing and lands and up:  # (knot() passes landing only with its own margin)
                        # The foot lands on this tread: d* one knot before touchdown means a
                        # drop of the edge margin in one interval and an impact (BENCHMARKS.md).
                        dstar = dstar - (lim.edge_margin - lim.landing_margin)
                    # Products of two lengths (~1e-3 m^2): scaled to ~1 (dm^2) for SNOPT.
                    if up:
                        out.append(COMPLEMENTARITY_SCALE * (x - e + s) * (z - dstar))
                    else:
                        out.append(-COMPLEMENTARITY_SCALE * (x - (e + s)) * (z - dstar))
            if apex:
                out.append(z - (z_apex + lim.apex_clearance))
            if has_span:
                out += [x - span[0], span[1] - x]
        return out

    def knot(self, plan: ModePlan, virtual: bool, interior: bool, apex: bool, clear: bool,
             lifting: bool = False, landing: bool = False, periodic_end: bool = False):
        """(f, lb, ub, p): f(z, p) for z = [q, v, vd, u, lam, foothold_x, slacks].

        ``periodic_end``: the last knot of a periodic gait, whose stance point position and
        velocity rows are implied by the first knot's and the periodicity rows (dropped:
        IPOPT's factorizations need a full-rank Jacobian)."""
        shape = _plan_shape(plan)
        landing = landing and self.lim.landing_margin != self.lim.edge_margin  # else the same rows
        f, lb, ub = self._cached(("knot", shape, virtual, interior, apex, clear, lifting, landing, periodic_end),
                                 lambda: self._knot(shape, virtual, interior, apex, clear, lifting, landing,
                                                    periodic_end))
        return f, lb.copy(), ub.copy(), _plan_params(plan, self.lim)

    def _knot(self, shape, virtual, interior, apex, clear, lifting=False, landing=False, periodic_end=False):
        r = self.r
        nq, nu, ns = r.nq, r.nu, len(shape[2])
        stance = shape[0]
        q, v, vd = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("vd", nq)
        u, lam, xf, s = ca.SX.sym("u", nu), ca.SX.sym("lam", N_ROWS), ca.SX.sym("xf"), ca.SX.sym("s", ns)
        p = self._params(shape)
        tread_z = self._unpack(p, shape)[0]
        rows_eq = [self._dyn(stance, q, v, vd, u, lam)]
        phi, J = self.stance_fun[stance](q)
        if not periodic_end:
            rows_eq.append(phi - ca.vertcat(xf + self.half_foot, tread_z, tread_z))
        if not (virtual or periodic_end):  # at a virtual knot J v_post = 0 is part of the impact map
            rows_eq.append(ca.mtimes(J, v))
        Jv = ca.mtimes(J, v)
        rows_eq.append(ca.mtimes(J, vd) + ca.jtimes(Jv, q, v))
        eq = ca.vertcat(*rows_eq)
        ineq = ca.vertcat(*self._swing_rows(shape, p, q, s, interior, apex, clear, lifting, landing))
        z = ca.vertcat(q, v, vd, u, lam, xf, s)
        g = ca.vertcat(eq, ineq)
        f = ca.Function("knot", [z, p], [g, ca.densify(ca.jacobian(g, z))])
        lb = np.r_[np.zeros(eq.shape[0]), np.zeros(ineq.shape[0])]
        ub = np.r_[np.zeros(eq.shape[0]), np.full(ineq.shape[0], np.inf)]
        return f, lb, ub

    def interval(self, plan: ModePlan, interior: bool, clear: bool, lifting: bool = False):
        """(f, lb, ub, p): f(z, p) for z = [q0, v0, vd0, q1, v1, vd1, u0, u1, lam_c, gamma, h, slacks]."""
        shape = _plan_shape(plan)
        f, lb, ub = self._cached(("interval", shape, interior, clear, lifting),
                                 lambda: self._interval(shape, interior, clear, lifting))
        return f, lb.copy(), ub.copy(), _plan_params(plan, self.lim)

    def _interval(self, shape, interior, clear, lifting=False):
        r, lim = self.r, self.lim
        nq, nu, ns = r.nq, r.nu, len(shape[2])
        q0, v0, a0 = (ca.SX.sym(n, nq) for n in ("q0", "v0", "a0"))
        q1, v1, a1 = (ca.SX.sym(n, nq) for n in ("q1", "v1", "a1"))
        u0, u1 = ca.SX.sym("u0", nu), ca.SX.sym("u1", nu)
        lam, gam, h, s = ca.SX.sym("lam", N_ROWS), ca.SX.sym("gam", N_ROWS), ca.SX.sym("h"), ca.SX.sym("s", ns)
        p = self._params(shape)
        # Hermite-Simpson (eq. 4) on x = (q, v), xdot = (v, vdot).
        qc = (q0 + q1) / 2 + h / 8 * (v0 - v1)
        vc = (v0 + v1) / 2 + h / 8 * (a0 - a1)
        qdc = 3 / (2 * h) * (q1 - q0) - (v0 + v1) / 4
        adc = 3 / (2 * h) * (v1 - v0) - (a0 + a1) / 4
        uc = (u0 + u1) / 2
        _, J = self.stance_fun[shape[0]](qc)
        eq = ca.vertcat(qdc - vc - ca.mtimes(J.T, gam), self._dyn(shape[0], qc, vc, adc, uc, lam))
        joints = list(range(3, nq))
        vmax = r.v_max[joints] * lim.speed_margin
        box = ca.vertcat(vc[joints], qc[joints], qc[2])
        qlo, qhi = _q_bounds(r, lim)
        box_lb = np.r_[-vmax, qlo[joints], -lim.pitch_band]
        box_ub = np.r_[vmax, qhi[joints], lim.pitch_band]
        ineq = ca.vertcat(*self._swing_rows(shape, p, qc, s, interior, apex=False, clear=clear, lifting=lifting),
                          *dense_riser_rows(self, shape, p, q0, v0, q1, v1, h, s, interior, COMPLEMENTARITY_SCALE))
        z = ca.vertcat(q0, v0, a0, q1, v1, a1, u0, u1, lam, gam, h, s)
        g = ca.vertcat(eq, box, ineq)
        f = ca.Function("interval", [z, p], [g, ca.densify(ca.jacobian(g, z))])
        lb = np.r_[np.zeros(eq.shape[0]), box_lb, np.zeros(ineq.shape[0])]
        ub = np.r_[np.zeros(eq.shape[0]), box_ub, np.full(ineq.shape[0], np.inf)]
        return f, lb, ub

    def impact(self, new_stance: str):
        """(f, lb, ub, p): f(z, p) for z = [q, v_pre, v_post, Lambda] (p empty):
        M (v_post - v_pre) = J^T Lambda, J v_post = 0."""
        f, lb, ub = self._cached(("impact", new_stance), lambda: self._impact(new_stance))
        return f, lb.copy(), ub.copy(), np.zeros(0)

    def _impact(self, new_stance: str):
        nq = self.r.nq
        q, vm, vp, L = ca.SX.sym("q", nq), ca.SX.sym("vm", nq), ca.SX.sym("vp", nq), ca.SX.sym("L", N_ROWS)
        _, J = self.stance_fun[new_stance](q)
        M = self.r.f_mass_matrix(q)
        scale = self.mg * IMPULSE_SCALE
        g = ca.vertcat((ca.mtimes(M, vp - vm) - ca.mtimes(J.T, L) * scale) / scale, ca.mtimes(J, vp))
        z = ca.vertcat(q, vm, vp, L)
        p = ca.SX.sym("p", 0)
        f = ca.Function("impact", [z, p], [g, ca.densify(ca.jacobian(g, z))])
        n = g.shape[0]
        return f, np.zeros(n), np.zeros(n)


def _q_bounds(robot: Robot, lim) -> tuple[np.ndarray, np.ndarray]:
    """Joint bounds at knots and midpoints: the model's limits shrunk by ``position_margin``
    (the restored cubic overshoots a bound held only there by ~3 mrad), knees >= knee_min."""
    lo, hi = robot.q_lower.copy(), robot.q_upper.copy()
    joints = np.arange(3, robot.nq)
    lo[joints] += lim.position_margin
    hi[joints] -= lim.position_margin
    for side in ("left", "right"):
        i = robot.q_index(f"{side}_knee")
        lo[i] = max(lo[i], lim.knee_min)
    return lo, hi


class SolveTimeLimit(RuntimeError):
    """A solve ran past its time limit (raised from SNOPT's callback, which ends the solve)."""


class Evaluations:
    """Counts SNOPT's function-and-gradient evaluations and ends a solve past ``deadline``.

    Drake's SNOPT interface stops SNOPT and re-raises when a callback raises, so the
    limit holds inside the worker: no process has to be killed for a slow attempt.
    """

    def __init__(self) -> None:
        self.count = 0
        self.deadline: float | None = None  # time.perf_counter() value
        self.expired = False

    def reset(self) -> None:
        """Before a solve: count from zero, no deadline, not expired."""
        self.count, self.deadline, self.expired = 0, None, False

    def tick(self) -> None:
        self.count += 1
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.expired = True
            raise SolveTimeLimit(f"time limit reached after {self.count} evaluations")


def wrap(f: ca.Function, params: np.ndarray, counter: Evaluations | None = None):
    """A Drake constraint evaluator from a CasADi function ``f(z, params)`` returning
    (value, d value / d z), with this binding's parameters fixed.

    The function runs through CasADi's buffer interface (inputs and outputs are numpy
    arrays it reads and writes in place), which costs about a microsecond per call
    against ~40 us for a call through DM objects and their conversion.
    ``counter`` (if given) counts gradient evaluations, one per SNOPT function call when
    attached to a single binding, and enforces its deadline.
    """
    if not (f.sparsity_out(0).is_dense() and f.sparsity_out(1).is_dense()):
        raise ValueError(f"CasADi function {f.name()!r}: its outputs must be dense (ca.densify)")
    n_in, n_out = f.size1_in(0), f.size1_out(0)
    z_buf = np.zeros(n_in)
    p_buf = np.array(params, dtype=float).ravel().copy()
    if p_buf.size != f.numel_in(1):
        raise ValueError(f"CasADi function {f.name()!r} takes {f.numel_in(1)} parameters, got {p_buf.size}")
    g_buf = np.zeros(n_out)
    jt_buf = np.zeros((n_in, n_out))  # CasADi writes the dense Jacobian column-major: this is J^T
    buf, call = f.buffer()
    buf.set_arg(0, memoryview(z_buf))
    if p_buf.size:
        buf.set_arg(1, memoryview(p_buf))
    buf.set_res(0, memoryview(g_buf))
    buf.set_res(1, memoryview(jt_buf))

    def evaluate(z):
        if z.dtype == object:
            if counter is not None:
                counter.tick()
            z_buf[:] = ExtractValue(z).ravel()
            call()
            return InitializeAutoDiff(g_buf.copy(), jt_buf.T @ ExtractGradient(z))
        z_buf[:] = np.asarray(z, dtype=float).ravel()
        call()
        return g_buf.copy()

    evaluate.casadi_buffer = (f, buf, p_buf)  # the buffer and its function must outlive every call
    return evaluate


# --------------------------------------------------------------------------- the program
@dataclass
class Dircon:
    """The decision variables and the program of one gait; ``build`` fills them."""

    spec: GaitSpec
    robot: Robot
    prog: MathematicalProgram = field(init=False)

    def __post_init__(self) -> None:
        t0 = time.perf_counter()
        self.plans = plan_modes(self.spec, self.robot)
        self.rows = RowBuilder(self.robot, self.spec)
        self._build()
        self.build_s = time.perf_counter() - t0
        # set by generator.solve.solve: a program that solved is not solved again; one whose solve
        # failed or timed out may be solved again from another guess (its build time counted once)
        self.solved = False
        self.solves = 0  # solves started on it

    # -- the program, group by group (the order of the rows is the order of these calls)
    def _build(self) -> None:
        self.prog = MathematicalProgram()
        self._variables()
        self._knot_bounds()
        self._contact_bounds()
        pinned = self._timing()
        self._footholds(pinned)
        self._periodicity()
        self._slack_bounds()
        if VARIABLE_SCALING:
            self._scaling()
        self.bindings = []
        self.casadi_rows = []  # (f, params) of each binding, in order: generator.nlp reads them
        self.evaluations = Evaluations()
        self._knot_rows()
        self._interval_rows()
        self._impact_rows()
        self._costs()

    def _variables(self) -> None:
        """The decision variables, mode by mode: knots (a virtual knot shares q with the
        knot before), intervals, per-mode h, foothold and slacks, impulses, the stride."""
        prog, nq, nu = self.prog, self.robot.nq, self.robot.nu
        K = sum(p.knots for p in self.plans)
        self.K = K
        self.mode_of = np.concatenate([[p.index] * p.knots for p in self.plans])
        self.first = np.cumsum([0] + [p.knots for p in self.plans])[:-1]
        self.virtual = np.zeros(K, dtype=bool)
        self.virtual[self.first[1:]] = True
        q = []
        for k in range(K):
            q.append(q[k - 1] if self.virtual[k] else prog.NewContinuousVariables(nq, f"q{k}"))
        self.q = np.array(q)
        self.v = np.array([prog.NewContinuousVariables(nq, f"v{k}") for k in range(K)])
        self.vd = np.array([prog.NewContinuousVariables(nq, f"vd{k}") for k in range(K)])
        self.u = np.array([prog.NewContinuousVariables(nu, f"u{k}") for k in range(K)])
        self.lam = np.array([prog.NewContinuousVariables(N_ROWS, f"lam{k}") for k in range(K)])
        self.intervals = [(k, k + 1) for k in range(K - 1) if self.mode_of[k] == self.mode_of[k + 1]]
        C = len(self.intervals)
        self.lam_c = np.array([prog.NewContinuousVariables(N_ROWS, f"lamc{c}") for c in range(C)])
        self.gam = np.array([prog.NewContinuousVariables(N_ROWS, f"gam{c}") for c in range(C)])
        self.h = prog.NewContinuousVariables(len(self.plans), "h")
        self.xf = prog.NewContinuousVariables(len(self.plans), "xf")
        self.slack = [prog.NewContinuousVariables(len(p.rows), f"s{p.index}") for p in self.plans]
        self.impacts = [self.first[m] - 1 for m in range(1, len(self.plans))]
        self.Lam = np.array([prog.NewContinuousVariables(N_ROWS, f"Lam{i}") for i in range(len(self.impacts))])
        self.stride = prog.NewContinuousVariables(1, "stride")[0]

    def _knot_bounds(self) -> None:
        """Configuration, velocity, acceleration and input boxes at every knot."""
        r, lim, b, prog = self.robot, self.spec.limits, self.spec.bounds, self.prog
        joints = np.arange(3, r.nq)
        qlo, qhi = _q_bounds(r, lim)
        qlo[2], qhi[2] = -lim.pitch_band, lim.pitch_band
        vmax = np.where(np.isfinite(r.v_max), r.v_max * lim.speed_margin, b.joint_speed)
        umax = r.u_max * lim.torque_margin
        for k in range(self.K):
            if not self.virtual[k]:
                prog.AddBoundingBoxConstraint(qlo[2:], qhi[2:], self.q[k, 2:])
                prog.AddBoundingBoxConstraint(b.base_z_min, b.base_z_max, self.q[k, 1])
            prog.AddBoundingBoxConstraint(-vmax[joints], vmax[joints], self.v[k, joints])
            prog.AddBoundingBoxConstraint(-b.base_speed, b.base_speed, self.v[k, :3])
            prog.AddBoundingBoxConstraint(-b.acceleration, b.acceleration, self.vd[k])
            prog.AddBoundingBoxConstraint(-umax, umax, self.u[k])

    def _contact_bounds(self) -> None:
        """Friction cones and normal force bounds of the stance, collocation and impact
        forces; DIRCON's velocity slack."""
        lim, b = self.spec.limits, self.spec.bounds
        for lam in list(self.lam) + list(self.lam_c):
            self._friction(lam, lim.force_max)
        for L in self.Lam:
            self._friction(L, lim.force_max * b.impulse_max)
        self.prog.AddBoundingBoxConstraint(-b.velocity_slack, b.velocity_slack, self.gam.ravel())

    def _timing(self) -> bool:
        """Time steps, durations (T0 + T2 = T1, total in spec.duration) and speed; True when
        the duration is pinned to stride / speed (level stairs at an equal speed)."""
        spec, b, prog = self.spec, self.spec.bounds, self.prog
        n = np.array([p.knots - 1 for p in self.plans], dtype=float)
        prog.AddBoundingBoxConstraint(b.h_min, b.h_max, self.h)
        prog.AddLinearEqualityConstraint(np.array([[n[0], -n[1], n[2]]]), [0.0], self.h)
        period = spec.terrain.period()
        t_lo, t_hi = spec.duration
        # Level stairs are flat ground whose stride is two treads: they are stated exactly as
        # flat ground is (first foothold pinned, equal steps), with the duration fixed to
        # stride / speed and the stride following from the speed row.  With the stride fixed
        # instead, SNOPT (Scale option 1) took other paths to optima of 12-35x the cost at the
        # torque limits (BENCHMARKS.md).
        pinned = False
        if self._level() and spec.speed_mode == "equal":
            t_stride = 2 * period[0] / spec.speed
            if t_lo <= t_stride <= t_hi:
                t_lo = t_hi = t_stride
                pinned = True
        prog.AddLinearConstraint(n.reshape(1, -1), [t_lo], [t_hi], self.h)
        # Speed: stride = speed x T (equal) or >= (min).
        a = np.r_[1.0, -spec.speed * n].reshape(1, -1)
        hi = 0.0 if spec.speed_mode == "equal" else np.inf
        prog.AddLinearConstraint(a, [0.0], [hi], np.r_[self.stride, self.h])
        return pinned

    def _level(self) -> bool:
        return bool(getattr(self.spec.terrain, "level", False))

    def _footholds(self, pinned: bool) -> None:
        """Footholds in their safe treads (or pinned, equal steps on flat ground) and the
        stride; ``self.dz`` is the rise of one stride."""
        b, prog = self.spec.bounds, self.prog
        period = self.spec.terrain.period()
        level = self._level()
        dz = 0.0
        if period is None or level:  # first foothold pinned (level stairs: tread 0's centre), equal steps
            prog.AddBoundingBoxConstraint(0.0, 0.0, self.xf[0])
            prog.AddLinearEqualityConstraint(np.array([[1.0, -2.0, 1.0]]), [0.0], self.xf)
            if period is None or pinned:  # the stride follows from the duration and the speed
                prog.AddBoundingBoxConstraint(b.stride_min, b.stride_max, self.stride)
            else:
                prog.AddBoundingBoxConstraint(2 * period[0], 2 * period[0], self.stride)
        else:
            prog.AddBoundingBoxConstraint(2 * period[0], 2 * period[0], self.stride)
            dz = 2 * period[1]
            for p in self.plans:
                prog.AddBoundingBoxConstraint(p.safe[0], p.safe[1], self.xf[p.index])
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -1.0]]), [0.0], [self.xf[2], self.xf[0], self.stride])
        self.dz = dz

    def _periodicity(self) -> None:
        """End = start shifted by the stride (x) and the stride's rise (z); v and u repeat."""
        prog, nq, nu = self.prog, self.robot.nq, self.robot.nu
        qs, qe = self.q[0], self.q[-1]
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -1.0]]), [0.0], [qe[0], qs[0], self.stride])
        A = np.hstack([np.eye(nq - 1), -np.eye(nq - 1)])
        prog.AddLinearEqualityConstraint(A, np.r_[self.dz, np.zeros(nq - 2)], np.r_[qe[1:], qs[1:]])
        A = np.hstack([np.eye(nq), -np.eye(nq)])
        prog.AddLinearEqualityConstraint(A, np.zeros(nq), np.r_[self.v[-1], self.v[0]])
        A = np.hstack([np.eye(nu), -np.eye(nu)])
        prog.AddLinearEqualityConstraint(A, np.zeros(nu), np.r_[self.u[-1], self.u[0]])

    def _slack_bounds(self) -> None:
        """The slack of each terrain row of the swing foot in its interval (``SwingRow``)."""
        for p, s in zip(self.plans, self.slack):
            for j, row in enumerate(p.rows):
                self.prog.AddBoundingBoxConstraint(row.s_lo, row.s_hi, s[j])

    def _scaling(self) -> None:
        """Variable scaling (SNOPT works on x / scale): typical magnitudes of each group."""
        for var, sc in ((self.vd, 20.0), (self.u, 20.0), (self.h, 0.03), (self.v, 2.0)):
            for x in np.asarray(var).ravel():
                self.prog.SetVariableScaling(x, sc)

    def _add_rows(self, f, lb, ub, par, z, description: str, counter: Evaluations | None = None) -> None:
        self.bindings.append(self.prog.AddConstraint(wrap(f, par, counter), lb, ub, z, description=description))
        self.casadi_rows.append((f, par))

    def _knot_rows(self) -> None:
        """Per knot: the dynamics, the stance contact (position, velocity, acceleration) and
        the swing foot's terrain rows (``RowBuilder.knot``)."""
        swing_knots = self._swing_interior()
        for k in range(self.K):
            p = self.plans[self.mode_of[k]]
            interior, apex, clear, lifting, landing = swing_knots[k]
            # SNOPT keeps the redundant rows of the last knot: its paths were measured with them
            end = k == self.K - 1 and self.spec.solver == "ipopt"
            f, lb, ub, par = self.rows.knot(p, bool(self.virtual[k]), interior, apex, clear, lifting, landing, end)
            z = np.r_[self.q[k], self.v[k], self.vd[k], self.u[k], self.lam[k], self.xf[p.index], self.slack[p.index]]
            self._add_rows(f, lb, ub, par, z, f"knot{k}", self.evaluations if k == 0 else None)

    def _interval_rows(self) -> None:
        """Per interval: Hermite-Simpson collocation, the dynamics at the midpoint, its
        boxes and the swing foot's terrain rows (``RowBuilder.interval``)."""
        swing_knots = self._swing_interior()
        for c, (k0, k1) in enumerate(self.intervals):
            p = self.plans[self.mode_of[k0]]
            interior = swing_knots[k0][0] and swing_knots[k1][0]
            clear = swing_knots[k0][2] and swing_knots[k1][2]
            f, lb, ub, par = self.rows.interval(p, interior, clear, lifting=swing_knots[k0][3])
            z = np.r_[
                self.q[k0], self.v[k0], self.vd[k0], self.q[k1], self.v[k1], self.vd[k1],
                self.u[k0], self.u[k1], self.lam_c[c], self.gam[c], self.h[p.index], self.slack[p.index],
            ]
            self._add_rows(f, lb, ub, par, z, f"interval{c}")

    def _impact_rows(self) -> None:
        """Per touchdown: the impact map onto the new stance (``RowBuilder.impact``)."""
        for i, k in enumerate(self.impacts):
            new = self.plans[self.mode_of[k + 1]].stance
            f, lb, ub, par = self.rows.impact(new)
            z = np.r_[self.q[k], self.v[k], self.v[k + 1], self.Lam[i]]
            self._add_rows(f, lb, ub, par, z, f"impact{i}")

    def _friction(self, lam, fmax: float) -> None:
        mu = self.robot.friction
        # lam = (tangential, toe normal, heel normal): |t| <= mu (n_toe + n_heel), n >= 0.
        A = np.array([[1.0, -mu, -mu], [-1.0, -mu, -mu]])
        self.prog.AddLinearConstraint(A, [-np.inf, -np.inf], [0.0, 0.0], lam)
        self.prog.AddBoundingBoxConstraint([-np.inf, 0.0, 0.0], [np.inf, fmax, fmax], lam)

    def _swing_interior(self) -> list[tuple[bool, bool, bool, bool, bool]]:
        """(interior, apex, clear, lifting, landing) per knot of the swing foot (see RowBuilder._swing_rows)."""
        out = []
        for k in range(self.K):
            m = self.mode_of[k]
            p = self.plans[m]
            j = k - self.first[m]
            since_liftoff = j if m > 0 else np.inf
            to_touchdown = p.knots - 1 - j if m < len(self.plans) - 1 else np.inf
            apex = (m == 0 and j == 0) or (m == 1 and j == (p.knots - 1) // 2)
            interior = since_liftoff > 0 and to_touchdown > 0
            clear = since_liftoff > 1 and to_touchdown > 1
            out.append((interior, apex, clear, since_liftoff == 1, to_touchdown == 1))
        return out

    def _costs(self) -> None:
        r, w = self.robot, self.spec.weights
        prog = self.prog
        n = np.array([p.knots - 1 for p in self.plans], dtype=float)
        T = np.mean(self.spec.duration)
        h_nom = T / (n[0] + n[1] + n[2]) * np.ones(3)
        inv_u = 1.0 / r.u_max
        for k in range(self.K):
            m = self.mode_of[k]
            Q = 2 * w.effort * h_nom[m] * np.diag(inv_u**2)
            prog.AddQuadraticCost(Q, np.zeros(r.nu), self.u[k], is_convex=True)
        if w.smooth > 0:
            # Adjacent knots, including across each touchdown (pre-impact and virtual knot).
            pairs = list(self.intervals) + [(k, k + 1) for k in self.impacts]
            for k0, k1 in pairs:
                for a, scale in ((self.q, 1.0), (self.v, 0.1), (self.u, inv_u)):
                    x0, x1 = a[k0], a[k1]
                    nx = len(x0)
                    s = np.broadcast_to(scale, (nx,))
                    D = np.hstack([np.diag(s), -np.diag(s)])
                    prog.AddQuadraticCost(2 * w.smooth * D.T @ D, np.zeros(2 * nx), np.r_[x0, x1], is_convex=True)
        if w.centre > 0 and self.spec.terrain.period() is not None:
            for p in self.plans:
                c = 0.5 * (p.safe[0] + p.safe[1])
                prog.AddQuadraticErrorCost(np.array([[w.centre]]), [c], [self.xf[p.index]])
        if w.impact > 0:
            for L in self.Lam:
                prog.AddQuadraticCost(2 * w.impact * np.eye(N_ROWS), np.zeros(N_ROWS), L, is_convex=True)
        for p, s in zip(self.plans, self.slack):
            for j, row in enumerate(p.rows):
                if row.s_target is not None and w.slack > 0:
                    prog.AddQuadraticErrorCost(np.array([[w.slack]]), [row.s_target], [s[j]])
