"""Tracking controllers of the closed-loop simulation: which planned instant the joints track.

Every controller is joint PD on the six actuators (Drake's implicit PD actuators, gains in
:class:`~gaitlib.generator.sim_model.Gains`), optionally plus the planned torque as feed-forward.
They differ in the *reference instant* tau, the plan time whose q, v and u are tracked:

* ``"pd"`` and ``"pd+ff"`` (the paper's plain PD, and PD plus the planned torque): tau = the
  clock.  The reference runs on whether or not the robot keeps up, so a robot that drifts
  behind or ahead of its plan is pulled by joints that no longer match its posture.
* ``"phase"`` (the default): PD plus feed-forward indexed by a phase variable from the robot's
  own progress, as hybrid-zero-dynamics controllers do (Westervelt, Grizzle et al. 2003/2007):
  within a single-support step, tau is the plan instant at which the hip (the base frame) was as
  far ahead of the stance foot as the robot's hip is now, theta = x_hip - x_stance_foot, read off
  the plan's theta(tau) (made monotone) and never moving backwards.  The step ends on a *detected*
  touchdown (the swing foot's contact force above ``touchdown_force_n``, after
  ``min_step_fraction`` of the planned step), not at the planned time: tau then jumps to the next
  step's start and the stance foot's measured position becomes the new origin of theta.  So the
  swing leg's posture is a function of where the body is over its foot, and the foothold follows
  from the geometry of the plan rather than from the clock; a touchdown that comes late (no ground
  under the swing foot yet, e.g. a lower tread) lets the clock carry tau past the planned
  touchdown, extrapolating the swing with its pre-impact velocity for up to ``max_late_s``.
  A step whose planned hip progress is under ``min_progress_m`` (standing) is indexed by the time
  since it began.  A stride-to-stride foothold correction (event-based, in the spirit of Raibert's
  foot placement) keeps the footholds on the plan's absolute positions, which piles and stairs
  need: at each detected touchdown the new stance foot's error e against its planned foothold is
  measured, and the coming swing lands ``foothold_gain * e`` the other way (its hip turned by that
  over the plan's d(foot x)/d(hip), its ankle back by as much, blended in over the step).  Without
  it small tracking lags add up (2-3 mm short per step on stairs -6 cm, a foot on a riser corner
  after 4 strides).  tau advances at most ``max_rate`` times as fast as the clock (a robot thrown
  forward cannot skip through its plan), and at least ``min_rate`` times as fast: a hip that stalls
  short of its stance foot (a slow gait whose new stance foot stands on a tile a few mm higher has
  too little kinetic energy to vault over it) does not freeze the reference with it, so the stance
  leg's joints, tracking a posture that goes on, carry the hip over the foot (hip progress alone
  held every joint still until the robot toppled back or stood: BENCHMARKS, session 20).
  ``PhaseSettings(variable="clock")`` indexes every step by the time since its detected touchdown
  instead (the mode's own clock), for comparison.
  ``PhaseSettings(early_contact_m=...)`` (off by default) treats a swing contact that far short
  of its target foothold as early (a tread higher than planned caught the descending foot): the
  swing hip/knee lift the foot, its x and pitch kept, over the tread's measured height and the
  swing goes on; measured on the 18 failing runs of the robustness benchmark it rescued 2 (the
  foot is mostly loaded already when the contact is seen), so it is not the default.
  ``PhaseSettings(conform_rad=...)`` (off by default) lets a loaded stance foot take the ground's
  tilt (a sole across a tread or tile edge): its ankle reference follows the foot's measured pitch
  error against the plan beyond ``conform_deadband_rad``, up to ``conform_rad``, so the ankle holds
  the shank's planned orientation in the world instead of the foot's planned angle to the shank.

The reference is the one periodic gait repeated ``strides`` times (:func:`make_plan`); its steps
(runs of samples with one stance side) come from the samples' ``mode`` and the plan's stance list,
or else from which foot carries the planned normal force.  :class:`PhaseReference` is the Drake
system of the ``"phase"`` controller (discrete, updated every plant step; its outputs depend on its
state only, so reading the plant's contact results makes no algebraic loop).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, fields

import numpy as np
from gaitlib.generator.robot import Robot
from gaitlib.generator.sim_model import SIDES, SimulationError, link_poses
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import EventStatus, LeafSystem

CONTROLLERS = ("phase", "pd+ff", "pd")  # the default first
TIME_INDEXED = ("pd", "pd+ff")
PHASE_VARIABLES = ("hip", "clock")


@dataclass(frozen=True)
class PhaseSettings:
    """Settings of the ``"phase"`` controller (see the module docstring)."""

    variable: str = "hip"  # one of PHASE_VARIABLES: hip over stance foot, or the step's own clock
    touchdown_force_n: float = 5.0  # N, swing-foot normal force that counts as a touchdown
    min_step_fraction: float = 0.5  # of the planned step, before which a swing-foot contact is no touchdown
    max_late_s: float = 0.1  # s, how far the swing is extrapolated past its planned touchdown
    min_progress_m: float = 0.02  # m, a step whose planned hip progress is below this runs on its clock
    max_rate: float = 2.0  # the reference instant advances at most this much faster than the clock
    min_rate: float = 0.7  # and at least this fraction of the clock's rate (a stalled hip still drives the joints on)
    foothold_gain: float = 0.4  # stride-to-stride foothold correction: fraction of the stance foot's error undone
    max_correction_m: float = 0.05  # m, bound on that correction
    early_contact_m: float = 0.0  # m, a swing contact this far short of its target foothold is early and lifted (0: off)
    lift_margin_m: float = 0.003  # m, an early-contact lift clears the measured tread by this
    max_lift_m: float = 0.02  # m, bound on that lift
    lift_s: float = 0.03  # s, swing contacts right after a lift are not touchdowns
    conform_rad: float = 0.0  # rad, the loaded stance foot's pitch error beyond the deadband the ankle gives way to (0: off)
    conform_deadband_rad: float = 0.02  # rad, a stance foot's pitch error within this is tracked as planned

    def __post_init__(self) -> None:
        if self.variable not in PHASE_VARIABLES:
            raise SimulationError(f"phase.variable = {self.variable!r} is not one of {list(PHASE_VARIABLES)}")
        for f in fields(self):
            val = getattr(self, f.name)
            if f.name == "variable":
                continue
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val < 0:
                raise SimulationError(f"phase.{f.name} = {val!r} must be a finite number >= 0")
        if self.min_step_fraction > 1:
            raise SimulationError(f"phase.min_step_fraction = {self.min_step_fraction!r} must be in [0, 1]")


@dataclass
class Plan:
    """The gait repeated ``strides`` times: samples and their single-support steps."""

    T: float  # one gait's duration, s
    t: np.ndarray  # (N,) plan time
    q: np.ndarray  # (N, nq)
    v: np.ndarray  # (N, nq)
    u: np.ndarray  # (N, nu)
    starts: np.ndarray  # (S,) first sample of each step; step j spans samples starts[j] .. ends[j]
    ends: np.ndarray  # (S,) the next step's first sample (the planned touchdown), or N - 1
    side: np.ndarray  # (S,) stance side index per step (0 left, 1 right; -1 unknown)
    theta: list  # per step: (theta, tau) monotone hip-over-foot progress and its plan times, or None
    foot_x: np.ndarray  # (S,) planned stance-foot centre x per step
    reach: np.ndarray  # (S,) d(swing foot centre x)/d(swing hip angle) at the step's planned touchdown, m/rad


def sample_sides(s: dict, stance: list[str] | None) -> np.ndarray | None:
    """Stance side index (0 left, 1 right) of every sample: from ``mode`` and ``stance``, or from
    which foot carries the planned normal force; None when neither is known (or both feet carry)."""
    if s.get("mode") is not None and stance is not None:
        mode = np.asarray(s["mode"], dtype=int)
        if mode.min() >= 0 and mode.max() < len(stance):
            return np.array([SIDES.index(stance[m]) for m in mode])
    f = s.get("forces")
    if f is None:
        return None
    fn = np.asarray(f, dtype=float)[:, :, 1]
    left, right = fn[:, 0] + fn[:, 1], fn[:, 2] + fn[:, 3]
    if np.any((left > 1.0) & (right > 1.0)) or not np.any(left + right > 1.0):
        return None  # double support (standing) or no forces: no single-support steps
    side = np.where(right > left, 1, 0)
    idle = left + right <= 1.0
    for i in np.flatnonzero(idle):  # a sample with no force takes its neighbour's side
        side[i] = side[i - 1] if i > 0 else side[min(i + 1, len(side) - 1)]
    return side


def _repeat(s: dict, stride: tuple[float, float], strides: int, robot: Robot):
    """The gait repeated ``strides`` times, base x/z shifted by k * stride (one shared sample at
    each seam): T, t, q, v, u and the per-sample stance side (or None)."""
    T = float(s["t"][-1])
    ix, iz = robot.q_index("base_x"), robot.q_index("base_z")
    ts, qs, vs, us, sides = [], [], [], [], []
    for k in range(strides):
        sl = slice(0 if k == 0 else 1, None)
        q = s["q"][sl].copy()
        q[:, ix] += k * stride[0]
        q[:, iz] += k * stride[1]
        ts.append(s["t"][sl] + k * T)
        qs.append(q)
        vs.append(s["v"][sl])
        us.append(s["u"][sl])
        if s.get("side") is not None:
            sides.append(s["side"][sl])
    side = np.concatenate(sides) if sides else None
    return T, np.concatenate(ts), np.concatenate(qs), np.concatenate(vs), np.concatenate(us), side


def make_plan(s: dict, stride: tuple[float, float], strides: int, robot: Robot,
              min_progress: float = PhaseSettings.min_progress_m) -> Plan:
    """The repeated reference and its steps (one step over everything when the sides are unknown)."""
    T, t, q, v, u, side = _repeat(s, stride, strides, robot)
    n = len(t)
    if side is None:
        starts, step_side = np.array([0]), np.array([-1])
    else:
        starts = np.r_[0, np.flatnonzero(np.diff(side) != 0) + 1]
        step_side = side[starts]
    ends = np.r_[starts[1:], n - 1]
    poses = link_poses(robot, q)
    ix = robot.q_index("base_x")
    theta, foot_x = [], np.zeros(len(starts))
    for j, (a, b, sd) in enumerate(zip(starts, ends, step_side)):
        if sd < 0:
            foot_x[j] = float(np.mean([poses[f][0][a] for s_ in SIDES for f in robot.contact_frames[s_]]))
            theta.append(None)
            continue
        centre = np.mean([poses[f][0][a:b + 1] for f in robot.contact_frames[SIDES[sd]]], axis=0)
        foot_x[j] = float(centre[0])
        th = np.maximum.accumulate(q[a:b + 1, ix] - foot_x[j])
        theta.append((th, t[a:b + 1]) if th[-1] - th[0] >= min_progress else None)
    return Plan(T, t, q, v, u, starts, ends, step_side, theta, foot_x, _reach(robot, q, ends, step_side))


def _reach(robot: Robot, q: np.ndarray, ends: np.ndarray, side: np.ndarray, dq: float = 1e-4) -> np.ndarray:
    """Per step, how far the swing foot's centre moves forward per radian of its hip at touchdown."""
    out = np.zeros(len(ends))
    for j, (b, sd) in enumerate(zip(ends, side)):
        if sd < 0:
            continue
        swing = SIDES[1 - sd]
        qs = np.repeat(q[b][None], 2, axis=0)
        qs[1, robot.q_index(f"{swing}_hip")] += dq
        poses = link_poses(robot, qs)
        x = np.mean([poses[f][0] for f in robot.contact_frames[swing]], axis=0)
        out[j] = (x[1] - x[0]) / dq
    return out


