"""Interpolated lookups: blend the solved gaits at the corners of a grid cell, mode by mode.

``query(library, family, params, speed, rate_hz)`` places the query point on the
family's grid axes, takes the cell around it and multilinear weights over the axes
(corners of zero weight are dropped, so a point on a grid value only uses the gaits on
that value, and the blend is continuous across cell boundaries).

**Mode-aligned blending** (issue 16).  The corners must share their stance sequence
(else ``ModeMismatch``).  Mode ``m`` of the blend lasts ``T_m = sum w_i T_m^i`` (the
corners' mode durations, from their knots), so the blend's touchdowns are the blended
instants and every corner touches down there: at local phase ``p`` of mode ``m`` corner
``i`` is evaluated at ``tau_i = s_m^i + p T_m^i`` within its own mode ``m``, through its exact
trajectory (``Gait.trajectory()``: cubic Hermite q and v, first-order hold u, forces through
the knots and collocation points; ``piecewise.evaluate`` takes every corner at once), never
across a touchdown.  A sample at a touchdown instant belongs to the post-impact mode
(``trajectory.modes_at``).

* joints ``sum w_i x_i(tau_i)``; joint v and vdot the time derivatives of the blended joints,
  ``sum w_i r_i v_i`` and ``sum w_i r_i^2 vdot_i`` with ``r_i = T_m^i / T_m``; u and forces
  weighed like the accelerations they balance, ``w_i r_i^2 / sum_j w_j r_j^2``
  (``library.timewarp``), never recomputed by inverse dynamics.
* forces on the foot that is not in stance are exactly 0.0.
* **projection** (``library.projection`` on the library's ``robot_urdf``): the blended
  configuration is put back on its stance foot's constraint, flat (its two contact points level),
  the centre of its points on the blended foothold of the mode ``sum w_i foothold_m^i`` (its
  height is the query terrain's tread height, since tread heights are affine in the terrain
  axis), at rest (``J v = 0``), and accelerating as its corners' own stance feet do
  (``J vdot + Jdot v``: zero at their knots, not quite between them; ``_stance_accel``), each by
  the least change in the robot's mass metric.  At each touchdown both feet are first put on
  their footholds (``_landing_changes``), so q is continuous.  Measured on the s15 nightly's
  cell check points (``blend_check.judge``, every figure, residual <= 5e-3 m g): flat 9/15 ->
  15/15, piles 496/750 -> 750/750, stairs 129/877 -> 583/877 against the first mode-aligned
  blend (u and forces weighed by w, the base alone following from the stance foot, a periodic
  stride's first mode blended with first modes).
* a periodic stride's split stance (its first and last modes) is blended as one stance
  (``library.timewarp``, ``wrap``).
* the swing foot is not adjusted: whether it clears the terrain is the judge's to say
  (``generator.blend_check``).

**A function of time.**  The blend is defined at every instant, not only at samples:
``Blend.trajectory()`` (or ``blend_trajectory``, which ``query`` samples) is a
``BlendTrajectory`` with the interface of ``Gait.trajectory()`` (``sample(times)``,
``at(rate_hz)`` up to ``piecewise.RATE_RANGE``, ``mode_of``, ``stance_of``, the blended
touchdowns); the exports sample it at any rate.  It is not a polynomial (the projection is
not), so it has no Drake form.

``exact`` is True at a grid point; then the blend is that gait's samples (bit for bit when
``rate_hz`` is the stored rate, else its exact trajectory at the new times, ``method``
"restored").  ``Blend.method`` says how an answer was made; a library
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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library.certificates import Certificate, of_answer
from gaitlib.library.gait import Gait, GaitInfo
from gaitlib.library.kinematics import ModelError
from gaitlib.library.piecewise import CallableTrajectory, PiecewiseTrajectory, evaluate, shared_trajectory
from gaitlib.library.projection import StanceModel, stance_model
from gaitlib.library.reader import Axis, Library
from gaitlib.library.timewarp import ModeWarp
from gaitlib.library.trajectory import SIDES, Trajectory, modes_at

__all__ = ["METHODS", "RATE_RANGE", "Blend", "BlendTrajectory", "CellNotCertified", "CellNotSolved", "CornerNotCertified", "ModeMismatch", "QueryError",
           "blend_trajectory", "cell_weights", "query"]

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
    _trajectory: BlendTrajectory | None = field(default=None, repr=False, compare=False)

    def trajectory(self) -> BlendTrajectory:
        """The same blend at any time (``sample(times)``, ``at(rate_hz)``: the interface of
        ``Gait.trajectory()``); ValueError for a Blend not made by ``query``."""
        if self._trajectory is None:
            raise ValueError("this Blend was not made by interpolate.query: it has no trajectory")
        return self._trajectory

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


# ------------------------------------------------------------------ the corners' exact trajectories
def _exact(g: Gait) -> PiecewiseTrajectory:
    """The corner's exact trajectory (``Gait.trajectory()``, cached while the shared gait lives);
    CellNotSolved when it cannot be restored (a mode with a single knot)."""
    try:
        return shared_trajectory(g)
    except ValueError as e:
        raise CellNotSolved(f"gait {g.gait_id!r} cannot be restored: {e}") from None


@functools.lru_cache(maxsize=64)
def _sides(stance: tuple[str, ...], contact_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(M,) the index in ``SIDES`` of each mode's stance side, and (M, contacts) whether each contact
    point is on it (read-only: shared by every blend of these names)."""
    side = np.array([SIDES.index(sd) for sd in stance])
    on = np.array([[n.startswith(sd + "_") for n in contact_names] for sd in stance])
    side.flags.writeable = on.flags.writeable = False
    return side, on


