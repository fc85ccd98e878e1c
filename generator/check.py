"""The independent check: trust nothing the solver says.

Re-evaluates a gait from its stored arrays with Drake's MultibodyPlant (not the
planner's CasADi model) on the restored trajectory (``generator.restore``):

* dynamics residual ``M vdot + C - tau_g - B u - sum J_p^T f_p`` (normalized by m g)
  at the knots, at the collocation points, and densely between them;
* DIRCON's velocity residual at the collocation points (``qdot_c - v_c - J^T gamma``);
* stance points fixed at their footholds (densely) and not penetrating;
* the impact equations ``M (v+ - v-) = J^T Lambda`` and the new stance foot at rest;
* friction cones and unilateral normals of every force and impulse;
* torque, joint speed and joint position limits (densely), knees bent;
* footholds inside their safe treads; swing-foot clearance against the real terrain
  geometry (the points and the sole against every riser corner), densely.

``check(result)`` returns the figures and ``passed``; ``TOLERANCES`` are the limits.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from gaitlib.generator.restore import evaluate, mode_splines
from gaitlib.library.trajectory import Trajectory
from gaitlib.models import robot_config
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

TOLERANCES = {
    "dynamics_residual": 1e-3,  # |residual| / (m g) at knots and collocation points
    "dense_dynamics_residual": 0.05,  # same, densely between knots (forces by first-order hold)
    "velocity_residual": 1e-3,  # m/s or rad/s, DIRCON's qdot_c = v_c + J^T gamma
    "stance_drift": 1e-3,  # m, stance points off their footholds
    "impact_residual": 1e-3,  # |M dv - J^T Lambda| / (m g x 1 s)
    "impact_velocity": 1e-3,  # m/s, new stance points after touchdown
    "friction": 1e-6,  # violation of |f_t| <= mu f_n (normalized by m g)
    "torque": 1e-6,  # N m over the rated torque
    "speed": 0.02,  # fraction over the joint speed limit, densely
    "position": 1e-3,  # rad outside the joint limits, densely
    "clearance": -1e-3,  # m, lowest allowed terrain clearance of the swing foot
}
DENSE_RATE_HZ = 1000.0
SIDES = ("left", "right")


@lru_cache(maxsize=2)
def _plant(robot_name: str = "planar_biped"):
    cfg = robot_config(robot_name)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(cfg["urdf_path"])
    plant.Finalize()
    return plant, cfg


class _Eval:
    """Drake evaluations at (q, v), addressed by joint names."""

    def __init__(self, q_names, u_names):
        self.plant, cfg = _plant()
        p = self.plant
        self.ctx = p.CreateDefaultContext()
        self.qi = np.array([p.GetJointByName(n).position_start() for n in q_names])
        self.vi = np.array([p.GetJointByName(n).velocity_start() for n in q_names])
        B = p.MakeActuationMatrix()
        act = [p.GetJointActuatorByName(f"{n}_motor") for n in u_names]
        self.B = np.column_stack([B[:, a.input_start()] for a in act])[self.vi]
        self.frames = {n: p.GetBodyByName(n).body_frame() for s in SIDES for n in cfg["contacts"][s]}
        self.names = [n for s in SIDES for n in cfg["contacts"][s]]
        self.mass = p.CalcTotalMass(self.ctx)
        self.mu = float(cfg["friction"])
        self.v_max = np.array([self._limit(n, "velocity") for n in q_names])
        self.q_lo = np.array([self._limit(n, "lower") for n in q_names])
        self.q_hi = np.array([self._limit(n, "upper") for n in q_names])
        self.u_max = np.array([p.GetJointActuatorByName(f"{n}_motor").effort_limit() for n in u_names])

    def _limit(self, name, what):
        j = self.plant.GetJointByName(name)
        if what == "velocity":
            return j.velocity_upper_limits()[0]
        return (j.position_lower_limits() if what == "lower" else j.position_upper_limits())[0]

    def set(self, q, v=None):
        full_q = np.zeros(self.plant.num_positions())
        full_q[self.qi] = q
        self.plant.SetPositions(self.ctx, full_q)
        full_v = np.zeros(self.plant.num_velocities())
        if v is not None:
            full_v[self.vi] = v
        self.plant.SetVelocities(self.ctx, full_v)

    def residual(self, q, v, vd, u, forces):
        """Generalized-force residual (in the result's q order), N or N m."""
        self.set(q, v)
        p = self.plant
        full_vd = np.zeros(p.num_velocities())
        full_vd[self.vi] = vd
        tau = p.CalcInverseDynamics(self.ctx, full_vd, MultibodyForces(p)) - p.CalcGravityGeneralizedForces(self.ctx)
        tau = tau[self.vi] - self.B @ u
        for k, name in enumerate(self.names):
            f = forces[k]
            if f[0] == 0.0 and f[1] == 0.0:
                continue
            J = self.jac(name)
            tau -= J.T @ f
        return tau

    def jac(self, name):
        """(2, nq) Jacobian of the point's (x, z) velocity w.r.t. v, in the result's order."""
        J = self.plant.CalcJacobianTranslationalVelocity(
            self.ctx, JacobianWrtVariable.kV, self.frames[name], np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame(),
        )
        return J[[0, 2]][:, self.vi]

    def point(self, name):
        return self.plant.CalcPointsPositions(
            self.ctx, self.frames[name], np.zeros(3), self.plant.world_frame()
        ).ravel()[[0, 2]]


def _rows_jac(ev: _Eval, side: str) -> np.ndarray:
    toe, heel = (ev.jac(n) for n in ev.names if n.startswith(side))
    return np.vstack([toe[0], toe[1], heel[1]])


def swing_clearance(terrain, toe: np.ndarray, heel: np.ndarray) -> float:
    """Lowest clearance of a foot (its two points and its sole) against the terrain: a point's
    height above the tread under it, or its distance to a riser's corner (or face) when nearer: a
    heel just past a corner stepped down is high above its tread and millimetres from the corner."""
    c = min(_point_clearance(terrain, toe), _point_clearance(terrain, heel))
    x0, x1 = sorted((heel[0], toe[0]))
    for xe, ze in terrain.edges(x0, x1):
        if x1 - x0 > 1e-9:
            s = (xe - heel[0]) / (toe[0] - heel[0])
            c = min(c, heel[1] + s * (toe[1] - heel[1]) - ze)
    return float(c)


def _point_clearance(terrain, p: np.ndarray) -> float:
    """A point's distance to the terrain: its height above its tread, or (when smaller) its
    distance to a corner within that reach: Euclidean above the corner's top, horizontal beside its
    riser's face; negative inside."""
    x, z = float(p[0]), float(p[1])
    c = z - terrain.height_at(x)
    if c <= 0.0:
        return c
    for xe, ze in terrain.edges(x - c, x + c):
        c = min(c, float(np.hypot(x - xe, z - ze)) if z >= ze else abs(x - xe))
    return c


def check(result, terrain=None) -> dict:
    """Figures of the independent check of ``result``, with ``passed`` and ``failures``."""
    terrain = terrain if terrain is not None else result.spec.terrain
    ev = _Eval(result.q_names, result.u_names)
    mg = ev.mass * 9.81
    foot = _foot_length(ev)
    splines = mode_splines(result)
    fig = _collocation_figures(result, ev, splines, mg)
    T0, T1 = result.t[0], result.t[-1]
    dense = evaluate(result, np.linspace(T0, T1, int((T1 - T0) * DENSE_RATE_HZ) + 1))
    fig.update(_dense_figures(result, ev, terrain, dense, foot, mg))
    fig.update(_impact_figures(result, ev, mg))
    fig.update(_friction_figures(result, ev, mg))
    limits, speed_ratio = _limit_figures(result, ev, dense)
    fig.update(limits)
    fig["max_foothold_violation_m"] = _foothold_violation(result, terrain, foot)
    fig["achieved_speed_mps"] = float(result.stride[0] / (T1 - T0))
    fig["failures"] = _failures(fig, result, ev, speed_ratio)
    fig["passed"] = not fig["failures"]
    fig["tolerances"] = dict(TOLERANCES)
    return fig


def _collocation_figures(result, ev: _Eval, splines, mg: float) -> dict:
    """1-2: the dynamics residual at the knots and at the collocation points (from the restored
    splines: the Hermite cubic's midpoint), and DIRCON's velocity residual there."""
    res_knots = [
        np.max(np.abs(ev.residual(result.q[k], result.v[k], result.vdot[k], result.u[k], result.forces[k]))) / mg
        for k in range(len(result.t))
    ]
    res_c, vel_c = [], []
    for c, k in enumerate(result.interval_knot):
        m = int(result.mode[k])
        s = splines[m]
        tc = 0.5 * (result.t[k] + result.t[k + 1])
        qc, vc = s.q.value(tc).ravel(), s.v.value(tc).ravel()
        qdc, vdc = s.q.derivative(1).value(tc).ravel(), s.v.derivative(1).value(tc).ravel()
        uc = 0.5 * (result.u[k] + result.u[k + 1])
        res_c.append(np.max(np.abs(ev.residual(qc, vc, vdc, uc, result.forces_c[c]))) / mg)
        Jr = _rows_jac(ev, result.stance[m])
        vel_c.append(np.max(np.abs(qdc - vc - Jr.T @ result.gamma_c[c])))
    return {"max_dynamics_residual": float(max(max(res_knots), max(res_c))),
            "max_velocity_residual": float(max(vel_c))}


def _dense_figures(result, ev: _Eval, terrain, dense: Trajectory, foot: float, mg: float) -> dict:
    """3: densely, the dynamics residual, the stance foot's drift off its foothold and the
    swing foot's clearance (everywhere, and mid-swing: more than two knot intervals from any
    lift-off/touch-down) and height."""
    res_d, drift, clear_all, clear_mid, apex = [], [], [], [], []
    touch = np.r_[result.t[result.impact_knot], result.t[0], result.t[-1]]
    dts = np.diff(result.t)
    window = 2.0 * float(np.max(dts[dts > 0])) + 1e-9
    for i, tt in enumerate(dense.t):
        q, v, m = dense.q[i], dense.v[i], int(dense.mode[i])
        res_d.append(np.max(np.abs(ev.residual(q, v, dense.vdot[i], dense.u[i], dense.forces[i]))) / mg)
        stance, swing = result.stance[m], [s for s in SIDES if s != result.stance[m]][0]
        toe_s, heel_s = (ev.point(n) for n in ev.names if n.startswith(stance))
        xf, zf = result.footholds[m]
        drift.append(max(abs(toe_s[0] - (xf + foot / 2)), abs(toe_s[1] - zf), abs(heel_s[1] - zf)))
        toe, heel = (ev.point(n) for n in ev.names if n.startswith(swing))
        c = swing_clearance(terrain, toe, heel)
        clear_all.append(c)
        if np.min(np.abs(touch - tt)) > window:
            clear_mid.append(c)
        apex.append(min(toe[1], heel[1]))
    return {
        "max_dense_dynamics_residual": float(max(res_d)),
        "median_dense_dynamics_residual": float(np.median(res_d)),
        "max_stance_drift_m": float(max(drift)),
        "min_terrain_clearance_m": float(min(clear_all)),
        "min_swing_clearance_m": float(min(clear_mid)) if clear_mid else float(min(clear_all)),
        "max_swing_height_m": float(max(apex)),
    }


def _impact_figures(result, ev: _Eval, mg: float) -> dict:
    """4: the impact equations ``M (v+ - v-) = J^T Lambda`` and the new stance foot at rest."""
    imp_res, imp_vel, slope = [0.0], [0.0], [0.0]
    for i, k in enumerate(result.impact_knot):
        q, vm, vp = result.q[k], result.v[k], result.v[k + 1]
        ev.set(q)
        M = ev.plant.CalcMassMatrix(ev.ctx)[np.ix_(ev.vi, ev.vi)]
        r = M @ (vp - vm)
        for j, name in enumerate(ev.names):
            r -= ev.jac(name).T @ result.impulses[i, j]
        imp_res.append(np.max(np.abs(r)) / mg)
        new = result.stance[int(result.mode[k + 1])]
        landing = [name for name in ev.names if name.startswith(new)]
        for name in landing:
            imp_vel.append(float(np.max(np.abs(ev.jac(name) @ vp))))
        vx, vz = np.mean([ev.jac(name) @ vm for name in landing], axis=0)  # the foot centre, pre-impact
        slope.append(abs(vx) / max(-vz, 1e-9))  # a foot that does not descend: a huge slope
    # max_landing_slope: |vx| / -vz of the landing foot's centre before each impact (limits.landing_slope)
    return {"max_impact_residual": float(max(imp_res)), "max_impact_velocity": float(max(imp_vel)),
            "max_landing_slope": float(max(slope))}


def _friction_figures(result, ev: _Eval, mg: float) -> dict:
    """5: friction cones and unilateral normals (forces per point; the foot's tangential
    force may be shared)."""
    worst = 0.0
    for arr in (result.forces, result.forces_c, result.impulses):
        if arr.size == 0:
            continue
        ft, fn = arr[..., 0], arr[..., 1]
        worst = max(worst, float(np.max(np.abs(ft) - ev.mu * fn)) / mg, float(np.max(-fn)) / mg)
    return {"max_friction_violation": worst,
            "min_total_normal_force_n": float(np.min(result.forces[..., 1].sum(axis=-1)))}


def _limit_figures(result, ev: _Eval, dense: Trajectory) -> tuple[dict, float]:
    """6: torque, joint speed and position limits densely, knees and torso; also the worst
    joint speed as a fraction of its limit."""
    joints = [i for i, n in enumerate(result.q_names) if n in result.u_names]
    qj = dense.q[:, joints]
    speed_ratio = np.max(np.abs(dense.v[:, joints]) / ev.v_max[joints])
    pos_viol = float(np.max(np.maximum(ev.q_lo[joints] - qj, qj - ev.q_hi[joints])))
    knees = [i for i, n in enumerate(result.q_names) if n.endswith("knee")]
    fig = {
        "peak_torque_nm": float(np.max(np.abs(dense.u))),
        "max_joint_speed_rad_s": float(np.max(np.abs(dense.v[:, joints]))),
        "max_position_violation_rad": max(pos_viol, 0.0),
        "min_knee_angle_rad": float(np.min(dense.q[:, knees])),
        "max_torso_pitch_rad": float(np.max(np.abs(dense.q[:, result.q_names.index("base_pitch")]))),
    }
    return fig, speed_ratio


def _foothold_violation(result, terrain, foot: float) -> float:
    """7: how far a foothold lies outside its safe tread, m."""
    fh_viol = 0.0
    for m in range(len(result.stance)):
        tread = terrain.tread(m)
        lo, hi = tread.safe_interval(foot)
        x = result.footholds[m, 0]
        fh_viol = max(fh_viol, lo - x, x - hi, abs(result.footholds[m, 1] - tread.z))
    return float(max(fh_viol, 0.0))


def _failures(fig: dict, result, ev: _Eval, speed_ratio: float) -> list[str]:
    """The verdict: the names of the figures outside their ``TOLERANCES``."""
    tol = TOLERANCES
    tests = [
        ("max_dynamics_residual", fig["max_dynamics_residual"] <= tol["dynamics_residual"]),
        ("max_dense_dynamics_residual", fig["max_dense_dynamics_residual"] <= tol["dense_dynamics_residual"]),
        ("max_velocity_residual", fig["max_velocity_residual"] <= tol["velocity_residual"]),
        ("max_stance_drift_m", fig["max_stance_drift_m"] <= tol["stance_drift"]),
        ("max_impact_residual", fig["max_impact_residual"] <= tol["impact_residual"]),
        ("max_impact_velocity", fig["max_impact_velocity"] <= tol["impact_velocity"]),
        ("max_friction_violation", fig["max_friction_violation"] <= tol["friction"]),
        ("peak_torque_nm", np.all(np.abs(result.u) <= ev.u_max + tol["torque"])),
        ("max_joint_speed_rad_s", speed_ratio <= 1.0 + tol["speed"]),
        ("max_position_violation_rad", fig["max_position_violation_rad"] <= tol["position"]),
        ("min_terrain_clearance_m", fig["min_terrain_clearance_m"] >= tol["clearance"]),
        ("max_foothold_violation_m", fig["max_foothold_violation_m"] <= 1e-6),
    ]
    return [name for name, ok in tests if not ok]


def _foot_length(ev: _Eval) -> float:
    ev.set(np.zeros(len(ev.qi)))
    toe, heel = (ev.point(n) for n in ev.names if n.startswith("left"))
    return float(toe[0] - heel[0])


def apply_check(result, terrain=None):
    """Run the check and fold its verdict into ``result.status`` (solved only if passed)."""
    fig = check(result, terrain)
    result.check = fig
    if result.status == "solved" and not fig["passed"]:
        result.status = "failed"
        result.reason = "independent check failed: " + ", ".join(
            f"{n}={fig[n]:.3g}" if isinstance(fig.get(n), float) else n for n in fig["failures"]
        )
    return result


def trajectory_residual(q_names, u_names, q, v, vdot, u, forces) -> dict:
    """Dynamics residual of any sampled trajectory (e.g. an interpolated blend), on Drake's
    plant, normalized by m g: a blend of feasible gaits is not itself feasible, and this
    says by how much.  Returns max, median and the sample count."""
    ev = _Eval(list(q_names), list(u_names))
    mg = ev.mass * 9.81
    res = [np.max(np.abs(ev.residual(q[i], v[i], vdot[i], u[i], forces[i]))) / mg for i in range(len(q))]
    return {"max_dynamics_residual": float(np.max(res)), "median_dynamics_residual": float(np.median(res)),
            "samples": len(res)}