def interp(t_plan: np.ndarray, y: np.ndarray, t: np.ndarray, hold: str = "linear") -> np.ndarray:
    """``y`` (N, k) sampled at ``t_plan``, held linearly or zero-order at times ``t``."""
    if hold == "zoh":
        idx = np.clip(np.searchsorted(t_plan, t, side="right") - 1, 0, len(t_plan) - 1)
        return y[idx]
    return np.stack([np.interp(t, t_plan, y[:, j]) for j in range(y.shape[1])], axis=1)


# --------------------------------------------------------------------------- the phase controller
def read_contacts(cr, side_of: dict[int, int], sole_of: dict[int, int] | None = None
                  ) -> tuple[list[tuple[int, float, float, float, float]], list[float]]:
    """The contacts of ``ContactResults`` ``cr`` on the robot's toe/heel bodies (``side_of``: body
    index -> side index): rows (side, x, z, |n_z|, normal force) and the |f_z| summed per side,
    which also counts the soles' contacts (``sole_of``: foot body index -> side index; a foot's
    load, not a touchdown point, so no row)."""
    rows, fz = [], [0.0, 0.0]
    sole_of = sole_of or {}
    for i in range(cr.num_point_pair_contacts()):
        info = cr.point_pair_contact_info(i)
        a, b = int(info.bodyA_index()), int(info.bodyB_index())
        si = side_of.get(a)  # the robot's body is A (B the terrain's) in Drake's pairs
        if si is None:
            si = side_of.get(b)
            if si is None:
                sole = sole_of.get(a, sole_of.get(b))
                if sole is not None:
                    fz[sole] += abs(float(info.contact_force()[2]))
                continue
        p, n, f = info.contact_point(), info.point_pair().nhat_BA_W, info.contact_force()
        rows.append((si, p[0], p[2], abs(n[2]), abs(f[0] * n[0] + f[1] * n[1] + f[2] * n[2])))
        fz[si] += abs(float(f[2]))
    return rows, fz


