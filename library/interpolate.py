"""Interpolated lookups: blend the solved gaits at the corners of a grid cell, mode by mode.

``query(library, family, params, speed, rate_hz)`` places the query point on the
family's grid axes, takes the cell around it and multilinear weights over the axes
(corners of zero weight are dropped, so a point on a grid value only uses the gaits on
that value, and the blend is continuous across cell boundaries).

**Mode-aligned blending** (issue 16).  The corners must share their stance sequence
(else ``ModeMismatch``).  Mode ``m`` of the blend lasts ``T_m = sum w_i T_m^i`` (the
corners' mode durations, from their knots), so the blend's touchdowns are the blended
instants and every corner touches down there: at local phase ``p`` of mode ``m`` corner
``i`` is evaluated at ``tau_i = s_m^i + p T_m^i`` within its own mode ``m``, restored
exactly from its knots as ``generator.restore`` restores a solve (cubic Hermite q and v,
first-order hold u, forces through the knots and collocation points), never across a
touchdown.  A sample at a touchdown instant belongs to the post-impact mode
(``trajectory.modes_at``).

* joints, u, forces: ``sum w_i x_i(tau_i)``; joint v and vdot the time derivatives of the
  blended joints, ``sum w_i r_i v_i`` and ``sum w_i r_i^2 vdot_i`` with ``r_i = T_m^i / T_m``.
  u and forces are blended like the motion, never recomputed by inverse dynamics.
* forces on the foot that is not in stance are exactly 0.0.
* **projection**: the floating base (x, z, pitch) is not blended.  It follows from the
  stance foot: flat (its two contact points level), the centre of its points on the
  blended foothold of the mode ``sum w_i foothold_m^i`` (its height is the query terrain's
  tread height, since tread heights are affine in the terrain axis), and at rest:
  ``J v = 0`` and ``J vdot + Jdot v = 0`` give the base velocity and acceleration
  (``library.kinematics`` on the library's ``robot_urdf``).
* the swing foot is not adjusted: whether it clears the terrain is the judge's to say
  (``generator.blend_check``).

``exact`` is True at a grid point; then the blend is that gait's samples (bit for bit when
``rate_hz`` is the stored rate, else the gait restored exactly from its knots at the new
times, ``method`` "restored").  ``Blend.method`` says how an answer was made; a library
whose ``robot_urdf`` models no joints at all (synthetic test files) cannot be projected and
gets the pre-issue-16 blend in one global phase (``method`` "global-phase": touchdowns at
the corners' mean touchdown phase, contact forces smeared near them).

Outside the grid, at an unsolved corner, or on bad input, ``QueryError`` (a
ValueError) names the field and the valid range or the failed gait and its reason.
A corner that is solved but not usable (it fell in its closed-loop simulation, or was
never simulated: ``GaitInfo.usable``) raises ``CornerNotCertified`` naming it and why,
unless ``allow_uncertified=True``; then the blend lists it in ``Blend.uncertified``.
A blend of feasible gaits is not itself feasible: ``generator.blend_check`` judges it on
Drake's plant.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import functools
import itertools
import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library.certificates import Certificate, of_answer
from gaitlib.library.gait import Gait, GaitInfo
from gaitlib.library.kinematics import ModelError, PlanarChain, parse_urdf, segment_kinematics
from gaitlib.library.piecewise import mode_pieces
from gaitlib.library.reader import Axis, Library
from gaitlib.library.trajectory import SIDES, Trajectory, modes_at

__all__ = ["METHODS", "RATE_RANGE", "Blend", "CellNotCertified", "CellNotSolved", "CornerNotCertified", "ModeMismatch", "QueryError",
           "cell_weights", "query"]

RATE_RANGE = (1.0, 2000.0)  # Hz, the valid output rates
METHODS = ("samples", "restored", "mode-aligned", "global-phase")  # Blend.method, see the module docstring


class QueryError(ValueError):
    """A lookup cannot be answered; the message names the field and the valid range, or the failed gait.

    ``field`` is the offending input's name (None when the inputs are valid but the cell
    cannot be blended: see ``CellNotSolved``).
    """

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


class CellNotSolved(QueryError):
    """The inputs are valid, but a corner of the grid cell is not solved (or cannot be blended)."""


class ModeMismatch(CellNotSolved):
    """The corners of the cell have different hybrid structures (stance sequences): no mode-aligned
    blend exists."""


class CornerNotCertified(QueryError):
    """Every corner is solved, but some did not walk (fell, or never simulated) and the caller did
    not pass ``allow_uncertified=True``; ``corners`` holds (gait_id, why) of each, ``field`` is
    ``allow_uncertified`` (the parameter that would accept them)."""

    def __init__(self, message: str, corners: list[tuple[str, str]]):
        super().__init__(message, field="allow_uncertified")
        self.corners = corners


class CellNotCertified(CornerNotCertified):
    """Every corner is usable, but the answer's cell certificate (``library.certificates``) did not
    pass, or the library is not certified, and the caller did not pass ``allow_uncertified=True``;
    ``certificate`` says what failed where."""

    def __init__(self, message: str, certificate: Certificate):
        super().__init__(message, [])
        self.certificate = certificate


@dataclass(kw_only=True)
class Blend(Trajectory):
    """A blended gait sampled at ``rate_hz``: a ``Trajectory`` (its touchdowns at the blended
    instants) with where it came from; ``sources`` are the (gait_id, weight) pairs used,
    ``exact`` whether the point is a grid point, ``uncertified`` the (gait_id, why) of each
    corner used that is not usable (only with ``allow_uncertified``), ``footholds`` the
    blended stance-foot centre (x, z) of each mode, ``method`` how it was made (``METHODS``)."""

    family: str
    point: dict[str, float]  # the query point on the family's axes
    stride: np.ndarray  # (2,) m, blended (dx, dz)
    sources: list[tuple[str, float]]
    exact: bool
    uncertified: list[tuple[str, str]] = field(default_factory=list)
    footholds: np.ndarray | None = None  # (M, 2) m
    method: str = "mode-aligned"
    certificate: Certificate | None = None  # the answer's (library.certificates.of_answer)

    @property
    def speed(self) -> float:
        """Average forward speed of the blend (stride / duration), m/s."""
        return float(self.stride[0] / self.duration)


def _number(name: str, x: Any, valid: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not math.isfinite(x):
        raise QueryError(f"{name} must be a finite number, got {x!r} (valid range {valid})", field=name)
    return float(x)


def _rng(axis: Axis) -> str:
    lo, hi = axis.range
    return f"[{lo:g}, {hi:g}]"


def cell_weights(axes: list[Axis], point: Mapping[str, float]) -> list[tuple[tuple[int, ...], float]]:
    """The corners (axis-index tuples) of the grid cell around ``point`` and their weights.

    Multilinear: per axis the two neighbouring values get ``1 - f`` and ``f``; a value on
    the grid (within the axis tolerance) gets weight 1 alone.  Zero-weight corners are
    left out; the weights sum to 1.  QueryError when the point is outside an axis range.
    """
    per_axis: list[list[tuple[int, float]]] = []
    for a in axes:
        x = point[a.name]
        lo, hi = a.range
        if x < lo - a.tol or x > hi + a.tol:
            raise QueryError(f"{a.name} = {float(x)!r} is outside the grid: valid range {_rng(a)}", field=a.name)
        i = a.index_of(x)
        if i is not None:
            per_axis.append([(i, 1.0)])
            continue
        vals = np.asarray(a.values)
        j = int(np.searchsorted(vals, x)) - 1  # vals[j] < x < vals[j + 1]
        f = (x - vals[j]) / (vals[j + 1] - vals[j])
        per_axis.append([(j, 1.0 - f), (j + 1, f)])
    corners = []
    for combo in itertools.product(*per_axis):
        w = math.prod(c[1] for c in combo)
        if w > 0.0:
            corners.append((tuple(c[0] for c in combo), w))
    total = sum(w for _, w in corners)
    return [(idx, w / total) for idx, w in corners]


def _point(library: Library, family: Any, params: Any, speed: Any) -> tuple[list[Axis], dict[str, float]]:
    """Validate the query inputs against the family's axes; returns the axes and the point."""
    if not isinstance(family, str) or family not in library.families():
        raise QueryError(f"family {family!r} is unknown; valid: {library.families()}", field="family")
    axes = library.axes(family)
    names = [a.name for a in axes]
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise QueryError(f"params must be a mapping of {names}, got {type(params).__name__}", field="params")
    by_name = {a.name: a for a in axes}
    raw = dict(params)
    if speed is not None:
        if "speed" not in by_name:
            raise QueryError(f"speed: family {family!r} has no speed axis; its parameters are {names}",
                             field="speed")
        if "speed" in raw and raw["speed"] != speed:
            raise QueryError(f"speed is given twice ({raw['speed']!r} in params and {speed!r}); give it once",
                             field="speed")
        raw["speed"] = speed
    for k in raw:
        if k not in by_name:
            raise QueryError(f"unknown parameter {k!r} for family {family!r}; valid: {names}", field=k)
    point = {}
    for a in axes:
        if a.name not in raw:
            raise QueryError(f"{a.name} is required for family {family!r} (valid range {_rng(a)})", field=a.name)
        point[a.name] = _number(a.name, raw[a.name], _rng(a))
    return axes, point


