"""Walks stitched from pieces: stretches of gaits and transitions, one after another, as one trajectory.

A ``Piece`` is a stretch ``[a, b]`` (s, from its trajectory's start) of one continuous trajectory:
a stored gait's exact trajectory (``Gait.trajectory()``), a blend's (``interpolate.BlendTrajectory``)
or a transition's.  A periodic piece (one with a ``stride``) runs past its trajectory's end into
the next strides, each moved by the stride: ``[0, 2 T]`` are two strides.  ``stitch`` places the
pieces one after another in time and space and samples them as one ``Walk`` (a ``Trajectory``):

* placement: a piece's base (``base_x``, ``base_z``) is moved by its ``shift``.  Unless it is given,
  the shift puts the stance foot of the piece's first mode on the foothold of the previous piece's
  last mode (the first piece is not moved): the foot that stands at the seam stays where it stands.
* seams: pieces meet at mid-stance (a stride boundary, a transition's ends), never at a touchdown,
  so the stance across a seam is one mode (``StitchError`` when the two sides disagree), and so is
  the stance across a periodic piece's stride boundary.  Modes are numbered along the whole walk;
  ``stance`` and ``footholds`` give each mode's side and foothold, ``touchdowns`` every touchdown.
* samples: uniform at ``rate_hz`` from 0, the end instant included (``piecewise.uniform_times``); a
  sample at a seam is the later piece's, one on a touchdown instant the post-impact state (as in
  every ``Trajectory``).  Each sample is its piece's exact trajectory at that time.
* junctions: at every seam and stride boundary, the state at the end of the earlier side and at the
  start of the later one, evaluated exactly (not from the samples): the largest jumps of q and v
  (with the coordinate), and of the standing foot's foothold.  A junction is not a touchdown: a
  continuous walk has jumps near zero there (a transition meets its gaits within its boundary
  tolerance, a blend's stride meets the next within what its projection leaves).

``generator.transition_sim`` walks A, T, B with this; ``library.route`` a whole route.
Imports only numpy and the standard library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library.piecewise import (
    CallableTrajectory,
    PiecewiseTrajectory,
    evaluate_each,
    modes_and_times,
    uniform_times,
)
from gaitlib.library.trajectory import Trajectory

__all__ = ["Junction", "Piece", "StitchError", "Walk", "stitch"]

FIELDS = ("q", "v", "vdot", "u", "forces")
SNAP_S = 1e-9  # s: a sample this close to a touchdown is put on it (post-impact, as its piece evaluates it)


class StitchError(ValueError):
    """Pieces that cannot follow one another (the stance at a seam differs, a span is empty or past a
    transition's ends); the message names the pieces."""


@dataclass
class Piece:
    """A stretch ``[a, b]`` of ``traj`` (see the module docstring).  ``footholds`` (M, 2): the stance
    foot's (x, z) in each mode of ``traj``; ``stride`` (dx, dz): periodic, else the piece must lie
    within the trajectory; ``shift`` (dx, dz) of its base, None: placed by ``stitch``."""

    traj: CallableTrajectory
    footholds: np.ndarray
    a: float
    b: float
    stride: np.ndarray | None = None
    shift: np.ndarray | None = None
    label: str = ""

    def __post_init__(self) -> None:
        self._period = float(self.traj.end - self.traj.start)  # the trajectory does not change
        self._touchdowns: tuple[tuple[float, float], list[tuple[float, int, float]]] | None = None
        self.footholds = np.asarray(self.footholds, dtype=float).reshape(-1, 2)
        self.stride = None if self.stride is None else np.asarray(self.stride, dtype=float).reshape(2)
        if len(self.footholds) != len(self.traj.stance):
            raise StitchError(f"piece {self.label!r}: {len(self.footholds)} footholds for "
                              f"{len(self.traj.stance)} modes")
        if not self.b > self.a:
            raise StitchError(f"piece {self.label!r} spans [{self.a:g}, {self.b:g}] s: it must last > 0 s")
        if self.stride is None and (self.a < -SNAP_S or self.b > self.period + SNAP_S):
            raise StitchError(f"piece {self.label!r} spans [{self.a:g}, {self.b:g}] s, beyond its "
                              f"{self.period:g} s (only a periodic piece runs on)")

    @property
    def period(self) -> float:
        return self._period

    @property
    def duration(self) -> float:
        return float(self.b - self.a)

    def _stride_at(self, u: float) -> int:
        """The stride index of the time ``u`` (0 for a non-periodic piece), as ``_times``."""
        return 0 if self.stride is None else math.floor(float(u) / self.period + 1e-12)

    def touchdowns(self) -> list[tuple[float, int, float]]:
        """(u, stride index, the trajectory's own touchdown time) of each touchdown strictly inside ``[a, b]``
        (in order; kept while ``a`` and ``b`` stay as they are)."""
        if self._touchdowns is not None and self._touchdowns[0] == (self.a, self.b):
            return self._touchdowns[1]
        td = np.asarray(self.traj.touchdowns, dtype=float).tolist()
        T, start, lo, hi = self.period, float(self.traj.start), float(self.a) + SNAP_S, float(self.b) - SNAP_S
        out = []
        for j in range(self._stride_at(self.a), self._stride_at(self.b) + 1):  # a few: Python floats, not numpy
            for tau in td:
                u = j * T + (tau - start)
                if lo < u < hi:
                    out.append((u, j, tau))
        self._touchdowns = ((self.a, self.b), out)
        return out

    def at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(stride index, trajectory time) of each ``u``."""
        return _times(np.asarray(u, dtype=float), self.period, self.traj.start, self.traj.end, self.stride is not None)

    def end(self) -> tuple[np.ndarray, np.ndarray]:
        """(stride index, trajectory time) of ``b`` seen from before it: at a stride boundary, the end of
        the stride that ends there (not the start of the next)."""
        if self.stride is None:
            return np.array([0]), np.array([min(self.traj.start + self.b, self.traj.end)])
        j = math.ceil(self.b / self.period - 1e-12) - 1
        return np.array([j]), np.array([min(self.traj.start + self.b - j * self.period, self.traj.end)])

    def modes(self) -> tuple[list[str], np.ndarray]:
        """The stance side and the foothold (the piece's frame, strides counted, without ``shift``) of
        each mode within ``[a, b]``, in order."""
        bounds = [self.a, *(u for u, _, _ in self.touchdowns()), self.b]
        mids = 0.5 * (np.array(bounds[:-1]) + np.array(bounds[1:]))
        j, tau = self.at(mids)
        m = self.traj.mode_of(tau)
        fh = self.footholds[m] + (0.0 if self.stride is None else j[:, None] * self.stride)
        return [self.traj.stance[i] for i in m], fh


def _times(u: np.ndarray, period: Any, start: Any, end: Any, periodic: Any) -> tuple[np.ndarray, np.ndarray]:
    """(stride index, trajectory time) of pieces' times ``u``: a periodic piece's time past its
    trajectory's end is in a later stride; the time is clamped to the trajectory.  The arguments
    broadcast (one piece's numbers, or each sample's piece's: ``_sample_times``)."""
    j = np.where(periodic, np.floor(u / period + 1e-12), 0.0).astype(int)
    return j, np.clip(start + u - j * period, start, end)


def _raw(traj: CallableTrajectory, tau: np.ndarray) -> dict[str, np.ndarray]:
    """``traj``'s arrays at its times ``tau`` (in any order: strides wrap around, a trajectory is
    sampled in time order)."""
    tau = np.asarray(tau, dtype=float)
    order = np.argsort(tau, kind="stable")
    s = traj.sample(tau[order])
    back = np.empty_like(order)
    back[order] = np.arange(len(order))
    return {k: np.array(getattr(s, k), dtype=float)[back] for k in FIELDS}


def base_indices(q_names: list[str]) -> tuple[int, int]:
    """The columns of ``base_x`` and ``base_z`` (by name, SCHEMA.md ``names/q``)."""
    try:
        return q_names.index("base_x"), q_names.index("base_z")
    except ValueError:
        raise StitchError(f"the coordinates {q_names} have no base_x and base_z: a piece cannot be moved") from None


@dataclass(frozen=True)
class Junction:
    """Where two sides meet (a seam between pieces, or a stride boundary inside a periodic piece): its
    time, the pieces, and the largest jumps of q (m or rad), v (m/s or rad/s) and of the foothold (m)."""

    t: float
    kind: str  # "piece": between pieces ``pieces[0]`` and ``pieces[1]``; "stride": inside piece ``pieces[0]``
    pieces: tuple[int, ...]
    dq: float
    dq_name: str
    dv: float
    dv_name: str
    dfoothold: float

    def to_dict(self) -> dict[str, Any]:
        return {"t": self.t, "kind": self.kind, "pieces": list(self.pieces), "dq_max": self.dq, "dq_name": self.dq_name,
                "dv_max": self.dv, "dv_name": self.dv_name, "dfoothold_m": self.dfoothold}


@dataclass(kw_only=True)
class Walk(Trajectory):
    """Pieces stitched into one trajectory (module docstring): the samples, with ``footholds`` (M, 2)
    per mode, ``starts`` (P + 1,) the time each piece starts (and the end), ``shifts`` (P, 2) where each
    was moved, ``junctions``."""

    footholds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0))
    shifts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    junctions: list[Junction] = field(default_factory=list)

    @property
    def max_jump(self) -> tuple[float, float]:
        """(largest |dq|, largest |dv|) over every junction (0, 0 without one)."""
        return (max((j.dq for j in self.junctions), default=0.0), max((j.dv for j in self.junctions), default=0.0))


def _place(pieces: list[Piece]) -> list[tuple[list[str], np.ndarray]]:
    """Set each piece's shift (foothold on foothold, unless given) and return its modes in the walk's frame."""
    out: list[tuple[list[str], np.ndarray]] = []
    for k, p in enumerate(pieces):
        stance, fh = p.modes()
        if p.shift is None:
            p.shift = np.zeros(2) if k == 0 else out[-1][1][-1] - fh[0]
        p.shift = np.asarray(p.shift, dtype=float).reshape(2)
        if k and out[-1][0][-1] != stance[0]:
            raise StitchError(f"piece {k - 1} ({pieces[k - 1].label}) ends in {out[-1][0][-1]} stance but piece {k} "
                              f"({p.label}) starts in {stance[0]} stance: pieces meet at mid-stance of one foot")
        out.append((stance, fh + p.shift))
    return out


def _edges(p: Piece) -> tuple[list[int], list[float], list[float]]:
    """Where a piece is evaluated for its junctions: its start, its end and both sides of each stride
    boundary inside it (strides, trajectory times: start, end, then a left/right pair per boundary),
    and those boundaries' times."""
    (j0,), (t0,) = (x.tolist() for x in p.at(np.array([p.a])))
    (j1,), (t1,) = (x.tolist() for x in p.end())
    js, taus, us = [j0, j1], [t0, t1], []
    if p.stride is not None:
        for j in range(p._stride_at(p.a) + 1, p._stride_at(p.b) + 1):
            u = j * p.period
            if p.a + SNAP_S < u < p.b - SNAP_S:
                js += [j - 1, j]
                taus += [p.traj.end, p.traj.start]
                us.append(u)
    return js, taus, us


def _junctions(pieces: list[Piece], starts: np.ndarray, modes: list[tuple[list[str], np.ndarray]],
               x: dict[str, np.ndarray], rows: np.ndarray, us: list[list[float]]) -> list[Junction]:
    """Every seam between pieces and every stride boundary inside one, from the arrays ``x`` of their
    edges (piece k's ``_edges`` are rows ``rows[k]:rows[k + 1]``; ``us[k]`` its stride boundaries'
    times): the largest |jump| of q and of v (and its coordinate) between the left and the right side
    of each."""
    names = pieces[0].traj.q_names
    found = []  # (t, kind, pieces, the row of the left side, of the right side, foothold jump)
    for k, p in enumerate(pieces):
        r = int(rows[k])
        for n, u in enumerate(us[k]):
            found.append((starts[k] + u - p.a, "stride", (k,), r + 2 + 2 * n, r + 3 + 2 * n, 0.0))
        if k + 1 < len(pieces):
            dfh = float(np.max(np.abs(modes[k + 1][1][0] - modes[k][1][-1])))
            found.append((starts[k + 1], "piece", (k, k + 1), r + 1, int(rows[k + 1]), dfh))
    if not found:
        return []
    left, right = (np.array([f[i] for f in found]) for i in (3, 4))
    jumps = {}
    for key in ("q", "v"):
        d = np.abs(x[key][right] - x[key][left])
        i = np.argmax(d, axis=1)
        jumps[key] = (d[np.arange(len(d)), i].tolist(), [names[x] for x in i.tolist()])
    out = [Junction(float(t), kind, pk, jumps["q"][0][n], jumps["q"][1][n], jumps["v"][0][n], jumps["v"][1][n], dfh)
           for n, (t, kind, pk, _, _, dfh) in enumerate(found)]
    return sorted(out, key=lambda j: j.t)


def _sample_times(pieces: list[Piece], starts: np.ndarray, rate_hz: float):
    """The walk's times at ``rate_hz`` (a sample on a touchdown put exactly on it), where each piece's
    samples start (``bounds``: piece k has ``t[bounds[k]:bounds[k + 1]]``), each sample's stride and
    trajectory time, and the touchdown instants."""
    t = uniform_times(0.0, float(starts[-1]), rate_hz)
    # t is sorted: a piece's samples are a slice (a piece shorter than a sample step may have none)
    bounds = np.concatenate([[0], np.searchsorted(t, starts[1:-1], side="left"), [len(t)]])
    k = np.repeat(np.arange(len(pieces)), np.diff(bounds))
    col = lambda f: np.array([f(p) for p in pieces], dtype=float)
    a, period = col(lambda p: p.a), col(lambda p: p.period)
    j, tau = _times(a[k] + (t - starts[k]), period[k], col(lambda p: p.traj.start)[k], col(lambda p: p.traj.end)[k],
                    np.array([p.stride is not None for p in pieces])[k])
    tds = [(starts[i] + (u_td - p.a), j_td, tau_td, i) for i, p in enumerate(pieces) for u_td, j_td, tau_td in
           p.touchdowns()]
    if not tds:
        return t, bounds, j, tau, np.zeros(0)
    t_td, j_td, tau_td, k_td = (np.array(c) for c in zip(*tds))
    near = np.searchsorted(t, np.stack([t_td - 2 * SNAP_S, t_td + 2 * SNAP_S]))  # its piece's samples near each
    near = np.clip(near, bounds[k_td], bounds[k_td + 1])
    for n in np.flatnonzero(near[1] > near[0]):  # (rarely any: one on a touchdown)
        i0, i1 = near[:, n]
        hit = np.flatnonzero(np.abs(t[i0:i1] - t_td[n]) <= SNAP_S) + i0  # on the touchdown: exactly it, post-impact
        t[hit], j[hit], tau[hit] = t_td[n], j_td[n], tau_td[n]
    return t, bounds, j, tau, np.sort(t_td)


def _exact_batch(trajs: list[PiecewiseTrajectory], taus: list[np.ndarray]) -> list[dict[str, np.ndarray]]:
    """Exact trajectories each at their times, in one ``piecewise.evaluate_each`` (each one's modes and
    clamped times as its ``sample`` takes them: ``modes_and_times``)."""
    asked = [modes_and_times(tr, x) for tr, x in zip(trajs, taus)]
    return evaluate_each([tr.layout for tr in trajs], [m for m, _ in asked], [x for _, x in asked])


def _evaluate(pieces: list[Piece], bounds: np.ndarray, j: np.ndarray, tau: np.ndarray,
              edges: list[tuple[list[int], list[float], list[float]]]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The arrays of every sample (rows ``bounds[k]:bounds[k + 1]`` piece k's, at strides ``j`` and
    trajectory times ``tau``) and then of every piece's ``edges`` (in piece order), moved (its strides
    and its shift), and where each piece's edges start among the edge rows.  The pieces of one trajectory
    (a gait walked in several legs) are evaluated together (each piece's samples, then its edges), and
    the exact trajectories of as many modes (the gaits and transitions of a route) in one evaluation."""
    n, sizes = len(tau), [len(e[0]) for e in edges]
    ebounds = np.cumsum([0] + sizes)
    j = np.concatenate([j, np.array([x for e in edges for x in e[0]], dtype=int)])
    tau = np.concatenate([tau, np.array([x for e in edges for x in e[1]], dtype=float)])
    groups: dict[int, list[int]] = {}
    for k, p in enumerate(pieces):
        groups.setdefault(id(p.traj), []).append(k)
    rows = {g: np.concatenate([r for k in ks for r in (np.arange(bounds[k], bounds[k + 1]),  # each piece's samples,
                                                       n + np.arange(ebounds[k], ebounds[k + 1]))])  # then its edges
            for g, ks in groups.items()}
    raw: dict[int, dict[str, np.ndarray]] = {}
    batches: dict[int, list[int]] = {}
    for g, ks in groups.items():
        traj = pieces[ks[0]].traj
        if isinstance(traj, PiecewiseTrajectory):
            batches.setdefault(len(traj.stance), []).append(g)
        else:  # a blend: its own sampling
            raw[g] = _raw(traj, tau[rows[g]])
    for gs in batches.values():
        raw.update(zip(gs, _exact_batch([pieces[groups[g][0]].traj for g in gs], [tau[rows[g]] for g in gs])))
    order = np.concatenate([rows[g] for g in raw])  # the rows as evaluated, back in their order
    back = np.empty_like(order)
    back[order] = np.arange(len(order))
    x = {f: np.concatenate([raw[g][f] for g in raw]).take(back, axis=0) for f in FIELDS}
    piece = np.concatenate([np.repeat(np.arange(len(pieces)), np.diff(bounds)),
                            np.repeat(np.arange(len(pieces)), sizes)])
    stride = np.array([np.zeros(2) if p.stride is None else p.stride for p in pieces])
    move = j[:, None] * stride[piece] + np.array([p.shift for p in pieces])[piece]  # a non-periodic piece: j = 0
    ix, iz = base_indices(pieces[0].traj.q_names)
    x["q"][:, ix] += move[:, 0]
    x["q"][:, iz] += move[:, 1]
    return x, ebounds


def stitch(pieces: list[Piece], rate_hz: float) -> Walk:
    """The pieces one after another as one ``Walk`` sampled at ``rate_hz`` (module docstring); the
    pieces' shifts are set on them.  StitchError when they cannot follow one another."""
    if not pieces:
        raise StitchError("nothing to stitch: no pieces")
    names = pieces[0].traj
    for p in pieces[1:]:
        if (p.traj.q_names, p.traj.u_names, p.traj.contact_names) != (names.q_names, names.u_names,
                                                                       names.contact_names):
            raise StitchError(f"piece {p.label!r} names its coordinates, joints or contacts otherwise than the first")
    modes = _place(pieces)
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    t, bounds, j, tau, touchdowns = _sample_times(pieces, starts, rate_hz)
    edges = [_edges(p) for p in pieces]  # evaluated with the samples: one call per trajectory
    xa, rows = _evaluate(pieces, bounds, j, tau, edges)
    x = {f: xa[f][:len(t)] for f in FIELDS}
    ex = {f: xa[f][len(t):] for f in ("q", "v")}
    stance = list(modes[0][0]) + [s for st, _ in modes[1:] for s in st[1:]]
    footholds = np.concatenate([modes[0][1]] + [fh[1:] for _, fh in modes[1:]])
    if len(touchdowns) != len(stance) - 1 or not math.isfinite(float(starts[-1])):
        raise StitchError(f"the pieces have {len(touchdowns)} touchdowns for {len(stance)} modes")
    return Walk(t=t, **x, q_names=list(names.q_names), u_names=list(names.u_names),
                contact_names=list(names.contact_names), stance=stance, touchdowns=touchdowns, rate_hz=float(rate_hz),
                footholds=footholds, starts=starts, shifts=np.array([p.shift for p in pieces]),
                junctions=_junctions(pieces, starts, modes, ex, rows, [us for _, _, us in edges]))
