"""Restore a solved gait as continuous trajectories and sample it (default 100 Hz).

States use Drake's cubic Hermite splines through the knots (q with derivative v, v
with derivative vdot): on each interval that is exactly the Hermite-Simpson cubic the
solver enforced, so the collocation points are reproduced.  Inputs use a first-order
hold (the transcription's u_c = (u_k + u_k+1)/2).  Contact forces use a first-order
hold through the knot forces *and* the collocation-point forces lambda_c, which keeps
the dynamics residual between knots small (METHOD.md pitfalls).  Each mode is its own
spline: velocities jump at the touchdowns; a sample at a touchdown time takes the
post-impact mode.  Both return a ``library.trajectory.Trajectory``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gaitlib.library.trajectory import Trajectory, modes_at
from pydrake.trajectories import PiecewisePolynomial

DEFAULT_RATE_HZ = 100.0


@dataclass
class ModeSplines:
    t0: float
    t1: float
    q: PiecewisePolynomial
    v: PiecewisePolynomial
    u: PiecewisePolynomial
    forces: PiecewisePolynomial  # 8 rows: (t, n) of left toe, left heel, right toe, right heel


def mode_splines(result) -> list[ModeSplines]:
    out = []
    for m in range(len(result.stance)):
        idx = np.flatnonzero(result.mode == m)
        t = result.t[idx]
        q, v, vd, u = result.q[idx], result.v[idx], result.vdot[idx], result.u[idx]
        qs = PiecewisePolynomial.CubicHermite(t, q.T, v.T)
        vs = PiecewisePolynomial.CubicHermite(t, v.T, vd.T)
        us = PiecewisePolynomial.FirstOrderHold(t, u.T)
        # Forces through knots and collocation midpoints.
        ci = np.flatnonzero(np.isin(result.interval_knot, idx))
        tf = np.concatenate([t, 0.5 * (result.t[result.interval_knot[ci]] + result.t[result.interval_knot[ci] + 1])])
        ff = np.concatenate([result.forces[idx].reshape(len(idx), -1), result.forces_c[ci].reshape(len(ci), -1)])
        order = np.argsort(tf, kind="stable")
        fs = PiecewisePolynomial.FirstOrderHold(tf[order], ff[order].T)
        out.append(ModeSplines(float(t[0]), float(t[-1]), qs, vs, us, fs))
    return out


def evaluate(result, times: np.ndarray, splines: list[ModeSplines] | None = None,
             rate_hz: float | None = None) -> Trajectory:
    """The gait restored at ``times`` (post-impact at touchdowns), with ``result``'s names and
    hybrid structure; ``splines`` are ``mode_splines(result)`` when already built."""
    splines = mode_splines(result) if splines is None else splines
    times = np.asarray(times, dtype=float)
    n = len(times)
    nq = splines[0].q.rows()
    q, v, vdot = np.zeros((n, nq)), np.zeros((n, nq)), np.zeros((n, nq))
    u, forces = np.zeros((n, splines[0].u.rows())), np.zeros((n, 4, 2))
    touchdowns = np.array([s.t0 for s in splines[1:]])
    modes = modes_at(touchdowns, times)
    vdots = [s.v.derivative(1) for s in splines]
    for i, (tt, m) in enumerate(zip(times, modes)):
        s = splines[m]
        tt = min(max(tt, s.t0), s.t1)
        q[i] = s.q.value(tt).ravel()
        v[i] = s.v.value(tt).ravel()
        vdot[i] = vdots[m].value(tt).ravel()
        u[i] = s.u.value(tt).ravel()
        forces[i] = s.forces.value(tt).reshape(4, 2)
    return Trajectory(times, q, v, vdot, u, forces, q_names=list(result.q_names), u_names=list(result.u_names),
                      contact_names=list(result.contact_names), stance=list(result.stance), touchdowns=touchdowns,
                      mode=modes, rate_hz=rate_hz)


def sample(result, rate_hz: float = DEFAULT_RATE_HZ) -> Trajectory:
    """The gait sampled at ``rate_hz`` from its start; the end instant is always included
    (so the last interval is shorter when the duration is not a multiple of 1/rate)."""
    if not np.isfinite(rate_hz) or not 1.0 <= rate_hz <= 10000.0:
        raise ValueError(f"rate_hz = {rate_hz} is outside the valid range [1, 10000]")
    T = result.t[-1] - result.t[0]
    n = int(np.floor(T * rate_hz + 1e-9)) + 1
    times = result.t[0] + np.arange(n) / rate_hz
    if result.t[-1] - times[-1] > 1e-9:  # always end on the gait's last instant
        times = np.r_[times, result.t[-1]]
    return evaluate(result, times, rate_hz=float(rate_hz))
