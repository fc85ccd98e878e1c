"""A gait's exact trajectory: the piecewise polynomials the solver's transcription enforced.

``PiecewiseTrajectory`` is rebuilt from a gait's knots (a stored ``Gait``, a solver's
``GaitResult``: any record with ``t``, ``mode``, ``q``, ``v``, ``vdot``, ``u``, ``forces``,
``interval_knot``, ``forces_c``, ``stance`` and the names), one piece list per mode, the
impacts (the start of every mode after the first) as breaks:

* q: cubic Hermite through the mode's knots with derivative v; v: cubic Hermite with
  derivative vdot (vdot is that spline's derivative).  On each interval this is exactly
  the Hermite-Simpson cubic the solver enforced, so the collocation points are reproduced.
* u: first-order hold through the knots (the transcription's ``u_c = (u_k + u_k+1) / 2``).
* forces: first-order hold through the knot forces *and* the collocation-point forces
  (``collocation/forces`` at the interval midpoints), which keeps the dynamics residual
  between knots at the solver's level (METHOD.md pitfalls).

A time on a touchdown instant takes the post-impact mode; times outside the gait are
clamped to its ends.  ``sample(times)`` and ``at(rate_hz)`` give a ``Trajectory``.
``generator.restore`` builds a solve's samples with this module, and its ``to_drake(traj)``
gives the same pieces as Drake ``PiecewisePolynomial``s (there, since ``library/`` never
imports Drake, not even lazily: ARCHITECTURE.md).

Imports only numpy and the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gaitlib.library.trajectory import Trajectory, modes_at

__all__ = ["RATE_RANGE", "ModePieces", "PiecewiseTrajectory", "uniform_times"]

RATE_RANGE = (1.0, 10000.0)  # Hz: the rates ``at`` samples at


def uniform_times(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    """``t0 + i / rate_hz`` up to ``t1``, and ``t1`` itself (so the last step may be shorter)."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)) or not np.isfinite(rate_hz) \
            or not RATE_RANGE[0] <= rate_hz <= RATE_RANGE[1]:
        raise ValueError(f"rate_hz = {rate_hz!r} is outside the valid range [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9)) + 1
    times = t0 + np.arange(n) / rate_hz
    if t1 - times[-1] > 1e-9:
        times = np.r_[times, t1]
    return times


def _segments(breaks: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The piece of each time: [break_i, break_i+1), the last piece closed (Drake's rule)."""
    return np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)


def _hermite(breaks: np.ndarray, y: np.ndarray, dy: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cubic Hermite spline through (breaks, y) with slopes dy, and its time derivative, at t."""
    i = _segments(breaks, t)
    h = (breaks[i + 1] - breaks[i])[:, None]
    s = ((t - breaks[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    y0, y1, m0, m1 = y[i], y[i + 1], dy[i] * h, dy[i + 1] * h
    val = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * m1
    der = ((6 * s2 - 6 * s) * (y0 - y1) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1) / h
    return val, der


def _hold(breaks: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The first-order hold (piecewise linear) through (breaks, y), at t."""
    i = _segments(breaks, t)
    w = ((t - breaks[i]) / (breaks[i + 1] - breaks[i]))[:, None]
    return (1.0 - w) * y[i] + w * y[i + 1]


@dataclass(frozen=True)
class ModePieces:
    """The pieces of one mode: its knots (strictly increasing times) and the force breaks
    (knots and collocation midpoints, sorted); forces flattened to (n, contacts x 2)."""

    t: np.ndarray  # (k,) s
    q: np.ndarray  # (k, nq)
    v: np.ndarray  # (k, nq)
    vdot: np.ndarray  # (k, nq)
    u: np.ndarray  # (k, nu)
    force_t: np.ndarray  # (k + c,) s
    forces: np.ndarray  # (k + c, 8)

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])


def mode_pieces(rec: Any, m: int) -> ModePieces:
    """The pieces of mode ``m`` of a record with knot arrays (ValueError naming what is wrong)."""
    idx = np.flatnonzero(np.asarray(rec.mode) == m)
    if idx.size < 2:
        raise ValueError(f"mode {m} has {idx.size} knot(s): a piecewise trajectory needs at least 2 per mode")
    t = np.asarray(rec.t, dtype=float)[idx]
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"the knot times of mode {m} are not strictly increasing")
    ik = np.asarray(rec.interval_knot, dtype=np.int64)
    ci = np.flatnonzero(np.isin(ik, idx))
    all_t = np.asarray(rec.t, dtype=float)
    tf = np.concatenate([t, 0.5 * (all_t[ik[ci]] + all_t[ik[ci] + 1])])
    forces = np.asarray(rec.forces, dtype=float)
    ff = np.concatenate([forces[idx].reshape(len(idx), -1),
                         np.asarray(rec.forces_c, dtype=float)[ci].reshape(len(ci), -1)])
    order = np.argsort(tf, kind="stable")
    as_f = lambda a: np.asarray(a, dtype=float)[idx]
    return ModePieces(t, as_f(rec.q), as_f(rec.v), as_f(rec.vdot), as_f(rec.u), tf[order], ff[order])


