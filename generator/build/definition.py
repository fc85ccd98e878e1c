"""The sweep definition: a TOML sweep read and validated into frozen dataclasses.

``load_sweep(path)`` / ``load_preset(name)`` / ``parse_sweep(text)`` give a ``Sweep`` (its
``FamilySweep``s); errors name the field and the valid range (``SweepError``).
``Sweep.points()`` expands the grid into ``GridPoint``s (gait id, family, grid, spec).  What
a family is (its axes, ranges, fixed parameter, duration rule, id format) comes from the
registry, ``generator.families``.

TOML layout (every key but the families optional)::

    name = "quick"
    knots = [6, 11, 6]          # per mode; default: GaitSpec's
    time_limit_s = 120          # solver time per attempt (each warm start, then cold if none solved)
    warm_guess = "predict"      # or "copy": the warm start's guess (generator.guess.guess_from_result)
    solver = "ipopt"            # or "snopt", "ipopt-lbfgs" (generator.spec.SOLVERS)
    weights = {smooth = 0.02}   # cost weights (generator.spec.Weights); default: the planner's
    limits = {apex_clearance = 0.04}  # gait-shaping limits (generator.spec.Limits); the same
    walk_strides = 10           # strides each solved gait walks in the closed-loop simulation
    walk_retry = true           # re-solve a gait that falls with generator.spec.ROBUST_LIMITS' margins;
                                # false: no retry; a table ({foothold_margin = 0.04}) overrides those margins
    certify = true              # after assembly, certify every cell (generator.certify; walk_strides strides)
    refine_budget = 0.3         # adaptive refinement: at most this fraction more gaits (0: none; needs certify)
    outlier_tolerance = 0.1     # re-solve a gait costing more than this fraction above the line through its
                                # neighbours, warm from them (generator.build.outliers; 0: never)
    [families.flat]
    speed = [0.4, 0.5, 0.6]     # or {start = 0.3, stop = 0.8, step = 0.05} / {start, stop, num}
    [families.stairs]
    rise = [-0.03, 0.03]        # negative: down
    run = 0.22
    speed = [0.5]
    [families.piles]
    gap = {start = 0.05, stop = 0.20, step = 0.01}
    length = 0.25
    speed = [0.5]
    [[transitions]]             # built after the gaits (generator.transition), one table per pair
    from = "flat:speed=0.4"     # FAMILY:AXIS=V[,AXIS=V...]: a grid point of this sweep, every axis given
    to = "flat:speed=0.5"
    steps = 2                   # touchdowns, in [2, 4] (default 2, as ``gaitlib transition``)

The ``transitions`` may also be written as one array of inline tables, ``transitions = [{from =
"flat:speed=0.4", to = "flat:speed=0.5"}, ...]`` (the same TOML value; a top-level key, so it goes
above the first ``[families...]`` table).  Both ends of a pair are
grid points of this sweep (refinement's values aside), the two gaits must join
(``generator.transition.join_terrain``: a speed change, flat and stairs, flat and piles), and a
pair (from, to) is listed once.

Per family, ``knots``, ``duration``, ``time_limit_s``, ``warm_guess`` and ``solver`` override the
sweep-wide values, and the keys of a family's ``weights`` and ``limits`` tables override
the sweep-wide tables' (``[families.stairs.weights] smooth = 0.2``).  ``warm_guess =
"predict"`` moves the neighbour's solution by the change of the kinematic guess;
``"copy"`` only shifts it onto the new treads (BENCHMARKS.md: the prediction is 1.7x
cheaper on the nightly's steps, but sent one 0.1 m/s flat step to a 20x worse optimum).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import gaitlib.library
from gaitlib.generator.families import FAMILIES, family
from gaitlib.generator.spec import ROBUST_LIMITS, SOLVERS, GaitSpec, Limits, SpecError, Weights, robust
from gaitlib.generator.terrain import TerrainError

PRESET_DIR = Path(gaitlib.library.__file__).resolve().parent / "presets"
TIME_LIMIT_RANGE = (1.0, 36000.0)
MAX_POINTS = 100000
DEFAULT_TIME_LIMIT_S = 600.0
WARM_GUESSES = ("predict", "copy")
_TOP_KEYS = {"name", "knots", "duration", "time_limit_s", "warm_guess", "solver", "weights", "limits", "families",
             "walk_strides", "walk_retry", "certify", "refine_budget", "outlier_tolerance", "transitions"}
_TRANSITION_KEYS = ("from", "to", "steps")
DEFAULT_WALK_STRIDES = 10
WALK_STRIDES_RANGE = (1, 100)
DEFAULT_REFINE_BUDGET = 0.3  # refinement may add this fraction of the grid's gaits (generator.build.refine)
REFINE_BUDGET_RANGE = (0.0, 10.0)
DEFAULT_OUTLIER_TOLERANCE = 0.1  # generator.build.outliers: a gait this far above its neighbours' line is re-solved
OUTLIER_TOLERANCE_RANGE = (0.0, 10.0)
# the keys of a family's table besides its terrain axis and fixed parameter
_FAMILY_KEYS = {"speed", "knots", "duration", "time_limit_s", "speed_mode", "warm_guess", "solver", "weights", "limits"}
_SHAPING = (("weights", Weights), ("limits", Limits))


class SweepError(ValueError):
    """A sweep definition is invalid; the message names the field and the valid range."""


@dataclass(frozen=True)
class FamilySweep:
    family: str  # a name in generator.families.FAMILIES
    axes: tuple[tuple[str, tuple[float, ...]], ...]  # ((name, values), ...), speed last
    fixed: float | None  # the family's fixed terrain parameter (stairs run / pile length, m)
    knots: tuple[int, int, int]
    duration: tuple[float, float] | None  # None: the family's duration rule, per point
    time_limit_s: float
    speed_mode: str
    warm_guess: str = "predict"  # "predict" | "copy" (generator.guess.guess_from_result)
    weights: tuple[tuple[str, float], ...] = ()  # cost weights that differ from the planner's defaults
    limits: tuple[tuple[str, float], ...] = ()  # gait-shaping limits that differ from the defaults
    solver: str = GaitSpec.solver  # generator.spec.SOLVERS

    def axes_dict(self) -> dict[str, list[float]]:
        return {n: list(v) for n, v in self.axes}


@dataclass(frozen=True)
class GridPoint:
    gait_id: str
    family: str
    index: tuple[int, ...]
    grid: tuple[tuple[str, float], ...]
    spec: GaitSpec
    time_limit_s: float
    warm_guess: str = "predict"

    def grid_dict(self) -> dict[str, float]:
        return dict(self.grid)


@dataclass(frozen=True)
class TransitionPair:
    """A transition a sweep builds (``[[transitions]]``): from grid point ``source`` (gait A) to
    ``target`` (gait B) in ``steps`` touchdowns, solved after both are (``generator.transition``)."""

    gait_id: str  # generator.transition.transition_id
    source: GridPoint
    target: GridPoint
    steps: int
    time_limit_s: float  # solver time: the larger of the two ends'

    def label(self) -> str:
        return f"{self.source.gait_id} -> {self.target.gait_id} ({self.steps} steps)"

    def spec_dict(self) -> dict[str, Any]:
        """What is known of the transition before it is solved (the spec of a failure record;
        a solved one stores ``generator.transition.TransitionSpec``'s)."""
        end = lambda p: {"family": p.family, "grid": p.grid_dict(), "gait_id": p.gait_id}  # noqa: E731
        return {"kind": "transition", "steps": self.steps, "from": end(self.source), "to": end(self.target)}


@dataclass(frozen=True)
class Sweep:
    name: str
    families: tuple[FamilySweep, ...]
    text: str = field(repr=False)  # the TOML it was read from (stored in the library)
    walk_strides: int = DEFAULT_WALK_STRIDES  # strides each solved gait walks in the simulation
    # the walk retry's margins (generator.spec.robust); None: a gait that falls is not re-solved
    retry: tuple[tuple[str, float], ...] | None = tuple(sorted(ROBUST_LIMITS.items()))
    certify: bool = True  # certify every cell after assembly (generator.certify)
    refine_budget: float = DEFAULT_REFINE_BUDGET  # refinement's budget, a fraction of the grid's gaits
    outlier_tolerance: float = DEFAULT_OUTLIER_TOLERANCE  # generator.build.outliers (0: no re-solves)
    # the grid values refinement added (generator.build.refine): ((family, axis, values), ...)
    refined: tuple[tuple[str, str, tuple[float, ...]], ...] = ()
    # the transitions it builds after the gaits, in the order listed (not in ``hash``: a
    # transition's id names its ends and steps, so a checkpoint of it stands for the same program)
    transitions: tuple[TransitionPair, ...] = ()

    def retry_margins(self) -> dict[str, float] | None:
        return None if self.retry is None else dict(self.retry)

    def stored_specs(self, p: GridPoint) -> list[GaitSpec]:
        """The specs a gait of this sweep at ``p`` may be stored under: the point's, and its walk
        retry's (a gait that fell and walked after the re-solve with wider margins)."""
        return [p.spec] + ([robust(p.spec, self.retry_margins())] if self.retry is not None else [])

    def spec_at(self, family: str, grid: dict[str, float]) -> GaitSpec:
        """The spec this sweep gives ``family`` at ``grid`` (on or off the grid's points)."""
        fams = {f.family: f for f in self.families}
        if family not in fams:
            raise SweepError(f"family {family!r} is not in sweep {self.name!r}; valid: {sorted(fams)}")
        return _spec_for(fams[family], grid)

    def with_refined(self, added: dict[str, dict[str, list[float]]]) -> Sweep:
        """This sweep with the grid values ``added`` ({family: {axis: values}}) by refinement."""
        return replace(self, refined=tuple((f, a, tuple(sorted(round(float(v), 9) for v in vs)))
                                           for f, axes in sorted(added.items()) for a, vs in sorted(axes.items()) if vs))

    def refined_of(self, family_name: str) -> dict[str, tuple[float, ...]]:
        """The values refinement added to ``family_name``'s axes ({axis: values})."""
        return {a: vs for f, a, vs in self.refined if f == family_name}

    def axes_of(self, fam: FamilySweep) -> dict[str, list[float]]:
        """A family's axes: the sweep's values and those refinement added, ascending."""
        extra = self.refined_of(fam.family)
        return {n: sorted(set(v) | set(extra.get(n, ()))) for n, v in fam.axes}

    @property
    def hash(self) -> str:
        """Hash of what is solved (the expanded specs of the grid, refinement apart), not of the TOML's formatting."""
        h = hashlib.sha256()
        for p in replace(self, refined=()).points():
            extra = "" if p.warm_guess == "predict" else f":{p.warm_guess}"  # hashes of older sweeps stay valid
            h.update(f"{p.gait_id}:{p.spec.key()}{extra};".encode())
        if (self.walk_strides, self.retry) != (DEFAULT_WALK_STRIDES, Sweep.retry):  # older hashes stay valid
            h.update(f"walk:{self.walk_strides}:{self.retry};".encode())
        return h.hexdigest()[:16]

    def points(self) -> list[GridPoint]:
        """Every grid point, refined values included (their ids spelled as precisely as they need)."""
        out = []
        for fam in self.families:
            extra = self.refined_of(fam.family)
            axes = list(self.axes_of(fam).items())
            for idx in itertools.product(*[range(len(v)) for _, v in axes]):
                grid = tuple((n, axes[i][1][j]) for i, (n, j) in enumerate(zip([n for n, _ in axes], idx)))
                exact = tuple(n for n, x in grid if x in extra.get(n, ()))
                out.append(GridPoint(family(fam.family).gait_id(dict(grid), exact), fam.family, idx, grid,
                                     _spec_for(fam, dict(grid)), fam.time_limit_s, fam.warm_guess))
        ids = [p.gait_id for p in out]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise SweepError(f"grid points share gait ids {dup[:3]}: their values differ below the ids' precision")
        return out


def _duration(fam: FamilySweep, grid: dict[str, float]) -> tuple[float, float]:
    if fam.duration is not None:
        return fam.duration
    rule = family(fam.family).duration(grid, fam.fixed)
    return GaitSpec.duration if rule is None else rule


def _spec_for(fam: FamilySweep, grid: dict[str, float]) -> GaitSpec:
    terrain = family(fam.family).terrain_at(grid, fam.fixed)
    try:
        return GaitSpec(terrain=terrain, speed=grid["speed"], speed_mode=fam.speed_mode, knots=fam.knots,
                        duration=_duration(fam, grid), weights=Weights(**dict(fam.weights)),
                        limits=Limits(**dict(fam.limits)), solver=fam.solver)
    except (SpecError, TerrainError) as e:
        raise SweepError(f"families.{fam.family} at {grid}: {e}") from None


# ------------------------------------------------------------------ field validators
def _number(where: str, x: Any, lo: float, hi: float) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise SweepError(f"{where}: must be a finite number, got {x!r}")
    if not lo <= x <= hi:
        raise SweepError(f"{where}: value {x:g} outside [{lo:g}, {hi:g}]")
    return float(x)


def _range_table(where: str, x: dict, lo: float, hi: float) -> list[float]:
    """``{start, stop, step}`` or ``{start, stop, num}``: the values, rounded to 1e-9."""
    bad = set(x) - {"start", "stop", "step", "num"}
    if bad or "start" not in x or "stop" not in x or ("step" in x) == ("num" in x):
        raise SweepError(f"{where}: a range table needs start, stop and one of step or num; got {sorted(x)}")
    a = _number(f"{where}.start", x["start"], lo, hi)
    b = _number(f"{where}.stop", x["stop"], lo, hi)
    if b < a:
        raise SweepError(f"{where}: stop {b:g} is below start {a:g}")
    if "num" in x:
        n = x["num"]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
            raise SweepError(f"{where}.num: value {n!r} outside [1, 1000]")
        vals = [a] if n == 1 else [a + (b - a) * i / (n - 1) for i in range(n)]
    else:
        s = _number(f"{where}.step", x["step"], 1e-6, hi - lo if hi > lo else 1.0)
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        if n > 1000:
            raise SweepError(f"{where}: {n} values, more than 1000")
        vals = [a + i * s for i in range(n)]
    return [round(v, 9) for v in vals]


def _axis(where: str, x: Any, lo: float, hi: float) -> tuple[float, ...]:
    if isinstance(x, dict):
        vals = _range_table(where, x, lo, hi)
    elif isinstance(x, list):
        if not x:
            raise SweepError(f"{where}: must hold at least one value")
        vals = [_number(f"{where}[{i}]", v, lo, hi) for i, v in enumerate(x)]
    else:
        vals = [_number(where, x, lo, hi)]
    if any(b <= a for a, b in zip(vals, vals[1:])):
        raise SweepError(f"{where}: values must be strictly ascending, got {vals}")
    return tuple(vals)


def _knots(where: str, x: Any) -> tuple[int, int, int]:
    if not isinstance(x, list) or len(x) != 3 or any(isinstance(k, bool) or not isinstance(k, int) for k in x):
        raise SweepError(f"{where}: must be three integers (LSP, RSP, LSP), got {x!r}")
    for i, k in enumerate(x):
        if not 3 <= k <= 100:
            raise SweepError(f"{where}[{i}]: value {k} outside [3, 100]")
    return tuple(x)


def _dur(where: str, x: Any) -> tuple[float, float]:
    if not isinstance(x, list) or len(x) != 2:
        raise SweepError(f"{where}: must be [min, max] seconds, got {x!r}")
    a, b = (_number(f"{where}[{i}]", v, 0.2, 5.0) for i, v in enumerate(x))
    if a > b:
        raise SweepError(f"{where}: min {a:g} exceeds max {b:g}")
    return (a, b)


def _one_of(where: str, x: Any, valid) -> str:
    if x not in valid:
        raise SweepError(f"{where}: {x!r} must be one of {list(valid)}")
    return x


def _table(where: str, x: Any, cls) -> dict[str, float]:
    """A ``weights`` or ``limits`` table: its keys are fields of ``cls`` (values are checked
    with the specs, by ``generator.spec``, which names the field and its range)."""
    if not isinstance(x, dict):
        raise SweepError(f"{where}: must be a table of {[f.name for f in fields(cls)]}")
    bad = set(x) - {f.name for f in fields(cls)}
    if bad:
        raise SweepError(f"{where}: unknown field(s) {sorted(bad)}; valid: {[f.name for f in fields(cls)]}")
    return dict(x)


# ------------------------------------------------------------------ parsing
def _at(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _shaping(where: str, d: dict, base: dict[str, Any]) -> dict[str, dict[str, float]]:
    """The weights and limits tables a table (the sweep's or a family's, at ``where``) states,
    over those of ``base``, key by key."""
    return {k: {**base.get(k, {}), **(_table(_at(where, k), d[k], cls) if k in d else {})} for k, cls in _SHAPING}


def _settings(where: str, d: dict, base: dict[str, Any]) -> dict[str, Any]:
    """The settings a table (the sweep's or a family's, at ``where``) states, over ``base``:
    knots, duration, time limit, warm guess and solver."""
    at = lambda k: _at(where, k)
    out = dict(base)
    if "knots" in d:
        out["knots"] = _knots(at("knots"), d["knots"])
    if "duration" in d:
        out["duration"] = _dur(at("duration"), d["duration"])
    if "time_limit_s" in d:
        out["time_limit_s"] = _number(at("time_limit_s"), d["time_limit_s"], *TIME_LIMIT_RANGE)
    if "warm_guess" in d:
        out["warm_guess"] = _one_of(at("warm_guess"), d["warm_guess"], WARM_GUESSES)
    if "solver" in d:
        out["solver"] = _one_of(at("solver"), d["solver"], SOLVERS)
    return out


def _parse_family(name: str, body: Any, base: dict[str, Any]) -> FamilySweep:
    where = f"families.{name}"
    if name not in FAMILIES:
        raise SweepError(f"{where}: unknown family; valid: {sorted(FAMILIES)}")
    if not isinstance(body, dict):
        raise SweepError(f"{where}: must be a table")
    fam = family(name)
    valid = _FAMILY_KEYS | {p.name for p in (fam.axis, fam.fixed) if p is not None}
    bad = set(body) - valid
    if bad:
        raise SweepError(f"{where}: unknown field(s) {sorted(bad)}; valid: {sorted(valid)}")
    speed = fam.speed
    if speed.name not in body:
        lo, hi = speed.range
        raise SweepError(f"{where}.{speed.name}: missing (a list of speeds in [{lo:g}, {hi:g}] {speed.unit})")
    axes = []
    fixed = None
    if fam.axis is not None:
        axis = fam.axis
        if axis.name not in body:
            raise SweepError(f"{where}.{axis.name}: missing (values in [{axis.range[0]:g}, {axis.range[1]:g}])")
        axes.append((axis.name, _axis(f"{where}.{axis.name}", body[axis.name], *axis.range)))
        fixed = _number(f"{where}.{fam.fixed.name}", body.get(fam.fixed.name, fam.fixed.default), *fam.fixed.range)
    axes.append((speed.name, _axis(f"{where}.{speed.name}", body[speed.name], *speed.range)))
    mode = body.get("speed_mode", fam.speed_mode)
    if mode not in ("equal", "min"):
        raise SweepError(f"{where}.speed_mode: {mode!r} must be 'equal' or 'min'")
    shaping = _shaping(where, body, base)  # checked first, as before the registry
    s = {**_settings(where, body, base), **shaping}
    return FamilySweep(family=name, axes=tuple(axes), fixed=fixed, knots=s["knots"], duration=s["duration"],
                       time_limit_s=s["time_limit_s"], speed_mode=mode, warm_guess=s["warm_guess"],
                       weights=tuple(sorted(s["weights"].items())), limits=tuple(sorted(s["limits"].items())),
                       solver=s["solver"])


def _refine_budget(d: dict) -> float:
    """``refine_budget``: the fraction of the grid's gaits refinement may add."""
    b = d.get("refine_budget", DEFAULT_REFINE_BUDGET)
    lo, hi = REFINE_BUDGET_RANGE
    if isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) or not lo <= b <= hi:
        raise SweepError(f"refine_budget: {b!r} must be a number in [{lo:g}, {hi:g}] "
                         "(the fraction of the grid's gaits refinement may add; 0: no refinement)")
    return float(b)


def _outlier_tolerance(d: dict) -> float:
    """``outlier_tolerance``: how far above its neighbours' line a gait's cost may lie before it is re-solved."""
    x = d.get("outlier_tolerance", DEFAULT_OUTLIER_TOLERANCE)
    lo, hi = OUTLIER_TOLERANCE_RANGE
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not lo <= x <= hi:
        raise SweepError(f"outlier_tolerance: {x!r} must be a number in [{lo:g}, {hi:g}] (the fraction a gait's "
                         "cost may lie above the line through its neighbours before it is re-solved from them; "
                         "0: never)")
    return float(x)


def _walk(d: dict) -> dict[str, Any]:
    """``walk_strides``, ``walk_retry``, ``certify``, ``refine_budget`` and ``outlier_tolerance`` (see
    the module docstring) as Sweep fields."""
    n = d.get("walk_strides", DEFAULT_WALK_STRIDES)
    lo, hi = WALK_STRIDES_RANGE
    if isinstance(n, bool) or not isinstance(n, int) or not lo <= n <= hi:
        raise SweepError(f"walk_strides: {n!r} must be an integer in [{lo}, {hi}]")
    certify = d.get("certify", True)
    if not isinstance(certify, bool):
        raise SweepError(f"certify: {certify!r} must be true or false")
    base = {"walk_strides": n, "certify": certify, "refine_budget": _refine_budget(d),
            "outlier_tolerance": _outlier_tolerance(d)}
    r = d.get("walk_retry", True)
    if r is False:
        return {**base, "retry": None}
    if r is True:
        r = {}
    if not isinstance(r, dict):
        raise SweepError(f"walk_retry: must be true, false or a table of margins {sorted(ROBUST_LIMITS)}, got {r!r}")
    bad = set(r) - set(ROBUST_LIMITS)
    if bad:
        raise SweepError(f"walk_retry: unknown field(s) {sorted(bad)}; valid: {sorted(ROBUST_LIMITS)}")
    margins = {k: _number(f"walk_retry.{k}", v, 0.0, 0.2) for k, v in r.items()}
    return {**base, "retry": tuple(sorted({**ROBUST_LIMITS, **margins}.items()))}


def parse_sweep(text: str, name: str = "sweep") -> Sweep:
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"not valid TOML: {e}") from None
    bad = set(d) - _TOP_KEYS
    if bad:
        raise SweepError(f"unknown field(s) {sorted(bad)}; valid: {sorted(_TOP_KEYS)}")
    name = d.get("name", name)
    if not isinstance(name, str) or not name:
        raise SweepError(f"name: must be a non-empty string, got {name!r}")
    defaults = {"knots": GaitSpec.knots, "duration": None, "time_limit_s": DEFAULT_TIME_LIMIT_S,
                "warm_guess": "predict", "solver": GaitSpec.solver}
    base = _settings("", d, defaults)
    base.update(_shaping("", d, {}))
    fams_d = d.get("families")
    if not isinstance(fams_d, dict) or not fams_d:
        raise SweepError(f"families: must be a table with at least one of {sorted(FAMILIES)}")
    sw = Sweep(name=name, families=tuple(_parse_family(f, body, base) for f, body in fams_d.items()), text=text,
               **_walk(d))
    n = sum(math.prod(len(v) for _, v in fam.axes) for fam in sw.families)
    if n > MAX_POINTS:
        raise SweepError(f"families: {n} grid points, more than {MAX_POINTS}")
    sw.points()  # every spec validates
    return replace(sw, transitions=_transitions(d.get("transitions", []), sw))


