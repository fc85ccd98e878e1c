"""Interpolated lookups: blend the solved gaits at the corners of a grid cell.

``query(library, family, params, speed, rate_hz)`` places the query point on the
family's grid axes, takes the cell around it and multilinear weights over the axes
(corners of zero weight are dropped, so a point on a grid value only uses the gaits on
that value, and the blend is continuous across cell boundaries).  Each corner gait's
samples are re-timed to phase ``phi = (t - t0) / T`` in [0, 1] and blended at the same
phase; the blended duration is ``T = sum w_i T_i`` and the result is resampled at
``rate_hz`` over ``[t0, t0 + T]`` (both ends included).

* q, u, forces: ``sum w_i x_i(phi)``.
* v, vdot: the time derivatives of the blended q, i.e. ``sum w_i (T_i / T) v_i(phi)``
  and ``sum w_i (T_i / T)^2 vdot_i(phi)``; at a grid point these are the gait's own.
* ``exact`` is True when the point is a grid point; then the blend is that gait's
  samples (bit for bit when ``rate_hz`` is the stored rate, else linearly resampled).
* The hybrid structure: the corners' stance sequences must agree; each touchdown is
  placed at the corners' weighted mean touchdown phase, and each sample's mode follows
  from it (the blend is in one global phase, so near a touchdown the corners' contact
  forces are smeared; mode-aligned blending is issue 16).

Outside the grid, at an unsolved corner, or on bad input, ``QueryError`` (a
ValueError) names the field and the valid range or the failed gait and its reason.
A corner that is solved but not usable (it fell in its closed-loop simulation, or was
never simulated: ``GaitInfo.usable``) raises ``CornerNotCertified`` naming it and why,
unless ``allow_uncertified=True``; then the blend lists it in ``Blend.uncertified``.
A blend of feasible gaits is not itself feasible: the caller that has the checker
computes the blend's dynamics residual.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library.reader import Axis, Gait, GaitInfo, Library
from gaitlib.library.trajectory import Trajectory

__all__ = ["RATE_RANGE", "Blend", "CellNotSolved", "CornerNotCertified", "QueryError", "cell_weights", "query"]

RATE_RANGE = (1.0, 2000.0)  # Hz, the valid output rates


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


class CornerNotCertified(QueryError):
    """Every corner is solved, but some did not walk (fell, or never simulated) and the caller did
    not pass ``allow_uncertified=True``; ``corners`` holds (gait_id, why) of each, ``field`` is
    ``allow_uncertified`` (the parameter that would accept them)."""

    def __init__(self, message: str, corners: list[tuple[str, str]]):
        super().__init__(message, field="allow_uncertified")
        self.corners = corners


@dataclass(kw_only=True)
class Blend(Trajectory):
    """A blended gait sampled at ``rate_hz``: a ``Trajectory`` (its touchdowns at the corners'
    weighted mean touchdown phase) with where it came from; ``sources`` are the
    (gait_id, weight) pairs used, ``exact`` whether the point is a grid point, ``uncertified``
    the (gait_id, why) of each corner used that is not usable (only with ``allow_uncertified``)."""

    family: str
    point: dict[str, float]  # the query point on the family's axes
    stride: np.ndarray  # (2,) m, blended (dx, dz)
    sources: list[tuple[str, float]]
    exact: bool
    uncertified: list[tuple[str, str]] = field(default_factory=list)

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
            raise CellNotSolved(f"gaits {ref.gait_id!r} and {g.gait_id!r} have different stance sequences "
                                f"({ref.samples.stance} and {g.samples.stance}): cannot blend")
    return gaits, uncertified


def query(
    library: Library,
    family: str,
    params: Mapping[str, Any] | None,
    speed: float | None = None,
    rate_hz: float = 100.0,
    *,
    allow_uncertified: bool = False,
) -> Blend:
    """Blend the solved gaits around ``params`` (+ ``speed``) of ``family``, sampled at ``rate_hz``.

    ``params`` holds the family's terrain axes (e.g. ``{"rise": 0.03}``); ``speed`` is the
    speed axis (it may be given in ``params`` instead).  A corner that did not walk raises
    ``CornerNotCertified`` unless ``allow_uncertified``.  See the module docstring.
    """
    lo_r, hi_r = RATE_RANGE
    rate = _number("rate_hz", rate_hz, f"[{lo_r:g}, {hi_r:g}] Hz")
    if not lo_r <= rate <= hi_r:
        raise QueryError(f"rate_hz = {float(rate)!r} is outside the valid range [{lo_r:g}, {hi_r:g}] Hz", field="rate_hz")
    axes, point = _point(library, family, params, speed)
    corners = cell_weights(axes, point)

    gaits, uncertified = _corner_gaits(library, family, axes, point, corners, bool(allow_uncertified))
    ref = gaits[0][0]
    sources = [(g.gait_id, float(w)) for g, w in gaits]
    exact = len(gaits) == 1
    names = {"q_names": list(ref.q_names), "u_names": list(ref.u_names), "contact_names": list(ref.contact_names),
             "stance": list(ref.samples.stance)}
    if exact and abs(ref.samples.rate_hz - rate) <= 1e-9 * rate:
        s = ref.samples
        return Blend(t=s.t.copy(), q=s.q.copy(), v=s.v.copy(), vdot=s.vdot.copy(), u=s.u.copy(),
                     forces=s.forces.copy(), touchdowns=s.touchdowns.copy(), mode=s.mode.copy(), rate_hz=rate,
                     family=family, point=point, stride=np.asarray(ref.stride, float).copy(), sources=sources,
                     exact=True, uncertified=uncertified, **names)

    spans = [float(g.samples.t[-1] - g.samples.t[0]) for g, _ in gaits]
    for (g, _), T in zip(gaits, spans):
        if not T > 0.0:
            raise CellNotSolved(f"gait {g.gait_id!r} has samples spanning {T:g} s: cannot blend")
    duration = sum(w * T for (_, w), T in zip(gaits, spans))
    t0 = sum(w * float(g.samples.t[0]) for g, w in gaits)
    t = _times(t0, duration, rate)
    at = (t - t0) / duration
    out = {k: 0.0 for k in ("q", "v", "vdot", "u", "forces")}
    td_phase = np.zeros(len(ref.samples.touchdowns))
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
    stride = sum(w * np.asarray(g.stride, float) for g, w in gaits)
    return Blend(t=t, touchdowns=t0 + td_phase * duration, rate_hz=rate, family=family, point=point, stride=stride,
                 sources=sources, exact=exact, uncertified=uncertified, **out, **names)
