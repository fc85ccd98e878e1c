"""The default initial guess: a kinematic walk through the footholds, made consistent.

The base moves at the target speed at a constant hip height; the stance foot stands
flat on the centre of its tread; the swing foot follows a smooth arc between its
footholds, clearing the higher tread by the apex height; both legs are solved by
planar two-link inverse kinematics with the foot kept level.  Velocities come from
finite differences, then inputs and stance forces from a least-squares fit of the
dynamics at every knot, and impulses from the impact equation, so the solver starts
close to feasible.
"""

from __future__ import annotations

import numpy as np
from gaitlib.generator.rows import IMPULSE_SCALE, N_ROWS
from gaitlib.generator.transcription import Dircon

HIP_HEIGHT = 0.70  # m above the stance tread (legs are 0.75 m: knees bent)
SWING_APEX = 0.07  # m above the higher of the two treads of a swing


def _leg_ik(robot, hip: np.ndarray, ankle: np.ndarray, pitch: float) -> tuple[float, float, float]:
    """Joint angles (hip, knee, ankle) putting the ankle at ``ankle`` with the foot level."""
    l1, l2, _ = robot.leg_lengths
    d = ankle - hip
    r = np.clip(np.hypot(*d), 0.2, l1 + l2 - 1e-3)
    knee = np.arccos(np.clip((r**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    phi = np.arctan2(-d[0], -d[1])  # leg direction from straight down, positive backwards
    beta = np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
    th1 = phi - beta
    return th1 - pitch, knee, -(th1 + knee)


def _smooth(s: np.ndarray) -> np.ndarray:
    return s - np.sin(2 * np.pi * s) / (2 * np.pi)


def default_guess(d: Dircon) -> dict[str, np.ndarray]:
    """Values for every decision variable group of ``d`` (see ``set_guess``)."""
    T, stride, xf, zf, z_step = _kinematic_timing(d)
    T_modes = np.array([T / 4, T / 2, T / 4])
    h = T_modes / np.array([p.knots - 1 for p in d.plans], dtype=float)
    # Knot times.
    t = np.concatenate([np.linspace(0, T_modes[m], d.plans[m].knots) + T_modes[:m].sum() for m in range(3)])
    q = _kinematic_walk(d, t, T, stride, xf, zf, z_step)
    # Velocities and accelerations by finite differences within each mode.
    v = np.zeros_like(q)
    vd = np.zeros_like(q)
    for m, p in enumerate(d.plans):
        sl = slice(d.first[m], d.first[m] + p.knots)
        v[sl] = np.gradient(q[sl], t[sl], axis=0)
        vd[sl] = np.gradient(v[sl], t[sl], axis=0)
    v[-1] = v[0]
    u, lam = _fit_dynamics(d, q, v, vd)
    lam_c = np.array([(lam[a] + lam[b]) / 2 for a, b in d.intervals])
    Lam = _fit_impulses(d, q, v)
    slack = [np.array([row.s_target if row.s_target is not None else 0.5 * (row.s_lo + row.s_hi) for row in p.rows])
             for p in d.plans]
    return dict(q=q, v=v, vd=vd, u=u, lam=lam, lam_c=lam_c, gam=np.zeros_like(lam_c), h=h, xf=xf, Lam=Lam,
                stride=np.array([stride]), slack=slack)


def _kinematic_timing(d: Dircon) -> tuple[float, float, np.ndarray, np.ndarray, float]:
    """(duration, stride, foothold x and z per mode, rise per step) of the kinematic walk."""
    spec = d.spec
    period = spec.terrain.period()
    lo, hi = spec.duration
    if period is None:
        T = float(np.clip(1.0, lo, hi)) if lo <= 1.0 <= hi else 0.5 * (lo + hi)
        stride = spec.speed * T
        xf = np.array([0.0, stride / 2, stride])
        zf = np.zeros(3)
        z_step = 0.0
    else:
        stride = 2 * period[0]
        T = float(np.clip(stride / spec.speed, lo, hi))
        xf = np.array([np.clip(np.mean(p.safe), *p.safe) for p in d.plans])
        zf = np.array([p.tread_z for p in d.plans])
        z_step = period[1]
    return T, stride, xf, zf, z_step


def _kinematic_walk(d: Dircon, t: np.ndarray, T: float, stride: float, xf: np.ndarray, zf: np.ndarray,
                    z_step: float) -> np.ndarray:
    """Configurations at the knot times ``t``: the base at the target speed and hip height,
    the stance foot flat on its foothold, the swing foot on its arc (two-link IK per leg)."""
    r = d.robot
    toe_x = float(np.array(r.f_points(np.zeros(r.nq))).ravel()[0])
    centre_from_ankle = toe_x - r.foot_geometry["length"] / 2
    ankle_z = -float(np.array(r.f_points(np.zeros(r.nq))).ravel()[1]) - r.leg_lengths[0] - r.leg_lengths[1]

    # Footholds of every foot over time: tread index i at x_i, z_i (extend periodically).
    def foothold(i: int) -> tuple[float, float]:
        if 0 <= i <= 2:
            return xf[i], zf[i]
        base_i = i % 2  # treads repeat every two steps (one stride)
        shift = (i - base_i) // 2
        return xf[base_i] + shift * stride, zf[base_i] + shift * 2 * z_step

    q = np.zeros((d.K, r.nq))
    for k in range(d.K):
        tk, m = t[k], d.mode_of[k]
        pitch = 0.0
        xb = xf[0] - centre_from_ankle + stride * tk / T
        zb = zf[0] + HIP_HEIGHT + 2 * z_step * tk / T
        q[k, :3] = (xb, zb, pitch)
        # Which tread each foot is on / swinging between at time tk (left stands on even treads).
        for side in ("left", "right"):
            stance_now = d.plans[m].stance == side
            if stance_now:
                fx, fz = foothold(m)
            else:
                # Swing from tread m-1 to m+1 between the touchdowns at the ends of its swing.
                t0 = -T / 4 if m == 0 else (T / 4 if m == 1 else 3 * T / 4)
                s = np.clip((tk - t0) / (T / 2), 0.0, 1.0)
                (x0, z0), (x1, z1) = foothold(m - 1), foothold(m + 1)
                fx = x0 + (x1 - x0) * _smooth(np.array(s))
                apex = max(z0, z1) + SWING_APEX - 0.5 * (z0 + z1)
                fz = z0 + (z1 - z0) * _smooth(np.array(s)) + apex * np.sin(np.pi * s)
            ankle = np.array([fx - centre_from_ankle, fz + ankle_z])
            ih = r.q_index(f"{side}_hip")
            q[k, ih : ih + 3] = _leg_ik(r, np.array([xb, zb]), ankle, pitch)
    return q


def _fit_dynamics(d: Dircon, q: np.ndarray, v: np.ndarray, vd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and stance forces: least squares of B u + J^T lam mg = ID(q, v, vd), clipped."""
    r = d.robot
    u = np.zeros((d.K, r.nu))
    lam = np.zeros((d.K, N_ROWS))
    for k in range(d.K):
        side = d.plans[d.mode_of[k]].stance
        _, J = d.rows.stance_fun[side](q[k])
        tau = np.array(r.f_inverse_dynamics(q[k], v[k], vd[k])).ravel()
        A = np.hstack([r.B, np.asarray(J).T * r.mg])
        sol = np.linalg.lstsq(A, tau, rcond=None)[0]
        u[k] = np.clip(sol[: r.nu], -0.9 * r.u_max, 0.9 * r.u_max)
        lam[k] = sol[r.nu :]
        lam[k, 1:] = np.clip(lam[k, 1:], 0.0, 2.0)
        lam[k, 0] = np.clip(lam[k, 0], -0.5 * r.friction * lam[k, 1:].sum(), 0.5 * r.friction * lam[k, 1:].sum())
    u[-1] = u[0]
    return u, lam


def _fit_impulses(d: Dircon, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Touchdown impulses: least squares of the impact equation, normals clipped >= 0."""
    r = d.robot
    Lam = np.zeros((len(d.impacts), N_ROWS))
    for i, k in enumerate(d.impacts):
        side = d.plans[d.mode_of[k + 1]].stance
        _, J = d.rows.stance_fun[side](q[k])
        M = np.asarray(r.f_mass_matrix(q[k]))
        Lam[i] = np.linalg.lstsq(np.asarray(J).T * r.mg * IMPULSE_SCALE, M @ (v[k + 1] - v[k]), rcond=None)[0]
        Lam[i, 1:] = np.clip(Lam[i, 1:], 0.0, None)
    return Lam


def set_guess(d: Dircon, g: dict[str, np.ndarray]) -> np.ndarray:
    """An initial-guess vector for ``d.prog`` from a dict of variable groups."""
    x0 = np.zeros(d.prog.num_vars())
    def put(vars_, vals):
        vars_ = np.asarray(vars_).ravel()
        if vars_.size:
            x0[d.prog.FindDecisionVariableIndices(vars_)] = np.asarray(vals, dtype=float).ravel()
    for k in range(d.K):
        put(d.q[k], g["q"][k])
    for name in ("v", "vd", "u", "lam", "lam_c", "gam", "Lam"):
        put(getattr(d, name), g[name])
    put(d.h, g["h"])
    put(d.xf, g["xf"])
    put([d.stride], g["stride"])
    for s, val in zip(d.slack, g["slack"]):
        put(s, val)
    return x0


def _kinematic_change(d: Dircon, result, g0: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """The change of the default (kinematic) guess from the neighbour's spec to ``d``'s, on
    ``d``'s knots: a first-order prediction of how the solution moves with the terrain and
    speed (footholds, stride, tread heights).  None when the neighbour's program cannot be
    laid out like ``d``'s."""
    from gaitlib.generator.spec import GaitSpec

    try:
        spec0 = result.spec if isinstance(result.spec, GaitSpec) else GaitSpec.from_dict(result.spec)
        d0 = Dircon(spec0.with_(knots=d.spec.knots), d.robot)
    except (ValueError, TypeError, KeyError):  # a stored spec this version cannot state: no prediction
        return None
    if d0.K != d.K or [p.stance for p in d0.plans] != [p.stance for p in d.plans]:
        return None
    g_old = default_guess(d0)
    return {k: g0[k] - g_old[k] for k in ("q", "xf")}


def guess_from_result(d: Dircon, result, predict: bool = True) -> dict[str, np.ndarray]:
    """A warm start for ``d`` from a solved neighbour (a GaitResult or a stored Gait).

    Knot arrays are copied when the mode knot counts match and resampled per mode in
    normalized time otherwise; each mode keeps the neighbour's share of the gait's
    duration, rescaled to ``d``'s (velocities and accelerations with it); slacks clipped.
    With ``predict`` (the default), the configurations and footholds move by the change
    of the kinematic default guess between the two specs (``_kinematic_change``), and the
    velocities by its time derivative: a speed step on flat ground or a gap step on piles
    then starts near its solution (BENCHMARKS.md: 46-202 SNOPT evaluations down to 17-27).
    Otherwise the base and footholds are shifted onto ``d``'s treads.
    """
    mode = np.asarray(result.mode)
    tt = np.asarray(result.t, dtype=float)
    q, v, vd, u, forces = (_per_mode(d, mode, tt, a)  # forces: (K, 4, 2) N
                           for a in (result.q, result.v, result.vdot, result.u, result.forces))
    g0 = default_guess(d)
    periodic = d.spec.terrain.period() is not None
    change = _kinematic_change(d, result, g0) if predict else None
    q, xf = _moved(d, result, q, g0, change)
    if periodic:
        xf = np.array([np.clip(x, *p.safe) for x, p in zip(xf, d.plans)])
    lam = _force_rows(d, forces)
    lam_c = np.array([(lam[a] + lam[b]) / 2 for a, b in d.intervals])
    Lam = _impulse_rows(d, result)
    n = np.array([p.knots - 1 for p in d.plans], dtype=float)
    T_src = float(tt[-1] - tt[0])
    lo, hi = d.spec.duration
    stride = float(g0["stride"][0]) if periodic else float(result.stride[0])
    T = float(np.clip(stride / d.spec.speed if d.spec.speed_mode == "equal" else T_src, lo, hi))
    if not periodic:  # the program's flat-ground footholds: first at the origin, equal steps
        stride = d.spec.speed * T if d.spec.speed_mode == "equal" else stride
        xf = np.array([0.0, stride / 2, stride])
    scale_t = T / T_src
    # Each mode keeps its share of the neighbour's duration (T0 + T2 = T1 holds for both).
    T_modes = np.array([tt[mode == m][-1] - tt[mode == m][0] for m in range(len(d.plans))]) * scale_t
    h = T_modes / n
    v = v / scale_t
    vd = vd / scale_t**2
    if change is not None:  # the velocities of the predicted change, per mode on the new knot times
        t_new = np.concatenate([np.linspace(0.0, T_modes[m], p.knots) for m, p in enumerate(d.plans)])
        for m, p in enumerate(d.plans):
            sl = slice(d.first[m], d.first[m] + p.knots)
            # (not the accelerations: a second finite difference of the change was seen to
            # cost SNOPT 2-5x the evaluations)
            v[sl] += np.gradient(change["q"][sl], t_new[sl], axis=0)
    return dict(q=q, v=v, vd=vd, u=u, lam=lam, lam_c=lam_c, gam=np.zeros_like(lam_c), h=h, xf=xf, Lam=Lam,
                stride=np.array([stride]), slack=_warm_slacks(d, result, g0["slack"]),
                duals=getattr(result, "duals", None))  # IPOPT: the neighbour's multipliers (generator.nlp)


def _per_mode(d: Dircon, mode: np.ndarray, tt: np.ndarray, arr) -> np.ndarray:
    """A neighbour's knot array on ``d``'s knots: copied per mode when the knot counts
    match, else resampled in the mode's normalized time."""
    rows = []
    for m, p in enumerate(d.plans):
        idx = np.flatnonzero(mode == m)
        src = np.asarray(arr)[idx]
        if len(idx) == p.knots:
            rows.append(src)
            continue
        s_src = (tt[idx] - tt[idx[0]]) / max(tt[idx[-1]] - tt[idx[0]], 1e-9)
        s_dst = np.linspace(0.0, 1.0, p.knots)
        flat = src.reshape(len(idx), -1)
        res = np.column_stack([np.interp(s_dst, s_src, flat[:, j]) for j in range(flat.shape[1])])
        rows.append(res.reshape((p.knots,) + src.shape[1:]))
    return np.concatenate(rows)


def _moved(d: Dircon, result, q: np.ndarray, g0: dict[str, np.ndarray],
           change: dict[str, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """(q, foothold x) of the neighbour moved by the predicted ``change``, or else shifted
    onto ``d``'s footholds (same tread indices, new terrain geometry)."""
    src_xf = np.asarray(result.footholds)[:, 0]
    if change is not None:
        return q + change["q"], src_xf + change["xf"]
    periodic = d.spec.terrain.period() is not None
    dx = g0["xf"][0] - src_xf[0] if periodic else 0.0
    q[:, 0] += dx
    dz = np.array([p.tread_z for p in d.plans]) - np.asarray(result.footholds)[:, 1]
    for m in range(len(d.plans)):
        sl = slice(d.first[m], d.first[m] + d.plans[m].knots)
        q[sl, 1] += dz[m]
    return q, src_xf + dx


def _force_rows(d: Dircon, forces: np.ndarray) -> np.ndarray:
    """Per-point forces (K, 4, 2) in N -> the stance rows (t, n_toe, n_heel) in units of m g."""
    lam = np.zeros((d.K, N_ROWS))
    for k in range(d.K):
        side = d.plans[d.mode_of[k]].stance
        i = 0 if side == "left" else 2
        f = forces[k]
        lam[k] = np.array([f[i, 0] + f[i + 1, 0], f[i, 1], f[i + 1, 1]]) / d.robot.mg
    return lam


def _impulse_rows(d: Dircon, result) -> np.ndarray:
    """The neighbour's per-point impulses -> the impact rows (units of m g x IMPULSE_SCALE)."""
    Lam = np.zeros((len(d.impacts), N_ROWS))
    for i, imp in enumerate(np.asarray(result.impulses)[: len(d.impacts)]):
        side = d.plans[d.mode_of[d.impacts[i] + 1]].stance
        j = 0 if side == "left" else 2
        Lam[i] = np.array([imp[j, 0] + imp[j + 1, 0], imp[j, 1], imp[j + 1, 1]]) / (d.robot.mg * IMPULSE_SCALE)
    return Lam


def _warm_slacks(d: Dircon, result, defaults: list[np.ndarray]) -> list[np.ndarray]:
    """The neighbour's slacks by row name (the default guess's where it has none), clipped."""
    slack = []
    for p, s_default in zip(d.plans, defaults):
        vals = []
        for j, row in enumerate(p.rows):
            key = f"mode{p.index}_riser{j}"
            val = getattr(result, "slacks", {}).get(key, s_default[j]) if hasattr(result, "slacks") else s_default[j]
            vals.append(float(np.clip(val, row.s_lo, row.s_hi)))
        slack.append(np.array(vals))
    return slack