class PiecewiseTrajectory:
    """A gait's exact trajectory (see the module docstring); build it with ``from_record``."""

    def __init__(self, modes: list[ModePieces], q_names: list[str], u_names: list[str],
                 contact_names: list[str], stance: list[str]) -> None:
        if not modes or len(modes) != len(stance):
            raise ValueError(f"{len(modes)} modes of pieces but {len(stance)} stance sides")
        self.modes, self.stance = modes, [str(s) for s in stance]
        self.q_names, self.u_names = [str(n) for n in q_names], [str(n) for n in u_names]
        self.contact_names = [str(n) for n in contact_names]
        self.touchdowns = np.array([p.start for p in modes[1:]], dtype=float)

    @classmethod
    def from_record(cls, rec: Any) -> PiecewiseTrajectory:
        """From a record with knot arrays (``Gait``, ``GaitResult``); ValueError when it has none."""
        if getattr(rec, "t", None) is None or getattr(rec, "q", None) is None or not len(rec.stance):
            raise ValueError("this gait has no knot arrays: it has no trajectory")
        modes = [mode_pieces(rec, m) for m in range(len(rec.stance))]
        return cls(modes, list(rec.q_names), list(rec.u_names), list(rec.contact_names), list(rec.stance))

    @property
    def start(self) -> float:
        return self.modes[0].start

    @property
    def end(self) -> float:
        return self.modes[-1].end

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def breaks(self) -> np.ndarray:
        """Every knot time once (each impact once): the breaks of q, v and u over the whole gait."""
        return np.concatenate([self.modes[0].t] + [p.t[1:] for p in self.modes[1:]])

    def sample(self, times: Any, rate_hz: float | None = None) -> Trajectory:
        """The trajectory at ``times`` (post-impact at a touchdown), as a ``Trajectory``."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        n, nq, nu, nc = len(times), len(self.q_names), len(self.u_names), len(self.contact_names)
        q, v, vdot = np.empty((n, nq)), np.empty((n, nq)), np.empty((n, nq))
        u, forces = np.empty((n, nu)), np.empty((n, nc * 2))
        modes = modes_at(self.touchdowns, times)
        for m, p in enumerate(self.modes):
            sel = np.flatnonzero(modes == m)
            if sel.size == 0:
                continue
            tt = np.clip(times[sel], p.start, p.end)
            q[sel] = _hermite(p.t, p.q, p.v, tt)[0]
            v[sel], vdot[sel] = _hermite(p.t, p.v, p.vdot, tt)
            u[sel] = _hold(p.t, p.u, tt)
            forces[sel] = _hold(p.force_t, p.forces, tt)
        return Trajectory(times, q, v, vdot, u, forces.reshape(n, nc, 2), q_names=self.q_names,
                          u_names=self.u_names, contact_names=self.contact_names, stance=self.stance,
                          touchdowns=self.touchdowns, mode=modes, rate_hz=rate_hz)

    def at(self, rate_hz: float) -> Trajectory:
        """The trajectory sampled at ``rate_hz`` from its start, the end instant included."""
        return self.sample(uniform_times(self.start, self.end, rate_hz), rate_hz=float(rate_hz))

    __call__ = sample

    def __repr__(self) -> str:
        return (f"PiecewiseTrajectory({len(self.modes)} modes {self.stance}, "
                f"[{self.start:.6g}, {self.end:.6g}] s, touchdowns {self.touchdowns.round(6).tolist()})")