def _periodic(corners: list[PiecewiseTrajectory], strides: np.ndarray, stance: list[str], model: StanceModel) -> bool:
    """Whether every corner is a periodic stride that starts and ends in one stance (its last knot
    its first moved by its stride, velocities equal): then its first and last modes are one stance
    and the blend takes them so (``library.timewarp``, ``wrap``)."""
    if len(stance) < 3 or stance[0] != stance[-1]:
        return False
    for c, (dx, dz) in zip(corners, strides):
        x, nq = c.layout.x, c.layout.nq
        step = x[-1, :2 * nq] - x[0, :2 * nq]
        step[model.ix] -= dx
        step[model.iz] -= dz
        if np.max(np.abs(step)) > 1e-6:
            return False
    return True


def _landing_changes(model: StanceModel, corners: list[PiecewiseTrajectory], w: np.ndarray, side_index: np.ndarray,
                     footholds: np.ndarray) -> np.ndarray:
    """(M + 1, nq) ``d[m + 1]``: the change of the blended configuration at the end of mode m that
    puts both feet flat on their footholds, ``footholds[m]`` and ``footholds[m + 1]``
    (``StanceModel.touchdown_change``: the least change in the mass metric; ``d[0]``, ``d[M]``:
    zero).

    The blend is not linear in the pose: at a touchdown its feet are a little (millimetres) off
    their footholds.  ``_land`` fades the change in over mode m and out over mode m + 1, so at the
    touchdown the configuration already stands on both footholds, the projections onto either
    foot leave it as it is, and q is continuous."""
    n_modes = len(side_index)
    d = np.zeros((n_modes + 1, len(corners[0].q_names)))
    if n_modes < 2:
        return d
    q_td = sum(wc * c.touchdown_q for c, wc in zip(corners, w))  # at each touchdown
    d[1:n_modes] = model.touchdown_change(q_td, side_index[:-1], footholds[:-1], side_index[1:], footholds[1:])
    return d


def _land(out: dict[str, np.ndarray], d: np.ndarray, mode: np.ndarray, p: np.ndarray, T_m: np.ndarray) -> None:
    """In place: the landing changes ``d`` (``_landing_changes``) faded by the quintic ``s(p)`` of
    the local phase (zero slope and curvature at both ends), with its time derivatives."""
    up, down = d[mode + 1], d[mode]  # the leg landing at this mode's end, the one that landed at its start
    sig = ((6 * p - 15) * p + 10) * p**3
    dsig = (30 * p * p * (p - 1) ** 2 / T_m[mode])[:, None]
    ddsig = (60 * p * (2 * p - 1) * (p - 1) / T_m[mode] ** 2)[:, None]
    out["q"] += sig[:, None] * up + (1.0 - sig)[:, None] * down
    out["v"] += dsig * (up - down)
    out["vdot"] += ddsig * (up - down)


