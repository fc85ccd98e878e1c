"""Restore a solved gait as continuous trajectories and sample it (default 100 Hz).

The trajectory is the library's exact one (``library.piecewise.PiecewiseTrajectory``, the
one implementation): per mode, q and v cubic Hermite through the knots (exactly the
Hermite-Simpson cubic the solver enforced, so the collocation points are reproduced), u
a first-order hold (the transcription's u_c = (u_k + u_k+1)/2), contact forces a
first-order hold through the knot forces *and* the collocation-point forces lambda_c,
which keeps the dynamics residual between knots small (METHOD.md pitfalls).  Velocities
jump at the touchdowns; a sample at a touchdown time takes the post-impact mode.
``to_drake`` gives the same pieces as Drake ``PiecewisePolynomial``s, over the whole gait
and per mode (``mode_splines``: the independent check differentiates them).  ``evaluate`` and ``sample`` return a
``library.trajectory.Trajectory``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from gaitlib.library.piecewise import PiecewiseTrajectory
from gaitlib.library.trajectory import Trajectory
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


def to_drake(traj: PiecewiseTrajectory) -> dict[str, Any]:
    """A gait's exact trajectory (``Gait.trajectory()``, ``PiecewiseTrajectory.from_record``) as
    Drake ``PiecewisePolynomial``s over the whole gait: ``q``, ``v``, ``vdot`` (v's derivative),
    ``u`` and ``forces`` (rows: contact x (x, z)).  Every knot time is a break, the impacts too
    (a time on one evaluates post-impact, as Drake takes the piece that starts there);
    ``modes`` holds the same per mode."""
    modes = [{"q": PiecewisePolynomial.CubicHermite(p.t, p.q.T, p.v.T),
              "v": PiecewisePolynomial.CubicHermite(p.t, p.v.T, p.vdot.T),
              "u": PiecewisePolynomial.FirstOrderHold(p.t, p.u.T),
              "forces": PiecewisePolynomial.FirstOrderHold(p.force_t, p.forces.T)} for p in traj.modes]
    for d in modes:
        d["vdot"] = d["v"].derivative(1)
    out: dict[str, Any] = {"modes": modes}
    for key in ("q", "v", "vdot", "u", "forces"):
        whole = copy.copy(modes[0][key])
        for d in modes[1:]:
            whole.ConcatenateInTime(d[key])
        out[key] = whole
    return out


def mode_splines(result) -> list[ModeSplines]:
    """Each mode's pieces as Drake splines (``to_drake``'s ``modes``)."""
    exact = PiecewiseTrajectory.from_record(result)
    return [ModeSplines(p.start, p.end, d["q"], d["v"], d["u"], d["forces"])
            for p, d in zip(exact.modes, to_drake(exact)["modes"])]


def evaluate(result, times: np.ndarray, rate_hz: float | None = None) -> Trajectory:
    """The gait restored at ``times`` (post-impact at touchdowns), with ``result``'s names and
    hybrid structure."""
    return PiecewiseTrajectory.from_record(result).sample(times, rate_hz=rate_hz)


def sample(result, rate_hz: float = DEFAULT_RATE_HZ) -> Trajectory:
    """The gait sampled at ``rate_hz`` from its start; the end instant is always included
    (so the last interval is shorter when the duration is not a multiple of 1/rate)."""
    return PiecewiseTrajectory.from_record(result).at(rate_hz)
