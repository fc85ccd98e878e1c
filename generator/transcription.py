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
from gaitlib.generator.modes import FixedStates, ModeSequence, periodic_sequence, plan_modes
from gaitlib.generator.robot import Robot
from gaitlib.generator.rows import N_ROWS, RowBuilder, q_bounds
from gaitlib.generator.spec import GaitSpec
from gaitlib.generator.terrain import INFINITE
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram

VARIABLE_SCALING = True  # Drake variable scaling of vdot, u, h, v (see Dircon._scaling)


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

    spec: GaitSpec  # limits, bounds, weights and solver settings (and, by default, the sequence)
    robot: Robot
    sequence: ModeSequence | None = None  # default: periodic_sequence(spec)
    prog: MathematicalProgram = field(init=False)

    def __post_init__(self) -> None:
        t0 = time.perf_counter()
        if self.sequence is None:
            self.sequence = periodic_sequence(self.spec)
        self.terrain = self.sequence.terrain
        self.plans = plan_modes(self.spec, self.robot, self.sequence)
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
        self._boundary()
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
        qlo, qhi = q_bounds(r, lim)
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
        """Time steps and mode durations; periodic: the phase row (T0 + T2 = T1), the total in
        its bounds and the speed.  True when the duration is pinned to stride / speed (level
        stairs at an equal speed)."""
        b, prog = self.spec.bounds, self.prog
        n = np.array([p.knots - 1 for p in self.plans], dtype=float)
        prog.AddBoundingBoxConstraint(b.h_min, b.h_max, self.h)
        if not self.sequence.periodic:
            return self._fixed_timing(n)
        bd = self.sequence.boundary
        if bd.phase is not None:
            prog.AddLinearEqualityConstraint(np.array([np.asarray(bd.phase) * n]), [0.0], self.h)
        return self._periodic_timing(n, bd.duration)

    def _periodic_timing(self, n: np.ndarray, duration: tuple[float, float]) -> bool:
        """The total duration in its bounds and the stride = speed x duration (equal) or >= (min)."""
        spec, prog = self.spec, self.prog
        period = self.terrain.period()
        t_lo, t_hi = duration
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

    def _fixed_timing(self, n: np.ndarray) -> bool:
        """Each mode's duration in its bounds (``Mode.duration``); the stride is the base's
        advance from the start state to the end state."""
        for p, mode, h in zip(self.plans, self.sequence.modes, self.h):
            if mode.duration is not None:
                self.prog.AddLinearConstraint(np.array([[n[p.index]]]), [mode.duration[0]], [mode.duration[1]], [h])
        self.prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, 1.0]]), [0.0],
                                              [self.stride, self.q[-1][0], self.q[0][0]])
        speed = self.sequence.boundary.speed
        if speed is not None:  # lo T <= stride <= hi T
            for v, lo, hi in ((speed[0], 0.0, np.inf), (speed[1], -np.inf, 0.0)):
                self.prog.AddLinearConstraint(np.r_[1.0, -v * n].reshape(1, -1), [lo], [hi], np.r_[self.stride, self.h])
        return False

    def _level(self) -> bool:
        return bool(getattr(self.terrain, "level", False))

    def _footholds(self, pinned: bool) -> None:
        """Footholds in their safe treads (or pinned, equal steps on flat ground) and the
        stride; ``self.dz`` is the rise from the first foothold to the last."""
        b, prog = self.spec.bounds, self.prog
        if not self.sequence.periodic:
            for p in self.plans:
                prog.AddBoundingBoxConstraint(p.safe[0], p.safe[1], self.xf[p.index])
            prog.AddBoundingBoxConstraint(b.stride_min, b.stride_max, self.stride)
            self.dz = self.plans[-1].tread_z - self.plans[0].tread_z
            return
        period = self.terrain.period()
        level = self._level()
        dz = 0.0
        if period is None or level:  # first foothold pinned (level stairs: tread 0's centre), equal steps
            prog.AddBoundingBoxConstraint(0.0, 0.0, self.xf[0])
            for i in range(1, len(self.plans) - 1):
                prog.AddLinearEqualityConstraint(np.array([[1.0, -2.0, 1.0]]), [0.0], self.xf[i - 1:i + 2])
            if period is None or pinned:  # the stride follows from the duration and the speed
                prog.AddBoundingBoxConstraint(b.stride_min, b.stride_max, self.stride)
            else:
                prog.AddBoundingBoxConstraint(2 * period[0], 2 * period[0], self.stride)
        else:
            prog.AddBoundingBoxConstraint(2 * period[0], 2 * period[0], self.stride)
            dz = 2 * period[1]
            for p in self.plans:
                prog.AddBoundingBoxConstraint(p.safe[0], p.safe[1], self.xf[p.index])
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -1.0]]), [0.0], [self.xf[-1], self.xf[0], self.stride])
        self.dz = dz

    def _boundary(self) -> None:
        """Periodic: end = start shifted by the stride (x) and the stride's rise (z); v and u
        repeat.  Fixed: the start and end states within their tolerances (``FixedStates``)."""
        prog, nq, nu = self.prog, self.robot.nq, self.robot.nu
        qs, qe = self.q[0], self.q[-1]
        bd = self.sequence.boundary
        if isinstance(bd, FixedStates):
            self._fixed_states(bd)
            return
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -1.0]]), [0.0], [qe[0], qs[0], self.stride])
        A = np.hstack([np.eye(nq - 1), -np.eye(nq - 1)])
        prog.AddLinearEqualityConstraint(A, np.r_[self.dz, np.zeros(nq - 2)], np.r_[qe[1:], qs[1:]])
        A = np.hstack([np.eye(nq), -np.eye(nq)])
        prog.AddLinearEqualityConstraint(A, np.zeros(nq), np.r_[self.v[-1], self.v[0]])
        A = np.hstack([np.eye(nu), -np.eye(nu)])
        prog.AddLinearEqualityConstraint(A, np.zeros(nu), np.r_[self.u[-1], self.u[0]])

    def _fixed_states(self, bd: FixedStates) -> None:
        """The start state in boxes; the end state's base x and z relative to the last foothold
        (x, tread z), the rest in boxes; the inputs at the ends and the last foothold when given."""
        prog = self.prog
        qs, qe, last = self.q[0], self.q[-1], self.plans[-1]
        prog.AddBoundingBoxConstraint(bd.q_start - bd.tol_q, bd.q_start + bd.tol_q, qs)
        prog.AddBoundingBoxConstraint(bd.v_start - bd.tol_v, bd.v_start + bd.tol_v, self.v[0])
        rel = np.array([[1.0, -1.0]])
        prog.AddLinearConstraint(rel, [bd.q_end[0] - bd.tol_q], [bd.q_end[0] + bd.tol_q], [qe[0], self.xf[last.index]])
        z_end = bd.q_end[1] + last.tread_z
        prog.AddBoundingBoxConstraint(z_end - bd.tol_q, z_end + bd.tol_q, qe[1])
        if bd.foothold_end is not None:
            prog.AddBoundingBoxConstraint(bd.foothold_end - bd.tol_q, bd.foothold_end + bd.tol_q, self.xf[last.index])
        prog.AddBoundingBoxConstraint(bd.q_end[2:] - bd.tol_q, bd.q_end[2:] + bd.tol_q, qe[2:])
        prog.AddBoundingBoxConstraint(bd.v_end - bd.tol_v, bd.v_end + bd.tol_v, self.v[-1])
        for u, k in ((bd.u_start, 0), (bd.u_end, -1)):
            if u is not None:
                prog.AddBoundingBoxConstraint(u - bd.tol_u, u + bd.tol_u, self.u[k])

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
            end = k == self.K - 1 and self.spec.solver == "ipopt" and self.sequence.periodic
            # the landing slope where the foot lands on a bounded tread or pile (not on flat ground,
            # where a foothold a few cm off costs nothing and a steeper landing a harder impact)
            touchdown = k in self.impacts and _bounded(self.plans[self.mode_of[k + 1]])
            f, lb, ub, par = self.rows.knot(p, bool(self.virtual[k]), interior, apex, clear, lifting, landing, end,
                                            touchdown)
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
            # landing: one of the two intervals before a touchdown (one of its knots is the last before it)
            f, lb, ub, par = self.rows.interval(p, interior, clear, lifting=swing_knots[k0][3],
                                                landing=swing_knots[k0][4] or swing_knots[k1][4])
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
            last = len(self.plans) - 1
            to_touchdown = p.knots - 1 - j if m < last else np.inf
            # mid-swing: the first knot (a sequence starts mid-stance) and the middle of every full step
            apex = (m == 0 and j == 0) or (0 < m < last and j == (p.knots - 1) // 2)
            interior = since_liftoff > 0 and to_touchdown > 0
            clear = since_liftoff > 1 and to_touchdown > 1
            if k == 0 and not self.sequence.periodic:
                # A sequence pinned to a given state (a transition from gait A): its first knot is
                # A's, whose swing foot cleared A's terrain, not the tread this step lands on.
                apex = interior = False
            out.append((interior, apex, clear, since_liftoff == 1, to_touchdown == 1))
        return out

    def _nominal_steps(self) -> np.ndarray:
        """The time step of each mode the effort term weighs its inputs by: the mean duration
        over all knot intervals (a mode with its own duration bounds: their mean over its own)."""
        n = np.array([p.knots - 1 for p in self.plans], dtype=float)
        bd = self.sequence.boundary
        total = bd.duration if self.sequence.periodic else self.spec.duration
        h = np.full(len(n), np.mean(total) / n.sum())
        for i, mode in enumerate(self.sequence.modes):
            if mode.duration is not None:
                h[i] = np.mean(mode.duration) / n[i]
        return h

    def _costs(self) -> None:
        r, w = self.robot, self.spec.weights
        prog = self.prog
        h_nom = self._nominal_steps()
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
        if w.centre > 0:
            for p in (p for p in self.plans if _bounded(p)):  # treads, not flat ground
                c = 0.5 * (p.safe[0] + p.safe[1])
                prog.AddQuadraticErrorCost(np.array([[w.centre]]), [c], [self.xf[p.index]])
        if w.impact > 0:
            for L in self.Lam:
                prog.AddQuadraticCost(2 * w.impact * np.eye(N_ROWS), np.zeros(N_ROWS), L, is_convex=True)
        for p, s in zip(self.plans, self.slack):
            for j, row in enumerate(p.rows):
                if row.s_target is not None and w.slack > 0:
                    prog.AddQuadraticErrorCost(np.array([[w.slack]]), [row.s_target], [s[j]])


def _bounded(plan) -> bool:
    """Whether a mode's foothold is bounded (a tread or pile), not flat ground."""
    return plan.safe[1] - plan.safe[0] < INFINITE