def _weights(phase: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left sample index and linear weight of each ``at`` in the ascending ``phase``."""
    j = np.searchsorted(phase, at, side="right") - 1
    np.clip(j, 0, len(phase) - 2, out=j)
    a = (at - phase[j]) / (phase[j + 1] - phase[j])
    return j, a


def _resample(phase: np.ndarray, at: np.ndarray, x: np.ndarray, where=None) -> np.ndarray:
    """Linear interpolation of ``x`` (rows at ``phase``) at ``at``, along axis 0
    (``where``: the ``_weights(phase, at)`` when already computed)."""
    j, a = where if where is not None else _weights(phase, at)
    a = a.reshape((-1,) + (1,) * (x.ndim - 1))
    return x[j] * (1.0 - a) + x[j + 1] * a


def _times(t0: float, duration: float, rate_hz: float) -> np.ndarray:
    """``t0 + k / rate`` over [t0, t0 + duration], the end appended if it is not on the step."""
    n = math.floor(duration * rate_hz + 1e-9)
    rel = np.minimum(np.arange(n + 1) / rate_hz, duration)
    if duration - rel[-1] > 1e-9 * max(1.0, duration):
        rel = np.append(rel, duration)
    else:
        rel[-1] = duration
    return t0 + rel


def _uncertified(infos: list[tuple[GaitInfo, float]], point: dict[str, float], family: str,
                 allow: bool) -> list[tuple[str, str]]:
    """(gait_id, why) of the solved corners that are not usable; CornerNotCertified unless ``allow``."""
    bad = [(info.gait_id, info.why_unusable) for info, _ in infos if not info.usable]
    if bad and not allow:
        raise CornerNotCertified(
            f"cannot blend at {point} in family {family!r}: every corner must have walked in its simulation, but "
            + "; ".join(f"gait {g!r} {why}" for g, why in bad)
            + " (allow_uncertified=true blends it anyway and lists it as uncertified)", bad)
    return bad


def _corner_gaits(library: Library, family: str, axes: list[Axis], point: dict[str, float],
                  corners: list[tuple[tuple[int, ...], float]],
                  allow_uncertified: bool) -> tuple[list[tuple[Gait, float]], list[tuple[str, str]]]:
    """The solved gait at each corner with its weight, and the uncertified corners (see ``_uncertified``);
    CellNotSolved when a corner is missing, not solved, has no samples, or cannot be blended with the
    first (other names or stances)."""
    infos, problems = [], []
    for idx, w in corners:
        grid = {a.name: a.values[i] for a, i in zip(axes, idx)}
        info = library.at(family, idx)
        if info is None:
            problems.append(f"no gait is stored at grid point {grid}")
        elif info.status != "solved":
            problems.append(f"gait {info.gait_id!r} at {grid} is {info.status}: {info.reason or 'no reason given'}")
        infos.append((info, w))
    if problems:
        raise CellNotSolved(
            f"cannot blend at {point} in family {family!r}: every corner of its grid cell must be solved, but "
            + "; ".join(problems)
        )
    uncertified = _uncertified(infos, point, family, allow_uncertified)
    gaits: list[tuple[Gait, float]] = [(library.get_shared(info.gait_id), w) for info, w in infos]
    for g, _ in gaits:
        if g.samples is None:
            raise CellNotSolved(f"gait {g.gait_id!r} is solved but has no samples stored")
    ref = gaits[0][0]
    for g, _ in gaits[1:]:
        for attr in ("q_names", "u_names", "contact_names"):
            if getattr(g, attr) != getattr(ref, attr):
                raise CellNotSolved(f"gaits {ref.gait_id!r} and {g.gait_id!r} have different {attr}: cannot blend")
        if g.samples.stance != ref.samples.stance:
            raise ModeMismatch(f"gaits {ref.gait_id!r} and {g.gait_id!r} have different stance sequences "
                                f"({ref.samples.stance} and {g.samples.stance}): cannot blend")
    return gaits, uncertified


# ------------------------------------------------------------------ the exact restore of a corner
@dataclass
class _Knots:
    """A corner's knots arranged for its exact restore at any time of a mode (as
    ``generator.restore``: per mode, cubic Hermite q (with v) and v (with vdot), vdot the
    derivative of the v cubic, first-order hold u, and forces by first-order hold through the
    knots and the collocation points)."""

    starts: np.ndarray  # (M,) s, first knot time of each mode
    ends: np.ndarray  # (M,) s, last knot time of each mode
    t: np.ndarray  # (K,) knot times
    first: np.ndarray  # (M,) index of each mode's first knot
    last: np.ndarray  # (M,) index of each mode's last knot
    q: np.ndarray
    x: np.ndarray  # (K, 3 nq + nu): q, v, vdot, u side by side
    ft: np.ndarray  # (F,) force break times, mode after mode (knots and collocation points)
    fv: np.ndarray  # (F, nc * 2)
    ffirst: np.ndarray  # (M,)
    flast: np.ndarray  # (M,)
    footholds: np.ndarray  # (M, 2)


_KNOTS: dict[int, tuple[weakref.ref, _Knots]] = {}


def _knots(g: Gait) -> _Knots:
    """The corner's ``_Knots``, cached while the (shared, read-only) gait lives."""
    hit = _KNOTS.get(id(g))
    if hit is not None and hit[0]() is g:
        return hit[1]
    n_modes = len(g.stance)
    first = np.array([np.flatnonzero(g.mode == m)[0] for m in range(n_modes)])
    last = np.array([np.flatnonzero(g.mode == m)[-1] for m in range(n_modes)])
    if np.any(last <= first):
        raise CellNotSolved(f"gait {g.gait_id!r} has a mode with a single knot: cannot restore it")
    ft, fv, ffirst, flast = [], [], [], []
    for m in range(n_modes):  # the force breaks of each mode, as the exact trajectory lays them out
        pieces = mode_pieces(g, m)
        ffirst.append(sum(len(x) for x in ft))
        ft.append(pieces.force_t)
        fv.append(pieces.forces)
        flast.append(ffirst[-1] + len(pieces.force_t) - 1)
    k = _Knots(starts=g.t[first], ends=g.t[last], t=np.asarray(g.t, float), first=first, last=last, q=g.q,
               x=np.hstack([g.q, g.v, g.vdot, g.u]), ft=np.concatenate(ft), fv=np.concatenate(fv), ffirst=np.array(ffirst),
               flast=np.array(flast), footholds=np.asarray(g.footholds, float))
    key = id(g)
    _KNOTS[key] = (weakref.ref(g, lambda _r: _KNOTS.pop(key, None)), k)
    return k


