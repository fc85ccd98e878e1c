"""Restore a solved gait as continuous trajectories and sample it (default 100 Hz).

The trajectory is the library's exact one (``library.piecewise.PiecewiseTrajectory``, the
one implementation): per mode, q and v cubic Hermite through the knots (exactly the
Hermite-Simpson cubic the solver enforced, so the collocation points are reproduced), u
a first-order hold (the transcription's u_c = (u_k + u_k+1)/2), contact forces a
first-order hold through the knot forces *and* the collocation-point forces lambda_c,
which keeps the dynamics residual between knots small (METHOD.md pitfalls).  Velocities
jump at the touchdowns; a sample at a touchdown time takes the post-impact mode.
``mode_splines`` gives the same pieces as Drake ``PiecewisePolynomial``s per mode (the
independent check differentiates them).  ``evaluate`` and ``sample`` return a
``library.trajectory.Trajectory``.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def mode_splines(result) -> list[ModeSplines]:
    """Each mode's pieces as Drake splines (``PiecewiseTrajectory.to_drake()``'s ``modes``)."""
    exact = PiecewiseTrajectory.from_record(result)
    return [ModeSplines(p.start, p.end, d["q"], d["v"], d["u"], d["forces"])
            for p, d in zip(exact.modes, exact.to_drake()["modes"])]


def evaluate(result, times: np.ndarray, rate_hz: float | None = None) -> Trajectory:
    """The gait restored at ``times`` (post-impact at touchdowns), with ``result``'s names and
    hybrid structure."""
    return PiecewiseTrajectory.from_record(result).sample(times, rate_hz=rate_hz)


def sample(result, rate_hz: float = DEFAULT_RATE_HZ) -> Trajectory:
    """The gait sampled at ``rate_hz`` from its start; the end instant is always included
    (so the last interval is shorter when the duration is not a multiple of 1/rate)."""
    return PiecewiseTrajectory.from_record(result).at(rate_hz)
