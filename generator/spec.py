"""What to solve: a gait specification (frozen, hashable, stored with every gait).

Every default of the planner lives here, in ``Weights``, ``Limits`` and ``Bounds`` and
the ``GaitSpec`` fields, each with a line saying what it is for.  ``GaitSpec.from_dict``
validates a spec read from TOML/JSON and names the field and the valid range when
something is wrong.  ``EXPERIMENTS`` are the paper's three cases (and stairs down).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from gaitlib.generator.families import FAMILIES, Family, terrain_classes
from gaitlib.generator.terrain import Flat, Stairs, Terrain, TerrainError, terrain_from_dict


class SpecError(ValueError):
    """A gait spec is invalid; the message names the field and the valid range."""


@dataclass(frozen=True)
class Weights:
    """Cost weights (eq. 14), on scaled variables."""

    effort: float = 1.0  # h * sum (u / u_max)^2
    smooth: float = 0.02  # sum over adjacent knots of squared differences of q, v, u/u_max
    slack: float = 20.0  # K_high (s - c (e1 - e0))^2, the slack induction term
    centre: float = 0.0  # squared foothold offset from the tread centre (m^2): margin for tracking drift
    impact: float = 0.5  # sum of squared touchdown impulses (units of m g x 0.05 s): soft landings


@dataclass(frozen=True)
class Limits:
    """Gait-shaping constraints: what makes a gait realistic, not just feasible."""

    apex_clearance: float = 0.04  # m: swing foot at mid-swing above the higher of its two treads
    edge_margin: float = 0.01  # m: d* = riser top + this (the slacked safe height), risers stepped up
    edge_margin_down: float = 0.01  # m: the same for risers stepped down (eqs. 11-13)
    # m: what the riser stepped up onto asks at the last knot before touchdown, above the
    # landing tread (edge_margin: d*, the paper's form; 0: the tread's top, no forced drop)
    landing_margin: float = 0.01
    # m: lower bound of the slack of the riser crossed right after lift-off: the toe stays
    # this far off that riser's face until above d* (0 is the paper's form; 5 mm the authors' code's)
    edge_lead: float = 0.005
    slack_c: float = 0.5  # c of eqs. 10-13 (the paper's 0.5)
    pitch_band: float = 0.15  # rad: |torso pitch| at every knot
    knee_min: float = 0.35  # rad: knees stay bent (no locked-knee walking)
    foothold_margin: float = 0.01  # m: safe tread (eq. 8) shrunk by this much more at each end
    swing_clearance: float = 0.01  # m: swing foot above the lowest nearby tread between lift-off and touch-down
    position_margin: float = 0.005  # rad: joint limits shrunk by this at knots and midpoints (a restored path overshoots them)
    speed_margin: float = 0.9  # joint speeds bounded by this fraction of the limit at knots and midpoints
    torque_margin: float = 1.0  # inputs bounded by this fraction of the rated torque
    force_max: float = 3.0  # contact normal force per point, in units of m g
    # on a bounded tread or pile, the landing foot's centre, just before its impact, moves at most
    # this many times as fast forward (or back) as down: a tread a few mm off its planned height then
    # moves the foothold by at most about this many times as much (0: off; the soft-landing cost alone
    # lands piles gaits 3-4x as flat, 2.5 cm short on a pile 8 mm higher: BENCHMARKS.md, session 21)
    landing_slope: float = 2.0


@dataclass(frozen=True)
class Bounds:
    """The program's remaining box bounds: wide, not gait-shaping (a solution does not sit on them).

    A spec stores and hashes only the fields that differ from these defaults
    (``GaitSpec.to_dict``), so gait ids and spec keys of older gaits stay valid."""

    base_z_min: float = 0.3  # m: base (hip) height, world z, at every knot
    base_z_max: float = 1.2
    base_speed: float = 5.0  # m/s, rad/s: |base x, z and pitch velocity| at every knot
    joint_speed: float = 10.0  # rad/s: |joint velocity| of a joint the model gives no speed limit
    acceleration: float = 200.0  # m/s^2, rad/s^2: |vdot| of every coordinate at every knot
    velocity_slack: float = 0.05  # |gamma|, DIRCON's velocity slack at each collocation point (m/s)
    h_min: float = 0.005  # s: time step of a mode
    h_max: float = 0.1
    stride_min: float = 0.05  # m: the stride where it is free (flat ground, pinned level stairs)
    stride_max: float = 2.0
    impulse_max: float = 10.0  # touchdown impulse normal per point <= this x limits.force_max (units of m g x IMPULSE_SCALE)
    landing_slack_max: float = 0.95  # slack of the riser stepped up onto: < this x the riser's low tread width

    def changed(self) -> dict[str, float]:
        """The fields that differ from the defaults (what a spec stores and hashes)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != f.default}


