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
clamped to its ends.  ``sample(times)`` and ``at(rate_hz)`` give a ``Trajectory``: the interface
of every ``CallableTrajectory`` (a blend's too, ``interpolate.BlendTrajectory``, which is not a
polynomial: it evaluates its corners' exact trajectories with the same ``evaluate``, the one
batched Hermite / first-order-hold evaluator, and projects the result).
``generator.restore`` builds a solve's samples with this module, and its ``to_drake(traj)``
gives the same pieces as Drake ``PiecewisePolynomial``s (there, since ``library/`` never
imports Drake, not even lazily: ARCHITECTURE.md).

Imports only numpy and the standard library.
"""

from __future__ import annotations

import functools
import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from gaitlib.library.trajectory import Trajectory, modes_at

__all__ = ["RATE_RANGE", "CallableTrajectory", "Layout", "ModePieces", "PiecewiseTrajectory", "evaluate", "evaluate_each",
           "mode_pieces",
           "modes_and_times", "shared_trajectory", "uniform_times"]

RATE_RANGE = (1.0, 10000.0)  # Hz: the rates ``at`` samples at


def uniform_times(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    """``t0 + i / rate_hz`` up to ``t1``, the last one ``t1`` itself: appended when the last step
    falls more than 1e-9 of the span short of it (so the last step may be shorter, never
    degenerate), else put exactly on it.  ValueError naming ``rate_hz`` outside ``RATE_RANGE``."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)) or not np.isfinite(rate_hz) \
            or not RATE_RANGE[0] <= rate_hz <= RATE_RANGE[1]:
        raise ValueError(f"rate_hz = {rate_hz!r} is outside the valid range [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    span = t1 - t0
    n = math.floor(span * rate_hz + 1e-9)
    rel = np.minimum(np.arange(n + 1) / rate_hz, span)
    if span - rel[-1] > 1e-9 * max(1.0, span):
        rel = np.append(rel, span)
    else:
        rel[-1] = span
    times = t0 + rel
    times[-1] = t1
    return times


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


@dataclass(frozen=True, eq=False)  # identity equality and hash: ``_joined`` caches by the layouts themselves
class Layout:
    """A trajectory's pieces laid end to end for ``evaluate``: every mode's knots in order (an
    impact's time twice, once per mode), their (q, v, vdot, u) side by side, the force breaks
    likewise, and the index of each mode's first and last knot and force break."""

    t: np.ndarray  # (K,) s
    x: np.ndarray  # (K, 3 nq + nu): q, v, vdot, u
    first: np.ndarray  # (M,) index of each mode's first knot
    last: np.ndarray  # (M,) and of its last
    force_t: np.ndarray  # (F,) s
    forces: np.ndarray  # (F, contacts x 2)
    ffirst: np.ndarray  # (M,)
    flast: np.ndarray  # (M,)
    nq: int

    @property
    def bounds(self) -> np.ndarray:
        """(4, M) ``first``, ``last``, ``ffirst``, ``flast``."""
        return self._bounds

    def __post_init__(self) -> None:
        object.__setattr__(self, "_bounds", np.stack([self.first, self.last, self.ffirst, self.flast]))

    @classmethod
    def of(cls, modes: list[ModePieces]) -> Layout:
        sizes, fsizes = np.array([len(p.t) for p in modes]), np.array([len(p.force_t) for p in modes])
        first, ffirst = np.r_[0, np.cumsum(sizes)[:-1]], np.r_[0, np.cumsum(fsizes)[:-1]]
        return cls(t=np.concatenate([p.t for p in modes]),
                   x=np.concatenate([np.hstack([p.q, p.v, p.vdot, p.u]) for p in modes]),
                   first=first, last=first + sizes - 1, force_t=np.concatenate([p.force_t for p in modes]),
                   forces=np.concatenate([p.forces for p in modes]), ffirst=ffirst, flast=ffirst + fsizes - 1,
                   nq=modes[0].q.shape[1])


def _interval(t: np.ndarray, tau: np.ndarray, offset: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The left break of each ``tau[c]`` in its own ``t[c]``, shifted by ``offset[c]`` and clipped to
    its mode's [lo, hi - 1] (a time on an impact thus stays in the mode asked for)."""
    j = np.stack([np.searchsorted(tc, xc, side="right") for tc, xc in zip(t, tau)])
    j += offset[:, None] - 1
    np.maximum(j, lo, out=j)  # np.clip(j, lo, hi - 1), cheaper
    return np.minimum(j, hi - 1, out=j).reshape(-1)


@dataclass(frozen=True)
class _Joined:
    """Trajectories' layouts laid end to end (``evaluate``'s input), with each one's offsets."""

    t: np.ndarray  # (sum K,)
    x: np.ndarray
    force_t: np.ndarray
    forces: np.ndarray
    kof: np.ndarray  # (C,) each layout's first knot in ``t``
    fof: np.ndarray  # (C,) and first force break in ``force_t``
    bounds: np.ndarray  # (C, 4, M) the layouts' ``bounds`` shifted by their offsets
    knot_t: tuple[np.ndarray, ...]  # each layout's own ``t``
    force_ts: tuple[np.ndarray, ...]  # and ``force_t``


def _join(layouts: tuple[Layout, ...]) -> _Joined:
    """The layouts joined (``_joined``: cached)."""
    kof = np.cumsum([0] + [len(k.t) for k in layouts])[:-1]
    fof = np.cumsum([0] + [len(k.force_t) for k in layouts])[:-1]
    bounds = np.stack([k.bounds for k in layouts])
    bounds[:, :2] += kof[:, None, None]
    bounds[:, 2:] += fof[:, None, None]
    cat = (lambda a: a[0]) if len(layouts) == 1 else np.concatenate
    return _Joined(cat([k.t for k in layouts]), cat([k.x for k in layouts]), cat([k.force_t for k in layouts]),
                   cat([k.forces for k in layouts]), kof, fof, bounds, tuple(k.t for k in layouts),
                   tuple(k.force_t for k in layouts))


# several layouts joined, cached by their identity (a layout is immutable): a blend's corners are
# joined once while its cell is asked, not per lookup; bounded (it keeps its layouts alive)
_joined = functools.lru_cache(maxsize=256)(_join)


def evaluate(layouts: list[Layout], mode: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Trajectory ``c`` (``layouts[c]``) at its times ``tau[c]`` (C, N), each within mode ``mode``
    (N,: one for every trajectory; or (C, N): each its own): q and v cubic Hermite (slopes v and
    vdot), vdot the derivative of the v cubic, u and forces first-order holds (module docstring);
    arrays (C, N, ...), forces (C, N, contacts, 2).

    The one evaluator of exact trajectories: ``PiecewiseTrajectory.sample`` (C = 1) and the
    mode-aligned blend (``library.interpolate``: every corner in its own time at once) use it.
    ``tau`` must lie in its mode's span (``PiecewiseTrajectory.sample`` clamps it)."""
    n_c, n = tau.shape
    lay = _join(tuple(layouts)) if n_c == 1 else _joined(tuple(layouts))
    if mode.ndim == 1:
        bounds = lay.bounds[:, :, mode]  # (C, 4, N)
    else:  # each trajectory in its own mode
        bounds = lay.bounds[np.arange(n_c)[:, None], :, mode].transpose(0, 2, 1)
    j = _interval(lay.knot_t, tau, lay.kof, bounds[:, 0], bounds[:, 1])
    jf = _interval(lay.force_ts, tau, lay.fof, bounds[:, 2], bounds[:, 3])
    out = _pieces_at(lay, layouts[0].nq, j, jf, tau.reshape(-1))
    return {k: a.reshape(n_c, n, *((-1, 2) if k == "forces" else (-1,))) for k, a in out.items()}


def evaluate_each(layouts: list[Layout], modes: list[np.ndarray], taus: list[np.ndarray]) -> list[dict[str, np.ndarray]]:
    """``evaluate`` of trajectories asked at as many times each (``taus[c]`` (N_c,) within the modes
    ``modes[c]``): the same pieces in one evaluation, no time padded; arrays (N_c, ...) per trajectory,
    forces (N_c, contacts, 2).  ``library.stitch`` samples a route's gaits and transitions with it."""
    lay = _join(tuple(layouts)) if len(layouts) == 1 else _joined(tuple(layouts))
    sizes = [len(x) for x in taus]
    tau = np.concatenate(taus)
    bounds = np.concatenate([lay.bounds[c][:, m] for c, m in enumerate(modes)], axis=1)  # (4, sum N_c)
    j = np.concatenate([np.searchsorted(tc, x, side="right") for tc, x in zip(lay.knot_t, taus)])
    jf = np.concatenate([np.searchsorted(tc, x, side="right") for tc, x in zip(lay.force_ts, taus)])
    for idx, offset, lo, hi in ((j, lay.kof, bounds[0], bounds[1]), (jf, lay.fof, bounds[2], bounds[3])):
        idx += np.repeat(offset, sizes) - 1  # as ``_interval``
        np.maximum(idx, lo, out=idx)
        np.minimum(idx, hi - 1, out=idx)
    out = _pieces_at(lay, layouts[0].nq, j, jf, tau)
    ends = np.cumsum([0] + sizes)
    return [{k: a[i0:i1] if k != "forces" else a[i0:i1].reshape(i1 - i0, -1, 2) for k, a in out.items()}
            for i0, i1 in zip(ends[:-1].tolist(), ends[1:].tolist())]


def _pieces_at(lay: _Joined, nq: int, j: np.ndarray, jf: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    """The joined pieces at times ``tau`` (N,) in their knot intervals ``j`` and force intervals ``jf``
    (left breaks, indices into ``lay``): q, v, vdot, u (N, ...) and forces (N, contacts x 2)."""
    t, x, ft, fv = lay.t, lay.x, lay.force_t, lay.forces
    j1 = j + 1
    x0, x1 = x.take(j, axis=0), x.take(j1, axis=0)  # (q, v, vdot, u) at the interval's ends
    tj = t.take(j)
    h = (t.take(j1) - tj)[:, None]
    s = ((tau - tj) / h[:, 0])[:, None]
    s2 = s * s
    s3 = s2 * s
    qv = (2 * s3 - 3 * s2 + 1) * x0[:, :2 * nq]  # the terms summed in place, left to right
    qv += (s3 - 2 * s2 + s) * h * x0[:, nq:3 * nq]
    qv += (3 * s2 - 2 * s3) * x1[:, :2 * nq]
    qv += (s3 - s2) * h * x1[:, nq:3 * nq]
    vdot = (6 * s2 - 6 * s) / h * (x0[:, nq:2 * nq] - x1[:, nq:2 * nq])
    vdot += (3 * s2 - 4 * s + 1) * x0[:, 2 * nq:3 * nq]
    vdot += (3 * s2 - 2 * s) * x1[:, 2 * nq:3 * nq]
    u = (1.0 - s) * x0[:, 3 * nq:]
    u += s * x1[:, 3 * nq:]
    ftj = ft.take(jf)
    sf = ((tau - ftj) / (ft.take(jf + 1) - ftj))[:, None]
    forces = (1.0 - sf) * fv.take(jf, axis=0)
    forces += sf * fv.take(jf + 1, axis=0)
    return {"q": qv[:, :nq], "v": qv[:, nq:], "vdot": vdot, "u": u, "forces": forces}


class CallableTrajectory:
    """What every continuous trajectory of gaitlib offers (a gait's ``PiecewiseTrajectory``, a
    blend's ``interpolate.BlendTrajectory``): ``sample(times)`` (also ``traj(times)``) and
    ``at(rate_hz)`` give a ``Trajectory`` (a time on a touchdown is post-impact; times outside
    are clamped to the ends), ``mode_of`` and ``stance_of`` the hybrid structure at any time,
    ``start``, ``end``, ``duration``, ``touchdowns``, ``breaks`` and the names.  Subclasses set
    the attributes and implement ``sample``."""

    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    stance: list[str]
    touchdowns: np.ndarray  # (M - 1,) s

    @property
    def start(self) -> float:
        raise NotImplementedError

    @property
    def end(self) -> float:
        raise NotImplementedError

    @property
    def duration(self) -> float:
        return self.end - self.start

    def sample(self, times: Any, rate_hz: float | None = None) -> Trajectory:
        raise NotImplementedError

    def at(self, rate_hz: float) -> Trajectory:
        """The trajectory sampled at ``rate_hz`` from its start, the end instant included
        (ValueError naming ``rate_hz`` outside ``RATE_RANGE``)."""
        return self.sample(uniform_times(self.start, self.end, rate_hz), rate_hz=float(rate_hz))

    def __call__(self, times: Any, rate_hz: float | None = None) -> Trajectory:
        return self.sample(times, rate_hz)

    def mode_of(self, times: Any) -> np.ndarray:
        """The mode index of each of ``times`` (post-impact at a touchdown)."""
        return modes_at(self.touchdowns, times)

    def stance_of(self, times: Any) -> np.ndarray:
        """The stance side ("left"/"right") of each of ``times``."""
        return np.asarray(self.stance, dtype=object)[self.mode_of(times)]

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({len(self.stance)} modes {self.stance}, "
                f"[{self.start:.6g}, {self.end:.6g}] s, touchdowns {self.touchdowns.round(6).tolist()})")


class PiecewiseTrajectory(CallableTrajectory):
    """A gait's exact trajectory (see the module docstring); build it with ``from_record``."""

    def __init__(self, modes: list[ModePieces], q_names: list[str], u_names: list[str],
                 contact_names: list[str], stance: list[str]) -> None:
        if not modes or len(modes) != len(stance):
            raise ValueError(f"{len(modes)} modes of pieces but {len(stance)} stance sides")
        self.modes, self.stance = modes, [str(s) for s in stance]
        self.q_names, self.u_names = [str(n) for n in q_names], [str(n) for n in u_names]
        self.contact_names = [str(n) for n in contact_names]
        self.touchdowns = np.array([p.start for p in modes[1:]], dtype=float)
        self.layout = Layout.of(modes)
        self._starts = np.array([p.start for p in modes])
        self._ends = np.array([p.end for p in modes])
        self._start, self._end = float(self._starts[0]), float(self._ends[-1])  # read at every stitch step
        # (M - 1, nq) the configuration at each touchdown (the end of every mode but the last)
        self.touchdown_q = np.array([p.q[-1] for p in modes[:-1]]).reshape(len(modes) - 1, modes[0].q.shape[1])

    @classmethod
    def from_record(cls, rec: Any) -> PiecewiseTrajectory:
        """From a record with knot arrays (``Gait``, ``GaitResult``); ValueError when it has none."""
        if getattr(rec, "t", None) is None or getattr(rec, "q", None) is None or not len(rec.stance):
            raise ValueError("this gait has no knot arrays: it has no trajectory")
        modes = [mode_pieces(rec, m) for m in range(len(rec.stance))]
        return cls(modes, list(rec.q_names), list(rec.u_names), list(rec.contact_names), list(rec.stance))

    @property
    def start(self) -> float:
        return self._start

    @property
    def end(self) -> float:
        return self._end

    @property
    def mode_starts(self) -> np.ndarray:
        """(M,) the first knot time of each mode."""
        return self._starts

    @property
    def mode_ends(self) -> np.ndarray:
        """(M,) the last knot time of each mode."""
        return self._ends

    @property
    def breaks(self) -> np.ndarray:
        """Every knot time once (each impact once): the breaks of q, v and u over the whole gait."""
        return np.concatenate([self.modes[0].t] + [p.t[1:] for p in self.modes[1:]])

    def sample(self, times: Any, rate_hz: float | None = None) -> Trajectory:
        """The trajectory at ``times`` (post-impact at a touchdown), as a ``Trajectory``."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        modes, tau = modes_and_times(self, times)
        x = {k: a[0] for k, a in evaluate([self.layout], modes, tau[None]).items()}
        return Trajectory(times, x["q"], x["v"], x["vdot"], x["u"], x["forces"], q_names=self.q_names,
                          u_names=self.u_names, contact_names=self.contact_names, stance=self.stance,
                          touchdowns=self.touchdowns, mode=modes, rate_hz=rate_hz)


def modes_and_times(traj: PiecewiseTrajectory, times: Any) -> tuple[np.ndarray, np.ndarray]:
    """(the mode of each of ``times``, post-impact at a touchdown; each time clamped to its mode's
    knots): what ``evaluate`` takes for ``traj`` (its ``sample``; a batch of several, ``library.stitch``)."""
    times = np.atleast_1d(np.asarray(times, dtype=float))
    modes = traj.mode_of(times)
    return modes, np.clip(times, traj.mode_starts[modes], traj.mode_ends[modes])


_SHARED: dict[int, tuple[weakref.ref, PiecewiseTrajectory]] = {}


def shared_trajectory(rec: Any) -> PiecewiseTrajectory:
    """``PiecewiseTrajectory.from_record(rec)``, cached while ``rec`` lives: for shared, read-only
    records only (``Library.get_shared``: the blends' corners, the exports), never one that
    changes.  ValueError as ``from_record``."""
    hit = _SHARED.get(id(rec))
    if hit is not None and hit[0]() is rec:
        return hit[1]
    tr = PiecewiseTrajectory.from_record(rec)
    key = id(rec)
    _SHARED[key] = (weakref.ref(rec, lambda _r: _SHARED.pop(key, None)), tr)
    return tr