def _interval(t: np.ndarray, tau: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left break index (within [lo, hi - 1] of the sample's mode) and local parameter in [0, 1]."""
    j = np.clip(np.searchsorted(t, tau, side="right") - 1, lo, hi - 1)
    return j, (tau - t[j]) / (t[j + 1] - t[j])


def _restore(ks: list[_Knots], mode: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Every corner restored exactly at its times ``tau[c]`` (C, N), each sample in its mode
    ``mode`` (post-impact at a touchdown), as ``generator.restore.evaluate`` does; arrays (C, N, ...).
    The corners are evaluated in one pass over their knots laid end to end."""
    n_c, n = tau.shape
    nq = ks[0].q.shape[1]
    kof = np.cumsum([0] + [len(k.t) for k in ks])[:-1, None]  # (C, 1) offset of each corner's knots
    fof = np.cumsum([0] + [len(k.ft) for k in ks])[:-1, None]
    t, x = np.concatenate([k.t for k in ks]), np.concatenate([k.x for k in ks])
    ft, fv = np.concatenate([k.ft for k in ks]), np.concatenate([k.fv for k in ks])
    first, last = np.stack([k.first for k in ks]) + kof, np.stack([k.last for k in ks]) + kof
    ffirst, flast = np.stack([k.ffirst for k in ks]) + fof, np.stack([k.flast for k in ks]) + fof
    j = np.concatenate([np.searchsorted(k.t, tc, side="right") for k, tc in zip(ks, tau)]) - 1
    jf = np.concatenate([np.searchsorted(k.ft, tc, side="right") for k, tc in zip(ks, tau)]) - 1
    tau = tau.reshape(-1)
    j = np.clip(j + np.repeat(kof[:, 0], n), first[:, mode].reshape(-1), last[:, mode].reshape(-1) - 1)
    jf = np.clip(jf + np.repeat(fof[:, 0], n), ffirst[:, mode].reshape(-1), flast[:, mode].reshape(-1) - 1)
    x0, x1 = x[j], x[j + 1]  # (q, v, vdot, u) at the interval's ends
    h = (t[j + 1] - t[j])[:, None]
    s = ((tau - t[j]) / h[:, 0])[:, None]
    s2 = s * s
    s3 = s2 * s
    # cubic Hermite of (q, v) with slopes (v, vdot); vdot the derivative of the v cubic
    qv = ((2 * s3 - 3 * s2 + 1) * x0[:, :2 * nq] + (s3 - 2 * s2 + s) * h * x0[:, nq:3 * nq]
          + (3 * s2 - 2 * s3) * x1[:, :2 * nq] + (s3 - s2) * h * x1[:, nq:3 * nq])
    vdot = ((6 * s2 - 6 * s) / h * (x0[:, nq:2 * nq] - x1[:, nq:2 * nq]) + (3 * s2 - 4 * s + 1) * x0[:, 2 * nq:3 * nq]
            + (3 * s2 - 2 * s) * x1[:, 2 * nq:3 * nq])
    sf = ((tau - ft[jf]) / (ft[jf + 1] - ft[jf]))[:, None]
    out = {"q": qv[:, :nq], "v": qv[:, nq:], "vdot": vdot, "u": (1.0 - s) * x0[:, 3 * nq:] + s * x1[:, 3 * nq:],
           "forces": (1.0 - sf) * fv[jf] + sf * fv[jf + 1]}
    return {k: a.reshape(n_c, n, *((-1, 2) if k == "forces" else (-1,))) for k, a in out.items()}


# ------------------------------------------------------------------ the projection
class _Stance:
    """The robot's geometry the projection needs, from the library's URDF: the floating base
    (prismatic x and z at the root, then one revolute pitch), and per side the centre of the
    foot's two contact points (as chain segments) and the foot angle at which they are level."""

    def __init__(self, urdf: str, q_names: tuple[str, ...], u_names: tuple[str, ...],
                 contact_names: tuple[str, ...]) -> None:
        c = PlanarChain(urdf, list(q_names))
        base = [n for n in q_names if n not in u_names]
        by_name = {j.name: j for j in c.joints}
        kinds = {n: by_name[n].axis for n in base}
        if sorted(kinds.values()) != ["x", "y", "z"]:
            raise ModelError(f"the floating base {kinds} is not prismatic x and z then one revolute")
        self.ix, self.iz, self.ipitch = (q_names.index(next(n for n in base if kinds[n] == a)) for a in "xzy")
        segs, rows, flat = [], [], []
        for side in SIDES:
            pts = [n for n in contact_names if n.startswith(side + "_")]
            if len(pts) != 2:
                raise ModelError(f"the {side} foot has contact points {pts}: the projection needs two")
            (la, a), (lb, b) = (c.attached(p) for p in pts)
            row = c.angle_row(la)
            if la != lb or row[self.ipitch] != 1.0:
                raise ModelError(f"contact points {pts} are not on one link below the base pitch")
            seg = c.segments(la, (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])))
            if sorted(seg.slides) != sorted([(self.ix, 0), (self.iz, 1)]):
                raise ModelError(f"the {side} foot does not hang from the base's x and z at the root")
            segs.append(seg)
            rows.append(np.where(np.arange(len(q_names)) == self.ipitch, 0.0, row))
            flat.append(c.flat_angle(la, a, b))
        k = max(len(sg.rows) for sg in segs)  # pad the shorter leg with empty segments
        self.seg_rows = np.stack([np.pad(sg.rows, ((0, k - len(sg.rows)), (0, 0))) for sg in segs])
        self.seg_offsets = np.stack([np.pad(sg.offsets, ((0, k - len(sg.rows)), (0, 0))) for sg in segs])
        self.rest_row, self.flat = np.stack(rows), np.array(flat)  # per side, in SIDES order
        self.rest = [i for i in range(len(q_names)) if i not in (self.ix, self.iz)]

    def project(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, side: np.ndarray, foothold: np.ndarray) -> None:
        """In place: the base of every sample (``side``: index in ``SIDES`` of its stance foot) so
        that its stance foot lies flat with the centre of its points at ``foothold`` (N, 2), at
        rest (J v = 0, J vdot + Jdot v = 0)."""
        ix, iz, ip, rest = self.ix, self.iz, self.ipitch, self.rest
        row = self.rest_row[side]
        q[:, ip] = self.flat[side] - (q * row).sum(axis=1)
        v[:, ip] = -(v * row).sum(axis=1)
        vdot[:, ip] = -(vdot * row).sum(axis=1)
        q[:, ix] = q[:, iz] = 0.0
        centre, J, bias = segment_kinematics(self.seg_rows[side], self.seg_offsets[side], q, v)
        q[:, ix], q[:, iz] = foothold[:, 0] - centre[:, 0], foothold[:, 1] - centre[:, 1]
        J = J[:, :, rest]
        vel = -np.einsum("nij,nj->ni", J, v[:, rest])
        v[:, ix], v[:, iz] = vel[:, 0], vel[:, 1]
        acc = -np.einsum("nij,nj->ni", J, vdot[:, rest]) - bias
        vdot[:, ix], vdot[:, iz] = acc[:, 0], acc[:, 1]


    def land(self, q: np.ndarray, side: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(B, nq) the change of each configuration's ``side`` leg joints (B configurations ``q``,
        base fixed) that puts its foot flat on ``target`` (B, 2): Newton steps on the leg's three
        joints (the first error is millimetres: two steps leave ~1e-12 m)."""
        q = q.copy()
        rows, offsets, row = self.seg_rows[side], self.seg_offsets[side], self.rest_row[side]
        legs = np.stack([np.flatnonzero(r) for r in row])  # (B, 3) the leg's joints
        b = np.arange(len(q))[:, None]
        delta = np.zeros_like(q)
        for _ in range(2):
            p, J, _ = segment_kinematics(rows, offsets, q, q)
            p = p + q[:, [self.ix, self.iz]]
            err = np.concatenate([p - target, ((q * row).sum(axis=1) + q[:, self.ipitch] - self.flat[side])[:, None]],
                                 axis=1)
            A = np.concatenate([J[b, :, legs].transpose(0, 2, 1), row[b, legs][:, None, :]], axis=1)
            step = -np.linalg.solve(A, err[:, :, None])[:, :, 0]
            q[b, legs] += step
            delta[b, legs] += step
        return delta


@functools.lru_cache(maxsize=8)
def _stance_model(urdf: str, q_names: tuple[str, ...], u_names: tuple[str, ...],
                  contact_names: tuple[str, ...]) -> _Stance | None:
    """The projection's model of the library's robot; None when its URDF models no joints at all
    (a synthetic test file: such a library is blended without the projection, see ``Blend``)."""
    try:
        _, joints = parse_urdf(urdf)
    except ModelError:
        joints = []
    if not any(j.kind != "fixed" for j in joints):
        return None
    return _Stance(urdf, q_names, u_names, contact_names)


# ------------------------------------------------------------------ blending
def _mode_aligned(gaits: list[tuple[Gait, float]], rate: float, stance: _Stance | None) -> dict[str, Any]:
    """Blend the corners mode by mode, each restored exactly from its knots (see the module
    docstring), and project the result onto its stance feet with ``stance`` (None: one corner,
    the gait itself, nothing to project)."""
    ref = gaits[0][0]
    ks = [_knots(g) for g, _ in gaits]
    starts, ends = np.array([k.starts for k in ks]), np.array([k.ends for k in ks])
    w = np.array([x for _, x in gaits])
    lengths = ends - starts  # (corners, M)
    T_m = w @ lengths
    if np.any(T_m <= 0.0):
        raise CellNotSolved(f"gaits {[g.gait_id for g, _ in gaits]} have a mode of zero duration: cannot blend")
    t0 = float(w @ starts[:, 0])
    mode_start = t0 + np.r_[0.0, np.cumsum(T_m)[:-1]]
    t = _times(t0, float(T_m.sum()), rate)
    touchdowns = mode_start[1:]
    mode = modes_at(touchdowns, t)
    p = np.clip((t - mode_start[mode]) / T_m[mode], 0.0, 1.0)
    tau = starts[:, mode] + p * lengths[:, mode]  # (C, N) each corner's time in its own mode
    r = lengths[:, mode] / T_m[mode]  # d tau / dt
    x = _restore(ks, mode, tau)
    wn = np.broadcast_to(w[:, None], r.shape)
    out = {"q": np.einsum("cn,cnj->nj", wn, x["q"]), "v": np.einsum("cn,cnj->nj", wn * r, x["v"]),
           "vdot": np.einsum("cn,cnj->nj", wn * r * r, x["vdot"]), "u": np.einsum("cn,cnj->nj", wn, x["u"]),
           "forces": np.einsum("cn,cnjk->njk", wn, x["forces"])}
    side_index = np.array([SIDES.index(sd) for sd in ref.samples.stance])
    on_side = np.array([[n.startswith(sd + "_") for n in ref.contact_names] for sd in ref.samples.stance])
    out["forces"][~on_side[mode]] = 0.0  # a foot not in stance carries no force
    footholds = sum(wc * k.footholds for k, (_, wc) in zip(ks, gaits))
    if stance is not None:
        _land_exactly(stance, out, ks, w, side_index, footholds, mode, p, T_m)
        stance.project(out["q"], out["v"], out["vdot"], side_index[mode], footholds[mode])
    return {"t": t, "touchdowns": touchdowns, "mode": mode, "footholds": footholds, **out}


def _land_exactly(stance: _Stance, out: dict[str, np.ndarray], ks: list[_Knots], w: np.ndarray,
                  side_index: np.ndarray, footholds: np.ndarray, mode: np.ndarray, p: np.ndarray,
                  T_m: np.ndarray) -> None:
    """In place: correct the legs so each swing foot lands exactly on its blended foothold.

    At touchdown ``k`` (mode m -> m + 1) the blended joints, with the base on mode m's foot, put
    the landing foot a little off its foothold (the blend is not linear in the pose).  Its leg's
    joints get the IK change ``d`` that lands it flat on ``footholds[m + 1]``, faded in over its
    swing (mode m) and out over its stance (mode m + 1) by the quintic ``s(p)`` (zero slope and
    curvature at both ends); so at every touchdown both feet stand exactly on their footholds
    and the configuration is one from either foot (q is continuous)."""
    n_modes = len(T_m)
    if n_modes < 2:
        return
    q_td = sum(wc * k.q[k.last[:-1]] for k, wc in zip(ks, w))  # (M - 1, nq) at each touchdown
    zero = np.zeros_like(q_td)
    stance.project(q_td, zero.copy(), zero.copy(), side_index[:-1], footholds[:-1])
    d = np.zeros((n_modes + 1, q_td.shape[1]))  # d[m + 1]: the landing change at the end of mode m
    d[1:n_modes] = stance.land(q_td, side_index[1:], footholds[1:])
    up, down = d[mode + 1], d[mode]  # the leg landing at this mode's end, the one that landed at its start
    sig = ((6 * p - 15) * p + 10) * p**3
    dsig = (30 * p * p * (p - 1) ** 2 / T_m[mode])[:, None]
    ddsig = (60 * p * (2 * p - 1) * (p - 1) / T_m[mode] ** 2)[:, None]
    out["q"] += sig[:, None] * up + (1.0 - sig)[:, None] * down
    out["v"] += dsig * (up - down)
    out["vdot"] += ddsig * (up - down)


def _global_phase(gaits: list[tuple[Gait, float]], rate: float) -> dict[str, Any]:
    """The blend before issue 16, in one global phase (kept for ``generator.blend_bench --old``):
    every corner re-timed to ``phi = (t - t0) / T_i``, touchdowns at the mean touchdown phase."""
    spans = [float(g.samples.t[-1] - g.samples.t[0]) for g, _ in gaits]
    for (g, _), T in zip(gaits, spans):
        if not T > 0.0:
            raise CellNotSolved(f"gait {g.gait_id!r} has samples spanning {T:g} s: cannot blend")
    duration = sum(w * T for (_, w), T in zip(gaits, spans))
    t0 = sum(w * float(g.samples.t[0]) for g, w in gaits)
    t = _times(t0, duration, rate)
    at = (t - t0) / duration
    out = {k: 0.0 for k in ("q", "v", "vdot", "u", "forces")}
    td_phase = np.zeros(len(gaits[0][0].samples.touchdowns))
    for (g, w), T in zip(gaits, spans):
        s = g.samples
        phase = (s.t - s.t[0]) / T
        r = T / duration  # d(phase)/dt of this gait relative to the blend's
        where = _weights(phase, at)
        out["q"] = out["q"] + w * _resample(phase, at, s.q, where)
        out["v"] = out["v"] + (w * r) * _resample(phase, at, s.v, where)
        out["vdot"] = out["vdot"] + (w * r * r) * _resample(phase, at, s.vdot, where)
        out["u"] = out["u"] + w * _resample(phase, at, s.u, where)
        out["forces"] = out["forces"] + w * _resample(phase, at, s.forces, where)
        td_phase = td_phase + w * (s.touchdowns - s.t[0]) / T
    return {"t": t, "touchdowns": t0 + td_phase * duration, "mode": None, "footholds": None, **out}


def query(
    library: Library,
    family: str,
    params: Mapping[str, Any] | None,
    speed: float | None = None,
    rate_hz: float = 100.0,
    *,
    allow_uncertified: bool = False,
    _method: str = "mode-aligned",
) -> Blend:
    """Blend the solved gaits around ``params`` (+ ``speed``) of ``family``, sampled at ``rate_hz``.

    ``params`` holds the family's terrain axes (e.g. ``{"rise": 0.03}``); ``speed`` is the
    speed axis (it may be given in ``params`` instead).  A corner that did not walk raises
    ``CornerNotCertified`` unless ``allow_uncertified``.  See the module docstring.
    (``_method="global-phase"``: the old blend, for the benchmark only.)
    """
    lo_r, hi_r = RATE_RANGE
    rate = _number("rate_hz", rate_hz, f"[{lo_r:g}, {hi_r:g}] Hz")
    if not lo_r <= rate <= hi_r:
        raise QueryError(f"rate_hz = {float(rate)!r} is outside the valid range [{lo_r:g}, {hi_r:g}] Hz", field="rate_hz")
    axes, point = _point(library, family, params, speed)
    corners = cell_weights(axes, point)

    gaits, uncertified = _corner_gaits(library, family, axes, point, corners, bool(allow_uncertified))
    certificate = of_answer(library, family, point)
    if not certificate.passed and not allow_uncertified:
        raise CellNotCertified(f"cannot answer at {point} in family {family!r}: its cell is not certified: "
                               + "; ".join(certificate.failures)
                               + " (allow_uncertified=true answers anyway, with the certificate)", certificate)
    ref = gaits[0][0]
    sources = [(g.gait_id, float(w)) for g, w in gaits]
    exact = len(gaits) == 1
    names = {"q_names": list(ref.q_names), "u_names": list(ref.u_names), "contact_names": list(ref.contact_names),
             "stance": list(ref.samples.stance)}
    common = {"rate_hz": rate, "family": family, "point": point, "sources": sources, "exact": exact,
              "uncertified": uncertified, "certificate": certificate, **names}
    if exact and abs(ref.samples.rate_hz - rate) <= 1e-9 * rate:
        s = ref.samples
        return Blend(t=s.t.copy(), q=s.q.copy(), v=s.v.copy(), vdot=s.vdot.copy(), u=s.u.copy(),
                     forces=s.forces.copy(), touchdowns=s.touchdowns.copy(), mode=s.mode.copy(),
                     stride=np.asarray(ref.stride, float).copy(),
                     footholds=None if ref.footholds is None else np.array(ref.footholds, float),
                     method="samples", **common)
    stride = sum(w * np.asarray(g.stride, float) for g, w in gaits)
    stance = None if _method == "global-phase" else _robot(library, ref)
    if stance is None:  # the old blend: asked for, or a library without a robot model
        return Blend(**_global_phase(gaits, rate), stride=stride, method="global-phase", **common)
    out = _mode_aligned(gaits, rate, None if exact else stance)
    return Blend(**out, stride=stride, method="restored" if exact else "mode-aligned", **common)


def _robot(library: Library, ref: Gait) -> _Stance | None:
    """The projection's model of ``library``'s robot (None: its URDF models no joints)."""
    try:
        return _stance_model(library.provenance["robot_urdf"], tuple(ref.q_names), tuple(ref.u_names),
                             tuple(ref.contact_names))
    except ModelError as e:
        raise CellNotSolved(f"cannot blend: the library's robot_urdf does not fit its gaits: {e}") from None