# "ipopt": IPOPT with the exact Hessian through CasADi (generator.nlp); "snopt": Drake's
# SNOPT; "ipopt-lbfgs": Drake's IPOPT, limited-memory (Drake supplies no Hessian).
SOLVERS = ("ipopt", "snopt", "ipopt-lbfgs")


@dataclass(frozen=True)
class GaitSpec:
    """One gait to solve: terrain, speed, the LSP-RSP-LSP mode sequence, weights."""

    terrain: Terrain = field(default_factory=Flat)
    speed: float = 0.5  # m/s, average forward speed
    speed_mode: str = "equal"  # "equal" or "min" (speed is a lower bound, as on piles)
    knots: tuple[int, int, int] = (10, 20, 10)  # knots per mode, virtual knots included
    duration: tuple[float, float] = (1.0, 1.0)  # bounds on the total gait duration (s)
    solver: str = "ipopt"  # one of SOLVERS
    max_iterations: int = 3000  # IPOPT iterations (SNOPT: major iterations)
    tolerance: float = 1e-6  # IPOPT tol and constr_viol_tol (SNOPT: major feasibility / optimality)
    weights: Weights = field(default_factory=Weights)
    limits: Limits = field(default_factory=Limits)
    bounds: Bounds = field(default_factory=Bounds)  # stored only where it differs from the defaults

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------ serialization
    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["terrain"] = self.terrain.to_dict()
        d["knots"] = list(self.knots)
        d["duration"] = list(self.duration)
        d["bounds"] = self.bounds.changed()
        if not d["bounds"]:  # the defaults: keys and stored specs of older gaits unchanged
            del d["bounds"]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def key(self) -> str:
        """A short stable hash of the spec (gait ids, caches)."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GaitSpec:
        if not isinstance(d, dict):
            raise SpecError(f"a gait spec must be a table, got {type(d).__name__}")
        d = dict(d)
        valid = {f.name for f in fields(cls)}
        unknown = set(d) - valid
        if unknown:
            raise SpecError(f"unknown spec field(s) {sorted(unknown)}; valid: {sorted(valid)}")
        try:
            if "terrain" in d:
                d["terrain"] = terrain_from_dict(d["terrain"])
        except TerrainError as e:
            raise SpecError(str(e)) from None
        for name, sub in (("weights", Weights), ("limits", Limits), ("bounds", Bounds)):
            if name in d:
                if not isinstance(d[name], dict):
                    raise SpecError(f"{name} must be a table")
                bad = set(d[name]) - {f.name for f in fields(sub)}
                if bad:
                    raise SpecError(f"unknown {name} field(s) {sorted(bad)}; valid: {[f.name for f in fields(sub)]}")
                d[name] = sub(**d[name])
        for name in ("knots", "duration"):
            if name in d:
                if not isinstance(d[name], (list, tuple)):
                    raise SpecError(f"{name} must be a list, got {d[name]!r}")
                d[name] = tuple(d[name])
        return cls(**d)

    def with_(self, **changes: Any) -> GaitSpec:
        return replace(self, **changes)


def _num(name: str, value: Any, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(f"{name} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise SpecError(f"{name} = {value:g} is outside the valid range [{lo:g}, {hi:g}]")


def _validate(s: GaitSpec) -> None:
    if not isinstance(s.terrain, terrain_classes()):
        *most, last = (c.__name__ for c in terrain_classes())
        raise SpecError(f"terrain must be {', '.join(most)} or {last}, got {type(s.terrain).__name__}")
    from gaitlib.generator.robot import default_robot

    try:
        s.terrain.validate_foot(default_robot().foot_geometry["length"])
    except TerrainError as e:
        raise SpecError(str(e)) from None
    _num("speed", s.speed, 0.05, 2.0)
    if s.speed_mode not in ("equal", "min"):
        raise SpecError(f"speed_mode = {s.speed_mode!r} must be 'equal' or 'min'")
    if len(s.knots) != 3 or any(isinstance(k, bool) or not isinstance(k, int) for k in s.knots):
        raise SpecError(f"knots must be three integers (LSP, RSP, LSP), got {s.knots!r}")
    for i, k in enumerate(s.knots):
        if not 3 <= k <= 100:
            raise SpecError(f"knots[{i}] = {k} is outside the valid range [3, 100]")
    if len(s.duration) != 2:
        raise SpecError(f"duration must be [min, max] seconds, got {s.duration!r}")
    _num("duration[0]", s.duration[0], 0.2, 5.0)
    _num("duration[1]", s.duration[1], 0.2, 5.0)
    if s.duration[0] > s.duration[1]:
        raise SpecError(f"duration = {list(s.duration)}: min must not exceed max")
    if s.solver not in SOLVERS:
        raise SpecError(f"solver = {s.solver!r} must be one of {', '.join(map(repr, SOLVERS))}")
    if isinstance(s.max_iterations, bool) or not isinstance(s.max_iterations, int) or not 1 <= s.max_iterations <= 100000:
        raise SpecError(f"max_iterations = {s.max_iterations!r} must be an integer in [1, 100000]")
    _num("tolerance", s.tolerance, 1e-10, 1e-2)
    for f in fields(Weights):
        _num(f"weights.{f.name}", getattr(s.weights, f.name), 0.0, 1e6)
    lim = s.limits
    _num("limits.apex_clearance", lim.apex_clearance, 0.0, 0.3)
    _num("limits.edge_margin", lim.edge_margin, 0.0, 0.1)
    _num("limits.edge_margin_down", lim.edge_margin_down, 0.0, 0.1)
    _num("limits.landing_margin", lim.landing_margin, 0.0, 0.1)
    _num("limits.edge_lead", lim.edge_lead, 0.0, 0.05)
    _num("limits.slack_c", lim.slack_c, 0.01, 0.99)
    _num("limits.pitch_band", lim.pitch_band, 0.01, 1.5)
    _num("limits.knee_min", lim.knee_min, 0.0, 1.5)
    _num("limits.swing_clearance", lim.swing_clearance, 0.0, 0.2)
    _num("limits.position_margin", lim.position_margin, 0.0, 0.1)
    _num("limits.foothold_margin", lim.foothold_margin, 0.0, 0.2)
    _num("limits.speed_margin", lim.speed_margin, 0.1, 1.0)
    _num("limits.torque_margin", lim.torque_margin, 0.1, 1.0)
    _num("limits.force_max", lim.force_max, 0.5, 20.0)
    _num("limits.landing_slope", lim.landing_slope, 0.0, 100.0)
    _validate_bounds(s.bounds)


def _validate_bounds(b: Bounds) -> None:
    for f in fields(Bounds):
        _num(f"bounds.{f.name}", getattr(b, f.name), 1e-6, 1e3)  # positive (h = 0 would divide by zero)
    for lo, hi in (("base_z_min", "base_z_max"), ("h_min", "h_max"), ("stride_min", "stride_max")):
        if getattr(b, lo) > getattr(b, hi):
            raise SpecError(f"bounds.{lo} = {getattr(b, lo):g} exceeds bounds.{hi} = {getattr(b, hi):g}")
    _num("bounds.landing_slack_max", b.landing_slack_max, 0.0, 1.0)


def _experiment(fam: Family, value: float | None) -> GaitSpec:
    """A paper's case of family ``fam``: its seed point (terrain axis at ``value``), the fixed
    terrain parameter's default, the family's speed mode and duration rule."""
    grid = fam.seed if value is None else {**fam.seed, fam.axis.name: value}
    duration = fam.duration(grid)
    return GaitSpec(terrain=fam.terrain_at(grid), speed=grid[fam.speed.name], speed_mode=fam.speed_mode,
                    **({} if duration is None else {"duration": duration}))


# The paper's cases, by name (generator.families: each family's ``experiments``):
# Sec. 4.2: flat, 0.5 m/s, 10+20+10 knots, 1.0 s.
# Sec. 4.3: treads 22 cm, 3 cm rise (and -3 cm: stairs down), 0.5 m/s.  A step per tread fixes
# the stride at 2 x 0.22 m, so 0.5 m/s needs 0.88 s: the total duration is free in [0.6, 1.0] s.
# Sec. 4.4: piles 25 cm long, 11 cm gaps, speed >= 0.5 m/s, duration in [0.6, 1.2] s.
EXPERIMENTS: dict[str, GaitSpec] = {name: _experiment(fam, value) for fam in FAMILIES.values()
                                    for name, value in fam.experiments}


def stepping_stone(spec: GaitSpec) -> GaitSpec | None:
    """The gait whose solution is ``spec``'s default guess, or None (the kinematic guess).

    Stairs up start from the level staircase of the same run, speed and duration bounds;
    stairs down from the stairs up of the same |rise| (and so, in turn, from level).  On
    the paper's cases (BENCHMARKS.md): level 17 s, +3 cm from it 30 s, -3 cm from that
    64 s, against 91 s and 240 s from the kinematic guess; stairs down straight from level
    took over two minutes.  A SNOPT device: IPOPT with the exact Hessian solves stairs up
    and down from the kinematic guess in 5 s (BENCHMARKS.md), so other solvers get None."""
    t = spec.terrain
    if spec.solver == "snopt" and isinstance(t, Stairs) and t.rise != 0:
        return spec.with_(terrain=replace(t, rise=0.0 if t.rise > 0 else -t.rise))
    return None


def experiment(name: str) -> GaitSpec:
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise SpecError(f"unknown experiment {name!r}; valid: {sorted(EXPERIMENTS)}") from None


# The walk retry (issue 17): a gait that solves but falls in its closed-loop simulation is solved
# again, warm from itself, with these margins (m) before it is stored as "solved, fell".  They
# answer the falls read in the nightlies: the swing toe striking a riser's corner between knots
# (edge margins, the lead off the riser behind), a foot landing near a tread's or pile's end after
# the tracking drifted (foothold margin), the sole brushing a tread mid-swing (swing clearance).
ROBUST_LIMITS: dict[str, float] = {"edge_margin": 0.025, "edge_margin_down": 0.02, "edge_lead": 0.01,
                                   "foothold_margin": 0.03, "swing_clearance": 0.02}


def robust(spec: GaitSpec, margins: dict[str, float] | None = None) -> GaitSpec:
    """``spec`` with every margin of ``margins`` (default ``ROBUST_LIMITS``) at least that large:
    a margin the spec already sets larger is kept.  SpecError names a key that is not a margin."""
    margins = ROBUST_LIMITS if margins is None else margins
    bad = set(margins) - set(ROBUST_LIMITS)
    if bad:
        raise SpecError(f"robust margins: unknown field(s) {sorted(bad)}; valid: {sorted(ROBUST_LIMITS)}")
    lim = spec.limits
    return spec.with_(limits=replace(lim, **{k: max(float(v), getattr(lim, k)) for k, v in margins.items()}))
