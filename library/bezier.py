"""Bezier coefficients of a gait per mode over phase, as HZD controllers store their gaits.

Per mode (one stance side), the six actuated joint angles are fitted as Bezier polynomials of
degree ``degree`` (5 by default) in a normalized phase ``s`` in [0, 1], by least squares on the
trajectory's samples, and the fit error is reported (per joint: max and RMS over those samples).

The phase variable is the one the every-gait-walks ``phase`` controller indexes its reference by
(``generator/control.py``): the hip's progress over the stance foot, ``theta = base_x -
foothold_x[m]`` (the stance foot's centre, ``footholds``), made monotone (a running maximum, as
the controller does), normalized per mode: ``s = (theta - theta_start) / (theta_end -
theta_start)``.  A mode whose hip progresses less than ``MIN_PROGRESS_M`` (standing) is fitted
over its time instead (``variable: "time"``, ``s = (t - start) / (end - start)``), as the
controller then runs on its clock.

``h(s) = sum_k alpha_k C(M, k) s^k (1 - s)^(M - k)``; ``coefficients[j]`` are joint j's
``alpha_0 .. alpha_M``.  Imports only numpy and the standard library.
"""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np
from gaitlib.library.trajectory import Trajectory

__all__ = ["DEFAULT_DEGREE", "DEGREE_RANGE", "MIN_PROGRESS_M", "bernstein", "check_degree", "evaluate", "fit", "phase"]

DEFAULT_DEGREE = 5
MIN_PROGRESS_M = 0.02  # m: generator.control.PhaseSettings.min_progress_m
DEGREE_RANGE = (1, 12)


def check_degree(degree: Any) -> int:
    """``degree`` as an int in ``DEGREE_RANGE`` (ValueError naming it otherwise)."""
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) \
            or not DEGREE_RANGE[0] <= degree <= DEGREE_RANGE[1]:
        raise ValueError(f"degree {degree!r} is outside the valid range [{DEGREE_RANGE[0]}, {DEGREE_RANGE[1]}]")
    return int(degree)


def bernstein(s: np.ndarray, degree: int) -> np.ndarray:
    """(len(s), degree + 1): the Bernstein basis at ``s``."""
    s = np.asarray(s, dtype=float)[:, None]
    k = np.arange(degree + 1)[None, :]
    binom = np.array([comb(degree, i) for i in range(degree + 1)], dtype=float)[None, :]
    return binom * s**k * (1.0 - s) ** (degree - k)


def evaluate(coefficients: Any, s: Any) -> np.ndarray:
    """(len(s), joints): the Bezier polynomials with ``coefficients`` (joints, degree + 1) at ``s``."""
    a = np.asarray(coefficients, dtype=float)
    return bernstein(np.asarray(s, dtype=float), a.shape[1] - 1) @ a.T


def phase(traj: Trajectory, footholds: Any, m: int) -> tuple[np.ndarray, np.ndarray, str, tuple[float, float]]:
    """(sample indices of mode ``m``, their s, the variable ("hip" or "time"), (start, end) of it)."""
    idx = np.flatnonzero(traj.mode == m)
    theta = np.maximum.accumulate(traj.q[idx, traj.q_names.index("base_x")] - float(np.asarray(footholds)[m, 0]))
    if theta[-1] - theta[0] >= MIN_PROGRESS_M:
        lo, hi, var, x = float(theta[0]), float(theta[-1]), "hip", theta
    else:
        lo, hi, var, x = float(traj.t[idx[0]]), float(traj.t[idx[-1]]), "time", traj.t[idx]
    return idx, (x - lo) / (hi - lo), var, (lo, hi)


def fit(traj: Trajectory, footholds: Any, degree: int = DEFAULT_DEGREE) -> dict[str, Any]:
    """The per-mode Bezier document (module docstring): ``degree``, ``joint_names``, ``phase``
    (how s is defined), ``modes[]`` (``mode``, ``stance``, ``variable``, ``theta_start``/``theta_end``
    (m, or s for time), ``start_s``/``end_s``, ``coefficients`` (joints x degree + 1, rad),
    ``max_error_rad``, ``rms_error_rad`` per joint, ``samples``) and the worst ``max_error_rad``."""
    degree = check_degree(degree)
    footholds = np.asarray(footholds, dtype=float)
    if footholds.shape != (traj.n_modes, 2):
        raise ValueError(f"footholds has shape {footholds.shape}, expected ({traj.n_modes}, 2): one per mode")
    joints = [traj.q_names.index(n) for n in traj.u_names]
    modes, t0 = [], float(traj.t[0])
    for m, side in enumerate(traj.stance):
        idx, s, var, (lo, hi) = phase(traj, footholds, m)
        if len(idx) < degree + 1:
            raise ValueError(f"mode {m} has {len(idx)} samples, fewer than the {degree + 1} coefficients of "
                             f"degree {degree}: export at a higher rate")
        y = traj.q[idx][:, joints]
        alpha, *_ = np.linalg.lstsq(bernstein(s, degree), y, rcond=None)
        err = evaluate(alpha.T, s) - y
        modes.append({"mode": m, "stance": side, "variable": var, "theta_start": lo, "theta_end": hi,
                      "start_s": float(traj.t[idx[0]]) - t0, "end_s": float(traj.t[idx[-1]]) - t0,
                      "coefficients": alpha.T.tolist(), "max_error_rad": np.abs(err).max(axis=0).tolist(),
                      "rms_error_rad": np.sqrt((err**2).mean(axis=0)).tolist(), "samples": len(idx)})
    return {"degree": int(degree), "joint_names": list(traj.u_names),
            "phase": "s = (theta - theta_start) / (theta_end - theta_start), theta = running max of "
                     "base_x - footholds[mode][0] (variable 'hip'; 'time': theta = t)",
            "modes": modes, "max_error_rad": max(max(m["max_error_rad"]) for m in modes)}