def _stance_accel(model: StanceModel, warp: ModeWarp, x: dict[str, np.ndarray], mode: np.ndarray,
                  side: np.ndarray) -> np.ndarray:
    """(N, 3) the corners' own stance-foot accelerations (``J vdot + Jdot v``) weighed like
    accelerations (w r^2): what the projection leaves in the blend.  A solved gait holds its stance
    foot's acceleration constraint at its knots only; between them its forces balance its own
    accelerations (up to ~0.03 m/s^2 off the constraint after a touchdown on stairs), so the blend
    keeps them and tends to its gait at a grid point."""
    C, N, nq = x["q"].shape
    own = model.stance_accel(*(x[k].reshape(C * N, nq) for k in ("q", "v", "vdot")), np.tile(side, C))
    return warp.blend({"vdot": own.reshape(C, N, 3)}, mode)["vdot"]


# ------------------------------------------------------------------ the blend as a function of time
class BlendTrajectory(CallableTrajectory):
    """A blend at any time (``Blend.trajectory()``, ``blend_trajectory``): the interface of
    ``PiecewiseTrajectory`` (``sample(times)`` / ``traj(times)``, ``at(rate_hz)``, ``mode_of``,
    ``stance_of``, ``touchdowns``: the blended instants), but sampling gives a ``Blend``.

    ``method`` "mode-aligned": the corners' exact trajectories evaluated in the blend's per-mode
    phase and projected (module docstring); it is not a polynomial, so ``breaks`` are the
    instants where the corners' pieces meet (their knots mapped into blend time: the start, the
    touchdowns, the end included).  "restored" (a grid point): its gait's exact trajectory
    itself.  "global-phase": the pre-issue-16 blend (linear in its corners' samples)."""

    def __init__(self, gaits: list[tuple[Gait, float]], model: StanceModel | None, method: str,
                 info: dict[str, Any]) -> None:
        ref = gaits[0][0]
        self.q_names, self.u_names = list(ref.q_names), list(ref.u_names)
        self.contact_names, self.stance = list(ref.contact_names), list(ref.samples.stance)
        self.method, self._info, self._ref = method, info, ref
        self._w = np.array([w for _, w in gaits])
        self.footholds: np.ndarray | None = None
        if method == "global-phase":
            self._init_global(gaits)
            return
        self._corners = [_exact(g) for g, _ in gaits]
        self._starts = np.array([c.mode_starts for c in self._corners])  # (C, M)
        self._lengths = np.array([c.mode_ends for c in self._corners]) - self._starts
        self._strides = np.array([np.asarray(g.stride, float) for g, _ in gaits])  # (C, 2) m
        self._periodic = method == "mode-aligned" and model is not None and _periodic(self._corners, self._strides,
                                                                                     self.stance, model)
        self._warp = ModeWarp(self._w, self._starts, self._lengths, wrap=self._periodic)
        self._T = self._warp.T  # (M,) the blended mode durations
        if np.any(self._T <= 0.0):
            raise CellNotSolved(f"gaits {[g.gait_id for g, _ in gaits]} have a mode of zero duration: cannot blend")
        self._t0, self._mode_start = self._warp.t0, self._warp.mode_start
        self._t1 = self._t0 + float(self._T.sum())
        self.touchdowns = self._mode_start[1:]
        self._side, self._on_side = _sides(tuple(self.stance), tuple(self.contact_names))
        missing = [g.gait_id for g, _ in gaits if g.footholds is None]
        if missing and method == "mode-aligned":
            raise CellNotSolved(f"gaits {missing} store no footholds: cannot project a blend of them")
        self.footholds = None if missing else sum(wc * np.asarray(g.footholds, float) for g, wc in gaits)
        self._model = None if method == "restored" else model
        self._landing = None if self._model is None else _landing_changes(self._model, self._corners, self._w,
                                                                           self._side, self.footholds)

    def _init_global(self, gaits: list[tuple[Gait, float]]) -> None:
        spans = [float(g.samples.t[-1] - g.samples.t[0]) for g, _ in gaits]
        for (g, _), T in zip(gaits, spans):
            if not T > 0.0:
                raise CellNotSolved(f"gait {g.gait_id!r} has samples spanning {T:g} s: cannot blend")
        self._spans, self._samples = spans, [g.samples for g, _ in gaits]
        duration = float(self._w @ spans)
        self._t0 = float(sum(w * float(g.samples.t[0]) for g, w in gaits))
        self._t1 = self._t0 + duration
        td = sum(w * (g.samples.touchdowns - g.samples.t[0]) / T for (g, w), T in zip(gaits, spans))
        self.touchdowns = self._t0 + np.asarray(td, float).reshape(-1) * duration

    @property
    def start(self) -> float:
        return self._corners[0].start if self.method == "restored" else self._t0

    @property
    def end(self) -> float:
        return self._corners[0].end if self.method == "restored" else self._t1

    @property
    def exact(self) -> bool:
        return bool(self._info["exact"])

    @property
    def stride(self) -> np.ndarray:
        """(dx, dz) m: the blended stride (a periodic blend's next stride starts moved by it)."""
        return self._info["stride"].copy()

    @property
    def answer(self) -> dict[str, Any]:
        """Where the blend comes from (as a ``Blend`` says): family, point, sources, uncertified, certificate."""
        return {k: self._info[k] for k in ("family", "point", "sources", "uncertified", "certificate")}

    @property
    def breaks(self) -> np.ndarray:
        """The instants where the corners' pieces meet, in blend time (see the class docstring)."""
        if self.method == "restored":
            return self._corners[0].breaks
        if self.method == "global-phase":
            rel = [(s.t - s.t[0]) / T for s, T in zip(self._samples, self._spans)]
            return np.unique(np.clip(self._t0 + np.concatenate(rel) * (self._t1 - self._t0), self._t0, self._t1))
        inner = [self._warp.blend_time(c, m, p.t[1:-1]) for c, tr in enumerate(self._corners)
                 for m, p in enumerate(tr.modes)]
        return np.unique(np.concatenate([self._mode_start, [self._t1], *inner]))

    def sample(self, times: Any, rate_hz: float | None = None) -> Blend:
        """The blend at ``times`` (post-impact at a touchdown; clamped to its span), as a ``Blend``."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if self.method == "restored":
            tr = self._corners[0].sample(times)
            x = {k: getattr(tr, k) for k in ("q", "v", "vdot", "u", "forces")}
        else:
            x = (self._global if self.method == "global-phase" else self._mode_aligned)(times)[1]
        return self._blend(times, x, None, rate_hz)  # the Blend derives the mode of each time (post-impact)

    def _blend(self, t: np.ndarray, x: dict[str, np.ndarray], mode: np.ndarray | None, rate_hz: float | None,
               method: str | None = None) -> Blend:
        i = self._info
        return Blend(t=t, **x, touchdowns=self.touchdowns.copy(), mode=mode, rate_hz=rate_hz,
                     q_names=list(self.q_names), u_names=list(self.u_names), contact_names=list(self.contact_names),
                     stance=list(self.stance), family=i["family"], point=dict(i["point"]),
                     stride=i["stride"].copy(), sources=list(i["sources"]), exact=self.exact,
                     uncertified=list(i["uncertified"]), certificate=i["certificate"], method=method or self.method,
                     footholds=None if self.footholds is None else self.footholds.copy(), _trajectory=self)

    def _stored(self) -> Blend:
        """A grid point's stored samples, bit for bit (``method`` "samples")."""
        s = self._ref.samples
        x = {k: getattr(s, k).copy() for k in ("q", "v", "vdot", "u", "forces")}
        return self._blend(s.t.copy(), x, s.mode.copy(), self._info["rate_hz"], "samples")

    def _mode_aligned(self, t: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The mode-aligned blend at ``t`` (module docstring): each corner at its own time of the
        sample's mode, blended, the non-stance forces zeroed, landed and projected."""
        mode = modes_at(self.touchdowns, t)
        p = self._warp.phase(t, mode)
        tau, cmode, shift = self._warp.corner_times(mode, p)  # (C, N) each corner's time, its mode, its stride
        x = evaluate([c.layout for c in self._corners], cmode, tau)
        if self._periodic:  # a corner taken one stride earlier or later (library.timewarp, wrap)
            x["q"][:, :, self._model.ix] += shift * self._strides[:, [0]]
            x["q"][:, :, self._model.iz] += shift * self._strides[:, [1]]
        out = self._warp.blend(x, mode)
        out["forces"][~self._on_side[mode]] = 0.0  # a foot not in stance carries no force
        if self._model is not None:
            _land(out, self._landing, mode, p, self._T)
            side = self._side[mode]
            self._model.project(out["q"], out["v"], out["vdot"], side, self.footholds[mode],
                                accel=_stance_accel(self._model, self._warp, x, mode, side))
        return mode, out

    def _global(self, t: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The blend before issue 16, in one global phase (kept for ``generator.blend_bench --old``):
        every corner re-timed to ``phi = (t - t0) / T_i``, touchdowns at the mean touchdown phase."""
        duration = self._t1 - self._t0
        at = np.clip((t - self._t0) / duration, 0.0, 1.0)
        out: dict[str, Any] = {k: 0.0 for k in ("q", "v", "vdot", "u", "forces")}
        for s, w, T in zip(self._samples, self._w, self._spans):
            phase = (s.t - s.t[0]) / T
            r = T / duration  # d(phase)/dt of this gait relative to the blend's
            where = _weights(phase, at)
            for k, f in (("q", w), ("v", w * r), ("vdot", w * r * r), ("u", w), ("forces", w)):
                out[k] = out[k] + f * _resample(phase, at, getattr(s, k), where)
        return modes_at(self.touchdowns, t), out


def blend_trajectory(library: Library, family: str, params: Mapping[str, Any] | None, speed: float | None = None,
                     *, allow_uncertified: bool = False, _method: str = "mode-aligned",
                     _rate_hz: float | None = None) -> BlendTrajectory:
    """The blend around ``params`` (+ ``speed``) of ``family`` as a function of time (``query``
    samples it; the exports sample it at any rate).  Raises as ``query``."""
    axes, point = _point(library, family, params, speed)
    corners = cell_weights(axes, point)
    gaits, uncertified = _corner_gaits(library, family, axes, point, corners, bool(allow_uncertified))
    certificate = of_answer(library, family, point)
    if not certificate.passed and not allow_uncertified:
        raise CellNotCertified(f"cannot answer at {point} in family {family!r}: its cell is not certified: "
                               + "; ".join(certificate.failures)
                               + " (allow_uncertified=true answers anyway, with the certificate)", certificate)
    ref = gaits[0][0]
    exact = len(gaits) == 1
    info = {"family": family, "point": point, "sources": [(g.gait_id, float(w)) for g, w in gaits], "exact": exact,
            "uncertified": uncertified, "certificate": certificate, "rate_hz": _rate_hz,
            "stride": sum(w * np.asarray(g.stride, float) for g, w in gaits)}
    model = None if _method == "global-phase" else _robot(library, ref)
    if model is None:  # the old blend: asked for, or a library without a robot model
        return BlendTrajectory(gaits, None, "global-phase", info)
    return BlendTrajectory(gaits, model, "restored" if exact else "mode-aligned", info)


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
    ``CornerNotCertified`` unless ``allow_uncertified``.  See the module docstring; the answer's
    ``trajectory()`` evaluates the same blend at any time.
    (``_method="global-phase"``: the old blend, for the benchmark only.)
    """
    lo_r, hi_r = RATE_RANGE
    rate = _number("rate_hz", rate_hz, f"[{lo_r:g}, {hi_r:g}] Hz")
    if not lo_r <= rate <= hi_r:
        raise QueryError(f"rate_hz = {float(rate)!r} is outside the valid range [{lo_r:g}, {hi_r:g}] Hz", field="rate_hz")
    tr = blend_trajectory(library, family, params, speed, allow_uncertified=allow_uncertified, _method=_method,
                          _rate_hz=rate)
    if tr.exact and abs(tr._ref.samples.rate_hz - rate) <= 1e-9 * rate:
        return tr._stored()
    return tr.at(rate)


def _robot(library: Library, ref: Gait) -> StanceModel | None:
    """The projection's model of ``library``'s robot (None: its URDF models no joints)."""
    try:
        return stance_model(library.provenance["robot_urdf"], tuple(ref.q_names), tuple(ref.u_names),
                            tuple(ref.contact_names))
    except ModelError as e:
        raise CellNotSolved(f"cannot blend: the library's robot_urdf does not fit its gaits: {e}") from None