class PhaseReference(LeafSystem):
    """Desired [q; v] and feed-forward u of the actuated joints at the reference instant tau.

    Discrete state: group 0 is tau, step index, sim time the step began, measured stance-foot x
    and the foothold correction of the current swing (m); group 1 is the reference [q; v; u] at
    that state, computed in the update and read by ``reference_out`` in C++ (a state output port:
    no Python call per output evaluation).  ``on_step(t, x, tau, contact_rows)``, when set, is
    called at the end of every update (the run's logging and fall checks: one Python call per
    step) with what a monitor would see after the step: the discrete plant takes its step before
    this update (Drake runs the plant's sampled-port step as an unrestricted update), so the plant
    state and contacts the update reads are those of the step's end, t + dt, and tau is the new
    one; a non-empty string it returns ends the simulation there."""

    def __init__(self, plan: Plan, robot: Robot, jq, ju, pos, vel, body_side, settings: PhaseSettings,
                 time_step: float, hold: str, sole_side: dict[int, int] | None = None):
        super().__init__()
        self.sole_side = sole_side or {}
        self.plan, self.robot, self.settings, self.dt, self.hold = plan, robot, settings, time_step, hold
        self.pos, self.vel, self.body_side = np.asarray(pos), np.asarray(vel), body_side
        self.ref = np.hstack([plan.q[:, jq], plan.v[:, jq], plan.u[:, ju]])
        self.vq = plan.v[:, jq]
        self.t_list = plan.t.tolist()  # bisect on a list: the per-step lookup without numpy's overhead
        self.na = len(jq)
        self.ix = robot.q_index("base_x")
        self.state_in = self.DeclareVectorInputPort("plant_state", len(pos) + len(vel))
        self.contact_in = self.DeclareAbstractInputPort("contacts", AbstractValue.Make(ContactResults()))
        names = [robot.q_names[i] for i in jq]
        self.col = {n: k for k, n in enumerate(names)}
        self.DeclareDiscreteState(np.array([0.0, 0.0, 0.0, plan.foot_x[0], 0.0, 0.0, 0.0, -1.0, 0.0]))
        leg = [[robot.q_index("base_pitch")] + [robot.q_index(f"{sd}_{k}") for k in ("hip", "knee", "ankle")]
               for sd in SIDES]
        self.foot_pitch_q = leg  # foot pitch = base pitch + hip + knee + ankle (one axis)
        self.foot_pitch_plan = [plan.q[:, ix].sum(axis=1) for ix in leg]
        ref_group = self.DeclareDiscreteState(self.reference(0.0, 0, 0.0))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.reference_out = self.DeclareStateOutputPort("reference", ref_group)
        self.on_step = None

    def _foot_x(self, q: np.ndarray, side: int) -> float:
        poses = link_poses(self.robot, q[None])
        return float(np.mean([poses[f][0][0] for f in self.robot.contact_frames[SIDES[side]]]))

    def _feet(self, q: np.ndarray) -> np.ndarray:
        """Per configuration (rows of q) and side: foot centre x and lowest contact-point z, (N, 2, 2)."""
        poses = link_poses(self.robot, q)
        out = np.zeros((len(q), 2, 2))
        for s, side in enumerate(SIDES):
            frames = self.robot.contact_frames[side]
            out[:, s, 0] = np.mean([poses[f][0] for f in frames], axis=0)
            out[:, s, 1] = np.min([poses[f][1] for f in frames], axis=0)
        return out

    def _early_lift(self, q: np.ndarray, j: int, corr: float) -> tuple[float, float] | None:
        """An early swing contact (the foot short of its target foothold by ``early_contact_m``: a
        tread higher than planned caught a descending foot): the swing hip and knee offsets (rad)
        that raise the foot, its x and pitch kept, to clear the tread by ``lift_margin_m`` at its
        planned landing (the tread's height measured at the contact, relative to the stance foot);
        None when the contact is a touchdown."""
        p, st = self.plan, self.settings
        sw, sd = 1 - int(p.side[j]), int(p.side[j])
        if not st.early_contact_m or p.side[j] < 0:
            return None
        names = [f"{SIDES[sw]}_{k}" for k in ("hip", "knee", "ankle")]
        iq = [self.robot.q_index(n) for n in names]
        h = 1e-4
        qs = np.repeat(q[None], 3, axis=0)
        qs[1, iq[0]] += h
        qs[1, iq[2]] -= h
        qs[2, iq[1]] += h
        qs[2, iq[2]] -= h
        feet = self._feet(np.vstack([qs, p.q[[int(p.ends[j])]]]))
        now, plan_end = feet[0], feet[3]
        if p.foot_x[j + 1] + corr - now[sw, 0] < st.early_contact_m:
            return None
        rise_meas = now[sw, 1] - now[sd, 1]
        rise_plan = plan_end[sw, 1] - plan_end[sd, 1]
        lift = float(np.clip(rise_meas - rise_plan + st.lift_margin_m, st.lift_margin_m, st.max_lift_m))
        jac = (feet[1:3, sw, :] - now[sw, :]).T / h  # d(x, z) / d(hip, knee), the ankle keeping the foot's pitch
        d = np.linalg.lstsq(jac, np.array([0.0, lift]), rcond=None)[0]
        d = np.clip(d, -0.3, 0.3)
        return float(d[0]), float(d[1])

    def _next_step(self, q: np.ndarray, j: int, tb: float, now: float) -> list[float]:
        """The state at the start of step j + 1: its stance foot measured, and the correction of
        the coming swing that undoes ``foothold_gain`` of that foot's error against the plan."""
        p, st = self.plan, self.settings
        fx = self._foot_x(q, int(p.side[j + 1]))
        corr = float(np.clip(-st.foothold_gain * (fx - p.foot_x[j + 1]), -st.max_correction_m, st.max_correction_m))
        return [tb, j + 1, now, fx, corr, 0.0, 0.0, -1.0, 0.0]

    def _update(self, context, discrete_state):
        p, st = self.plan, self.settings
        tau, j, t0, fx, corr, dh, dk, t_lift, da = context.get_discrete_state(0).get_value()
        j = int(j)
        now = context.get_time()
        x = self.state_in.Eval(context)
        rows, fz = read_contacts(self.contact_in.Eval(context), self.body_side, self.sole_side)
        q = x[self.pos]
        a, b, last = p.starts[j], p.ends[j], j == len(p.starts) - 1
        ta, tb = p.t[a], p.t[b]
        new = None
        if not last and tau >= ta + st.min_step_fraction * (tb - ta) and now - t_lift >= st.lift_s and \
                fz[1 - int(p.side[j])] > st.touchdown_force_n:
            lift = self._early_lift(q, j, corr) if t_lift < 0 else None
            new = self._next_step(q, j, tb, now) if lift is None else [tau, j, t0, fx, corr, *lift, now, da]
        if new is None:
            th = p.theta[j]
            if th is None or st.variable == "clock":
                tau_new = ta + (now - t0)
            else:
                tau_new = float(np.interp(q[self.ix] - fx, th[0], th[1]))
                if tau >= tb - 1e-12:
                    tau_new = max(tau_new, tau + self.dt)  # past the planned touchdown: the clock goes on
            tau = min(max(tau + st.min_rate * self.dt, tau_new), tau + st.max_rate * self.dt)
            if last:
                new = [min(tau, p.t[-1]), j, t0, fx, corr, dh, dk, t_lift, da]
            elif tau > tb + st.max_late_s:  # no touchdown: the next step starts anyway
                new = self._next_step(q, j, tb, now)
            else:
                new = [tau, j, t0, fx, corr, dh, dk, t_lift, da]
        if st.conform_rad:
            new[8] = self._conform(q, new[0], int(new[1]), fz)
        discrete_state.get_mutable_vector(0).SetFromVector(np.asarray(new, dtype=float))
        discrete_state.get_mutable_vector(1).SetFromVector(self.reference(new[0], int(new[1]), *new[4:7], new[8]))
        if self.on_step is not None:
            stop = self.on_step((round(now / self.dt) + 1) * self.dt, x, float(new[0]), rows)
            if stop:
                return EventStatus.ReachedTermination(self, stop)
        return EventStatus.Succeeded()

    def _conform(self, q: np.ndarray, tau: float, j: int, fz) -> float:
        """The stance ankle's offset (rad) that gives way to the loaded stance foot's pitch error
        against the plan beyond the deadband, bounded by ``conform_rad`` (0 in swing or unloaded)."""
        st, sd = self.settings, int(self.plan.side[j])
        if sd < 0 or fz[sd] <= st.touchdown_force_n:
            return 0.0
        err = float(q[self.foot_pitch_q[sd]].sum() - np.interp(tau, self.plan.t, self.foot_pitch_plan[sd]))
        give = max(abs(err) - st.conform_deadband_rad, 0.0)
        return math.copysign(min(give, st.conform_rad), err)

    def reference(self, tau: float, j: int, corr: float = 0.0, dh: float = 0.0, dk: float = 0.0,
                  da: float = 0.0) -> np.ndarray:
        """[q; v; u] of the actuated joints at tau in step j (extrapolated past a late touchdown),
        the swing's foothold correction ``corr`` (m), early-contact lift (hip ``dh``, knee ``dk``,
        ankle -(dh + dk), rad) and the stance ankle's give ``da`` (rad) applied."""
        p = self.plan
        a, b = int(p.starts[j]), int(p.ends[j])
        if tau > p.t[b] and j < len(p.starts) - 1:
            r = self.ref[b].copy()
            r[: self.na] += self.vq[b - 1] * (tau - p.t[b])
            r[self.na: 2 * self.na] = self.vq[b - 1]
            r[2 * self.na:] = self.ref[b - 1, 2 * self.na:]
        else:
            i = min(max(bisect.bisect_right(self.t_list, tau) - 1, a), max(a, b - 1))
            if self.hold == "zoh" or i >= b:
                r = self.ref[i]
            else:
                w = (tau - p.t[i]) / (p.t[i + 1] - p.t[i])
                r = (1 - w) * self.ref[i] + w * self.ref[i + 1]
        if corr and p.side[j] >= 0 and p.reach[j] and j < len(p.starts) - 1:
            r = self._corrected(r, tau, j, corr)
        if dh or dk:
            swing = SIDES[1 - int(p.side[j])]
            r = r.copy()
            r[self.col[f"{swing}_hip"]] += dh
            r[self.col[f"{swing}_knee"]] += dk
            r[self.col[f"{swing}_ankle"]] -= dh + dk
        if da:
            r = r.copy()
            r[self.col[f"{SIDES[int(p.side[j])]}_ankle"]] += da
        return r

    def _corrected(self, r: np.ndarray, tau: float, j: int, corr: float) -> np.ndarray:
        """The swing foot reaching ``corr`` m further at touchdown: its hip turned by corr / reach
        and its ankle back by as much (the foot's pitch unchanged), blended in over the step."""
        p = self.plan
        ta, tb = p.t[p.starts[j]], p.t[p.ends[j]]
        w = min(max((tau - ta) / max(tb - ta, 1e-9), 0.0), 1.0)
        dq = (3 * w * w - 2 * w * w * w) * corr / p.reach[j]
        swing = SIDES[1 - int(p.side[j])]
        r = r.copy()
        r[self.col[f"{swing}_hip"]] += dq
        r[self.col[f"{swing}_ankle"]] -= dq
        return r
