"""The CasADi rows of the hybrid DIRCON program: knot, interval and impact constraints.

Each row group of METHOD.md is one CasADi function ``f(z, p) -> (rows, d rows / d z)`` of a
binding's variables ``z`` and its mode's terrain numbers ``p`` (``ModePlan`` ->
``plan_params``), so one function per structure serves every program a process builds
(``generator.transcription`` binds them into the Drake program; ``generator.nlp`` reads them
for IPOPT's exact Hessian).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from gaitlib.generator.clearance import corner_down_rows, corners_down, dense_riser_rows
from gaitlib.generator.modes import ModePlan
from gaitlib.generator.robot import Robot
from gaitlib.generator.spec import GaitSpec

COMPLEMENTARITY_SCALE = 100.0  # 1/m^2
IMPULSE_SCALE = 0.05  # s: impulses are decision variables in units of m g x this
N_ROWS = 3  # stance rows per foot: toe x, toe z, heel z

# --------------------------------------------------------------------------- CasADi rows
# The CasADi functions depend on a mode's terrain numbers only through a parameter vector
# (``ModePlan`` -> ``plan_params``), so one function per structure serves every gait a
# process solves: building them (symbolic Jacobians) cost ~1 s per program otherwise.
_FUNCTIONS: dict = {}


def plan_params(plan: ModePlan, lim) -> np.ndarray:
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
    and the mode's parameters ``p`` (``plan_params``); the cache is keyed by the robot,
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
        """The parameter symbol of a mode of this shape (layout of ``plan_params``)."""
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
             lifting: bool = False, landing: bool = False, periodic_end: bool = False, touchdown: bool = False):
        """(f, lb, ub, p): f(z, p) for z = [q, v, vd, u, lam, foothold_x, slacks].

        ``periodic_end``: the last knot of a periodic gait, whose stance point position and
        velocity rows are implied by the first knot's and the periodicity rows (dropped:
        IPOPT's factorizations need a full-rank Jacobian).  ``touchdown``: the knot of a
        touchdown (its v the pre-impact velocity), where ``limits.landing_slope`` bounds the
        swing foot's approach (``_landing_rows``)."""
        shape = _plan_shape(plan)
        landing = landing and self.lim.landing_margin != self.lim.edge_margin  # else the same rows
        touchdown = touchdown and self.lim.landing_slope > 0
        f, lb, ub = self._cached(("knot", shape, virtual, interior, apex, clear, lifting, landing, periodic_end,
                                  touchdown),
                                 lambda: self._knot(shape, virtual, interior, apex, clear, lifting, landing,
                                                    periodic_end, touchdown))
        return f, lb.copy(), ub.copy(), plan_params(plan, self.lim)

    def _landing_rows(self, swing: str, q, v) -> list:
        """Rows >= 0: the swing foot centre's pre-impact velocity (vx, vz) descends at least as
        steeply as ``limits.landing_slope`` allows, slope * (-vz) >= |vx|."""
        pts = self.swing_fun[swing](q)
        centre = ca.vertcat(pts[0] + pts[2], pts[1] + pts[3]) / 2
        vel = ca.jtimes(centre, q, v)
        k = self.lim.landing_slope
        return [-k * vel[1] - vel[0], -k * vel[1] + vel[0]]

    def _knot(self, shape, virtual, interior, apex, clear, lifting=False, landing=False, periodic_end=False,
              touchdown=False):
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
        ineq = ca.vertcat(*self._swing_rows(shape, p, q, s, interior, apex, clear, lifting, landing),
                          *(self._landing_rows(shape[1], q, v) if touchdown else ()))
        z = ca.vertcat(q, v, vd, u, lam, xf, s)
        g = ca.vertcat(eq, ineq)
        f = ca.Function("knot", [z, p], [g, ca.densify(ca.jacobian(g, z))])
        lb = np.r_[np.zeros(eq.shape[0]), np.zeros(ineq.shape[0])]
        ub = np.r_[np.zeros(eq.shape[0]), np.full(ineq.shape[0], np.inf)]
        return f, lb, ub

    def interval(self, plan: ModePlan, interior: bool, clear: bool, lifting: bool = False, landing: bool = False):
        """(f, lb, ub, p): f(z, p) for z = [q0, v0, vd0, q1, v1, vd1, u0, u1, lam_c, gamma, h, slacks].
        ``landing``: one of the two intervals before a touchdown (``clearance.corner_down_rows``)."""
        shape = _plan_shape(plan)
        # only a mode stepping down a corner has these rows: else the same function as without
        landing = landing and bool(corners_down(shape))
        f, lb, ub = self._cached(("interval", shape, interior, clear, lifting, landing),
                                 lambda: self._interval(shape, interior, clear, lifting, landing))
        return f, lb.copy(), ub.copy(), plan_params(plan, self.lim)

    def _interval(self, shape, interior, clear, lifting=False, landing=False):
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
        qlo, qhi = q_bounds(r, lim)
        box_lb = np.r_[-vmax, qlo[joints], -lim.pitch_band]
        box_ub = np.r_[vmax, qhi[joints], lim.pitch_band]
        ineq = ca.vertcat(*self._swing_rows(shape, p, qc, s, interior, apex=False, clear=clear, lifting=lifting),
                          *dense_riser_rows(self, shape, p, q0, v0, q1, v1, h, s, interior, COMPLEMENTARITY_SCALE),
                          *(corner_down_rows(self, shape, p, q0, v0, q1, v1, h, s, COMPLEMENTARITY_SCALE) if landing else ()))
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


def q_bounds(robot: Robot, lim) -> tuple[np.ndarray, np.ndarray]:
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