def _grid_point(where: str, text: Any, sw: Sweep, points: dict[str, GridPoint]) -> GridPoint:
    """A transition's end ``FAMILY:AXIS=V,...`` as the grid point of ``sw`` it names."""
    from gaitlib.generator.transition import TransitionError, parse_point

    if not isinstance(text, str):
        raise SweepError(f"{where}: must be a grid point such as \"flat:speed=0.5\", got {text!r}")
    try:
        pt = parse_point(text, where)
    except TransitionError as e:
        raise SweepError(str(e)) from None
    fams = {f.family: f for f in sw.families}
    if pt.family not in fams:
        raise SweepError(f"{where} {text!r}: family {pt.family!r} is not in this sweep; valid: {sorted(fams)}")
    grid = {}
    for name, values in fams[pt.family].axes:
        v = pt.grid[name]
        hit = [x for x in values if math.isclose(x, v, rel_tol=0.0, abs_tol=1e-9)]
        if not hit:
            raise SweepError(f"{where} {text!r}: {name} = {v:g} is not on this sweep's grid; valid: "
                             f"[{', '.join(f'{x:g}' for x in values)}]")
        grid[name] = hit[0]
    return points[family(pt.family).gait_id(grid)]


def _transitions(raw: Any, sw: Sweep) -> tuple[TransitionPair, ...]:
    """The ``transitions`` array: each entry's ends on this sweep's grid, steps in range, the two
    gaits joinable, each pair once (see the module docstring)."""
    from gaitlib.generator.transition import STEPS_RANGE, TransitionError, join_terrain, transition_id

    if isinstance(raw, dict):
        raise SweepError("transitions: write each pair as its own [[transitions]] table (an array of tables), "
                         "not one [transitions] table")
    if not isinstance(raw, list):
        raise SweepError(f"transitions: must be an array of tables with {list(_TRANSITION_KEYS)}, got {raw!r}")
    points = {p.gait_id: p for p in sw.points()}
    out: list[TransitionPair] = []
    seen: dict[tuple[str, str], int] = {}
    for i, entry in enumerate(raw):
        where = f"transitions[{i}]"
        if not isinstance(entry, dict):
            raise SweepError(f"{where}: must be a table with {list(_TRANSITION_KEYS)}, got {entry!r}")
        bad = set(entry) - set(_TRANSITION_KEYS)
        if bad:
            raise SweepError(f"{where}: unknown field(s) {sorted(bad)}; valid: {list(_TRANSITION_KEYS)}")
        for k in ("from", "to"):
            if k not in entry:
                raise SweepError(f"{where}.{k}: missing (a grid point of this sweep, such as \"flat:speed=0.5\")")
        a = _grid_point(f"{where}.from", entry["from"], sw, points)
        b = _grid_point(f"{where}.to", entry["to"], sw, points)
        steps = entry.get("steps", STEPS_RANGE[0])
        lo, hi = STEPS_RANGE
        if isinstance(steps, bool) or not isinstance(steps, int) or not lo <= steps <= hi:
            raise SweepError(f"{where}.steps: {steps!r} must be an integer in [{lo}, {hi}]")
        if a.gait_id == b.gait_id:
            raise SweepError(f"{where}: from and to are the same gait {a.gait_id!r}; a transition joins two gaits")
        if (a.gait_id, b.gait_id) in seen:
            raise SweepError(f"{where}: the pair {a.gait_id} -> {b.gait_id} is listed twice (also "
                             f"transitions[{seen[a.gait_id, b.gait_id]}]); list each pair once")
        seen[a.gait_id, b.gait_id] = i
        try:
            join_terrain(a.spec.terrain, b.spec.terrain, steps, 0.2)  # the pair joins (its step length aside)
        except TransitionError as e:
            raise SweepError(f"{where}: {e}") from None
        out.append(TransitionPair(transition_id(a.gait_id, b.gait_id, steps), a, b, steps,
                                  max(a.time_limit_s, b.time_limit_s)))
    return tuple(out)


def load_sweep(path: str | os.PathLike) -> Sweep:
    p = Path(path)
    if not p.is_file():
        raise SweepError(f"sweep file {str(p)!r} does not exist")
    return parse_sweep(p.read_text(), name=p.stem)


def presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_preset(name: str) -> Sweep:
    p = PRESET_DIR / f"{name}.toml"
    if not p.is_file():
        raise SweepError(f"unknown preset {name!r}; valid: {presets()}")
    return parse_sweep(p.read_text(), name=name)
