"""Sweeps: many GaitSpecs on a grid, solved with continuation into one library file.

* ``load_sweep(path_or_text)`` / ``load_preset(name)`` read a TOML sweep and validate it
  into frozen dataclasses (``Sweep``, ``FamilySweep``); errors name the field and the
  valid range (``SweepError``).
* ``Sweep.points()`` expands the grid into ``GridPoint``s (gait id, family, grid, spec).
* ``continuation_order(points)`` is the order a one-worker build solves them in: each
  point after the first of its family warm-starts from the nearest already-solved point
  (normalized axis distance).  With a pool, ``build`` dispatches the same way as a
  wavefront: a point is dispatched once a neighbour is solved.  Its worker tries the
  ``WARM_STARTS`` nearest solved points of its regime in turn, then a cold solve.  A
  regime's first point (its seed) starts cold or, with SNOPT, from the regime of its
  stepping stone (``generator.spec.stepping_stone``: stairs up from level, stairs down
  from up) when that has a solved point.
* ``build(sweep, out, workers=N | scheduler=ADDR)`` solves the grid on a local process
  pool or on Dask distributed (the same ``submit`` / ``wait_any`` code path); workers
  return results, only the driver writes.  Each finished gait (solved or not) is written
  at once to ``<out>.parts/<gait_id>.h5`` (atomic tmp + rename), so a build killed at any
  moment resumes without re-solving; at the end the library is assembled beside ``out``
  and replaced atomically (``library.writer.LibraryWriter``).

TOML layout (every key but the families optional)::

    name = "quick"
    knots = [6, 11, 6]          # per mode; default: GaitSpec's
    time_limit_s = 120          # solver time per attempt (each warm start, then cold if none solved)
    warm_guess = "predict"      # or "copy": the warm start's guess (generator.guess.guess_from_result)
    solver = "ipopt"            # or "snopt", "ipopt-lbfgs" (generator.spec.SOLVERS)
    weights = {smooth = 0.02}   # cost weights (generator.spec.Weights); default: the planner's
    limits = {apex_clearance = 0.04}  # gait-shaping limits (generator.spec.Limits); the same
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

Per family, ``knots``, ``duration``, ``time_limit_s``, ``warm_guess`` and ``solver`` override the
sweep-wide values, and the keys of a family's ``weights`` and ``limits`` tables override
the sweep-wide tables' (``[families.stairs.weights] smooth = 0.2``).  ``warm_guess =
"predict"`` moves the neighbour's solution by the change of the kinematic guess;
``"copy"`` only shifts it onto the new treads (BENCHMARKS.md: the prediction is 1.7x
cheaper on the nightly's steps, but sent one 0.1 m/s flat step to a 20x worse optimum).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import os
import signal
import statistics
import sys
import time
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import gaitlib.library
from gaitlib.generator.spec import SOLVERS, GaitSpec, Limits, SpecError, Weights, stepping_stone
from gaitlib.generator.terrain import Flat, Piles, Stairs, TerrainError

PRESET_DIR = Path(gaitlib.library.__file__).resolve().parent / "presets"

FAMILIES = {  # family -> (terrain axis or None, fixed terrain parameter, its range, default)
    "flat": (None, None, None, None),
    "stairs": ("rise", "run", (0.1, 1.0), 0.22),
    "piles": ("gap", "length", (0.1, 1.0), 0.25),
}
AXIS_RANGE = {"speed": (0.05, 2.0), "rise": (-0.15, 0.15), "gap": (0.0, 0.5)}
SEED = {"speed": 0.5, "rise": 0.03, "gap": 0.11}  # the paper's cases (generator.spec.EXPERIMENTS)
TIME_LIMIT_RANGE = (1.0, 36000.0)
MAX_POINTS = 100000
DEFAULT_TIME_LIMIT_S = 600.0
WARM_GUESSES = ("predict", "copy")


class SweepError(ValueError):
    """A sweep definition is invalid; the message names the field and the valid range."""


# ------------------------------------------------------------------ definitions
@dataclass(frozen=True)
class FamilySweep:
    family: str
    axes: tuple[tuple[str, tuple[float, ...]], ...]  # ((name, values), ...), speed last
    fixed: float | None  # stairs run / pile length, m
    knots: tuple[int, int, int]
    duration: tuple[float, float] | None  # None: derived per point (see _duration)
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
class Sweep:
    name: str
    families: tuple[FamilySweep, ...]
    text: str = field(repr=False)  # the TOML it was read from (stored in the library)

    def spec_at(self, family: str, grid: dict[str, float]) -> GaitSpec:
        """The spec this sweep gives ``family`` at ``grid`` (on or off the grid's points)."""
        fams = {f.family: f for f in self.families}
        if family not in fams:
            raise SweepError(f"family {family!r} is not in sweep {self.name!r}; valid: {sorted(fams)}")
        return _spec_for(fams[family], grid)

    @property
    def hash(self) -> str:
        """Hash of what is solved (the expanded specs), not of the TOML's formatting."""
        h = hashlib.sha256()
        for p in self.points():
            extra = "" if p.warm_guess == "predict" else f":{p.warm_guess}"  # hashes of older sweeps stay valid
            h.update(f"{p.gait_id}:{p.spec.key()}{extra};".encode())
        return h.hexdigest()[:16]

    def points(self) -> list[GridPoint]:
        out = []
        for fam in self.families:
            names = [n for n, _ in fam.axes]
            import itertools

            for idx in itertools.product(*[range(len(v)) for _, v in fam.axes]):
                grid = tuple((n, fam.axes[i][1][j]) for i, (n, j) in enumerate(zip(names, idx)))
                out.append(GridPoint(_gait_id(fam.family, dict(grid)), fam.family, idx, grid,
                                     _spec_for(fam, dict(grid)), fam.time_limit_s, fam.warm_guess))
        return out


def _gait_id(family: str, grid: dict[str, float]) -> str:
    parts = [family]
    for k, v in grid.items():
        parts.append(f"{k}{v:+.3f}" if k == "rise" else f"{k}{v:.3f}")
    return "-".join(parts)


def _duration(fam: FamilySweep, grid: dict[str, float]) -> tuple[float, float]:
    if fam.duration is not None:
        return fam.duration
    if fam.family == "flat":
        return GaitSpec().duration
    if fam.family == "stairs":  # one step per tread: T = 2 run / speed; the paper's (0.6, 1.0) widened to hold it
        T = 2 * fam.fixed / grid["speed"]
        return (max(0.2, min(0.6, 0.9 * T)), min(5.0, max(1.0, 1.1 * T)))
    return (0.6, 1.2)  # piles, as the paper preset (speed is a lower bound)


def _spec_for(fam: FamilySweep, grid: dict[str, float]) -> GaitSpec:
    if fam.family == "flat":
        terrain = Flat()
    elif fam.family == "stairs":
        terrain = Stairs(rise=grid["rise"], run=fam.fixed)
    else:
        terrain = Piles(length=fam.fixed, gap=grid["gap"])
    try:
        return GaitSpec(terrain=terrain, speed=grid["speed"], speed_mode=fam.speed_mode, knots=fam.knots,
                        duration=_duration(fam, grid), weights=Weights(**dict(fam.weights)),
                        limits=Limits(**dict(fam.limits)), solver=fam.solver)
    except (SpecError, TerrainError) as e:
        raise SweepError(f"families.{fam.family} at {grid}: {e}") from None


def _number(where: str, x: Any, lo: float, hi: float) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise SweepError(f"{where}: must be a finite number, got {x!r}")
    if not lo <= x <= hi:
        raise SweepError(f"{where}: value {x:g} outside [{lo:g}, {hi:g}]")
    return float(x)


def _axis(where: str, x: Any, lo: float, hi: float) -> tuple[float, ...]:
    if isinstance(x, dict):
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
        vals = [round(v, 9) for v in vals]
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


def parse_sweep(text: str, name: str = "sweep") -> Sweep:
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"not valid TOML: {e}") from None
    top = {"name", "knots", "duration", "time_limit_s", "warm_guess", "solver", "weights", "limits", "families"}
    bad = set(d) - top
    if bad:
        raise SweepError(f"unknown field(s) {sorted(bad)}; valid: {sorted(top)}")
    name = d.get("name", name)
    if not isinstance(name, str) or not name:
        raise SweepError(f"name: must be a non-empty string, got {name!r}")
    knots = _knots("knots", d["knots"]) if "knots" in d else GaitSpec().knots
    duration = _dur("duration", d["duration"]) if "duration" in d else None
    tl = _number("time_limit_s", d["time_limit_s"], *TIME_LIMIT_RANGE) if "time_limit_s" in d else DEFAULT_TIME_LIMIT_S
    guess = _one_of("warm_guess", d.get("warm_guess", "predict"), WARM_GUESSES)
    solver = _one_of("solver", d.get("solver", GaitSpec.solver), SOLVERS)
    shaping = {k: _table(k, d[k], cls) if k in d else {} for k, cls in (("weights", Weights), ("limits", Limits))}
    fams_d = d.get("families")
    if not isinstance(fams_d, dict) or not fams_d:
        raise SweepError(f"families: must be a table with at least one of {sorted(FAMILIES)}")
    fams = []
    for fam, body in fams_d.items():
        where = f"families.{fam}"
        if fam not in FAMILIES:
            raise SweepError(f"{where}: unknown family; valid: {sorted(FAMILIES)}")
        if not isinstance(body, dict):
            raise SweepError(f"{where}: must be a table")
        axis, fixed_name, fixed_range, fixed_default = FAMILIES[fam]
        valid = ({"speed", "knots", "duration", "time_limit_s", "speed_mode", "warm_guess", "solver", "weights",
                  "limits"}
                 | ({axis, fixed_name} - {None}))
        bad = set(body) - valid
        if bad:
            raise SweepError(f"{where}: unknown field(s) {sorted(bad)}; valid: {sorted(valid)}")
        if "speed" not in body:
            raise SweepError(f"{where}.speed: missing (a list of speeds in [0.05, 2] m/s)")
        axes = []
        fixed = None
        if axis is not None:
            if axis not in body:
                lo, hi = AXIS_RANGE[axis]
                raise SweepError(f"{where}.{axis}: missing (values in [{lo:g}, {hi:g}])")
            axes.append((axis, _axis(f"{where}.{axis}", body[axis], *AXIS_RANGE[axis])))
            fixed = _number(f"{where}.{fixed_name}", body.get(fixed_name, fixed_default), *fixed_range)
        axes.append(("speed", _axis(f"{where}.speed", body["speed"], *AXIS_RANGE["speed"])))
        mode = body.get("speed_mode", "min" if fam == "piles" else "equal")
        if mode not in ("equal", "min"):
            raise SweepError(f"{where}.speed_mode: {mode!r} must be 'equal' or 'min'")
        own = {k: {**shaping[k], **(_table(f"{where}.{k}", body[k], cls) if k in body else {})}
               for k, cls in (("weights", Weights), ("limits", Limits))}
        fams.append(FamilySweep(
            family=fam, axes=tuple(axes), fixed=fixed,
            knots=_knots(f"{where}.knots", body["knots"]) if "knots" in body else knots,
            duration=_dur(f"{where}.duration", body["duration"]) if "duration" in body else duration,
            time_limit_s=(_number(f"{where}.time_limit_s", body["time_limit_s"], *TIME_LIMIT_RANGE)
                          if "time_limit_s" in body else tl),
            speed_mode=mode,
            warm_guess=_one_of(f"{where}.warm_guess", body["warm_guess"], WARM_GUESSES) if "warm_guess" in body else guess,
            weights=tuple(sorted(own["weights"].items())), limits=tuple(sorted(own["limits"].items())),
            solver=_one_of(f"{where}.solver", body["solver"], SOLVERS) if "solver" in body else solver,
        ))
    sw = Sweep(name=name, families=tuple(fams), text=text)
    n = 0
    for fam in sw.families:
        n += math.prod(len(v) for _, v in fam.axes)
    if n > MAX_POINTS:
        raise SweepError(f"families: {n} grid points, more than {MAX_POINTS}")
    sw.points()  # every spec validates
    return sw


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


# ------------------------------------------------------------------ continuation
# A step along a terrain axis counts this many times a step along speed (both normalized
# by their axis span), so continuation runs along speed first and changes the terrain
# only where it must.  Measured on the nightly pile grid (BENCHMARKS.md): warm starts
# one speed step away took a median 1.8 s (max 5.8 s, 9 gaits), one gap step away a
# median 19.9 s (max 133 s, 83 gaits): footholds and swing constraints move with the
# terrain, while the speed bound hardly changes the optimum.
TERRAIN_AXIS_WEIGHT = 3.0
# Warm starts a worker tries (nearest solved neighbours of the regime) before a cold solve:
# a cold stairs solve from the kinematic guess takes 15 s to over 4 min, and the nightly's
# cold retries after a failed warm start solved 12 of 46 (BENCHMARKS.md).
WARM_STARTS = 2


def _norm(fam_axes: dict[str, tuple[float, ...]], grid: dict[str, float]) -> tuple[float, ...]:
    """The grid point scaled to [0, 1] per axis, terrain axes then weighted (``TERRAIN_AXIS_WEIGHT``)."""
    out = []
    for n, vals in fam_axes.items():
        span = vals[-1] - vals[0]
        w = 1.0 if n == "speed" else TERRAIN_AXIS_WEIGHT
        out.append(w * (grid[n] - vals[0]) / span if span > 0 else 0.0)
    return tuple(out)


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def regime(family: str, grid: dict[str, float]) -> tuple[str, int]:
    """Continuation stays within a regime: a family, and for stairs the direction (up,
    level, down), which have different swing-foot constraints."""
    return family, _sign(grid.get("rise", 0.0))


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


class Planner:
    """Chooses the next point and its warm start: nearest pending point to a solved one.

    ``next()`` picks the pending point nearest a solved one of its regime (family, and for
    stairs the direction: up, level, down), distances weighted so that speed steps come
    before terrain steps; a point whose nearest neighbour is still being solved waits
    for it.  A regime where nothing is solved or in flight starts at its seed (the point
    nearest the paper's case), warm from the regime it follows (that of its stepping stone,
    ``generator.spec.stepping_stone``, as a cold solve would) once that has a solved point,
    or cold if it has none to offer.
    """

    def __init__(self, points: list[GridPoint]):
        self.points = {p.gait_id: p for p in points}
        self.axes: dict[str, dict[str, tuple[float, ...]]] = {}
        for p in points:
            ax = self.axes.setdefault(p.family, {})
            for n, v in p.grid:
                ax.setdefault(n, set()).add(v)
        self.axes = {f: {n: tuple(sorted(v)) for n, v in ax.items()} for f, ax in self.axes.items()}
        self.x = {p.gait_id: _norm(self.axes[p.family], p.grid_dict()) for p in points}
        # the paper's case (SEED) per family, in the same coordinates: where a regime starts
        self.anchor = {f: _norm(ax, {n: SEED.get(n, (v[0] + v[-1]) / 2) for n, v in ax.items()})
                       for f, ax in self.axes.items()}
        # Continuation stays within a regime: stairs up, level and down have different
        # swing-foot constraints, and a warm start across them was seen to cost minutes.
        self.regime = {p.gait_id: regime(p.family, p.grid_dict()) for p in points}
        # The regime each regime follows, and each point's stepping stone in its coordinates
        # (where a seed looks for a solved gait of that regime).
        self.follows: dict[tuple, tuple] = {}
        self.x_stone: dict[str, tuple[float, ...]] = {}
        for p in points:
            stone = stepping_stone(p.spec)
            if stone is not None:
                grid = {**p.grid_dict(), "rise": stone.terrain.rise}
                self.follows[self.regime[p.gait_id]] = regime(p.family, grid)
                self.x_stone[p.gait_id] = _norm(self.axes[p.family], grid)
        self.pending = set(self.points)
        self.running: set[str] = set()
        self.solved: set[str] = set()
        self.done: set[str] = set()

    def neighbour(self, gid: str) -> str | None:
        nbs = self.neighbours(gid, 1)
        return nbs[0] if nbs else None

    def neighbours(self, gid: str, n: int) -> list[str]:
        """Up to ``n`` solved points of ``gid``'s regime, nearest first; if it has none, of the
        regime it follows, nearest its stepping stone first."""
        own = self._solved_in(gid, self.regime[gid], n)
        src = self.follows.get(self.regime[gid])
        return own or (self._solved_in(gid, src, n) if src is not None else [])

    def _solved_in(self, gid: str, reg: tuple, n: int) -> list[str]:
        cands = [s for s in self.solved if self.regime[s] == reg]
        x = self.x[gid] if reg == self.regime[gid] else self.x_stone[gid]
        return sorted(cands, key=lambda s: (round(_dist(x, self.x[s]), 9), s))[:n]

    def _waits_for_source(self, reg: tuple) -> bool:
        """A fresh regime waits while the regime it follows has solved nothing yet and still has
        points to solve; it seeds cold once that regime is finished without a solved point,
        or is absent.  (Seeding cold after that regime's first failure repeated the failure:
        the cold solve goes through the same stepping stone.)"""
        src = self.follows.get(reg)
        mine = [g for g, r in self.regime.items() if r == src]
        if src is None or not mine or any(g in self.solved for g in mine):
            return False
        return not all(g in self.done for g in mine)

    def next(self) -> tuple[str, str | None] | None:
        """The next point to dispatch and its neighbour (None: default guess), or None.

        A regime with nothing solved or in flight is seeded first: every regime needs its
        seed anyway, and each seed opens an independent chain of warm starts, so the
        workers of a pool are not left waiting on one regime's wavefront near the end.  A
        seed waits for the regime it follows (``_waits_for_source``) and starts from it.
        """
        busy = {self.regime[g] for g in self.running | self.solved}
        for reg in sorted({self.regime[g] for g in self.pending} - busy):
            if not self._waits_for_source(reg):
                seed = self._seed(reg)
                return seed, self.neighbour(seed)
        best = None
        for gid in self.pending:
            nbs = self._solved_in(gid, self.regime[gid], 1)  # within a regime only: seeds come above
            if not nbs:
                continue
            nb = nbs[0]
            d = _dist(self.x[gid], self.x[nb])
            if any(self.regime[r] == self.regime[gid] and _dist(self.x[gid], self.x[r]) < d - 1e-12
                   for r in self.running):
                continue  # a nearer neighbour is being solved: wait for it rather than start far away
            # nearest to a solved gait; among equals, nearest the family's seed (the paper's case)
            key = (round(d, 9), _dist(self.x[gid], self.anchor[self.regime[gid][0]]), gid)
            if best is None or key < best[0]:
                best = (key, gid, nb)
        # None: every pending point waits for a nearer neighbour in flight (a regime with a
        # solved point always offers one otherwise, and one with none is seeded above)
        return None if best is None else (best[1], best[2])

    def _seed(self, reg: tuple) -> str:
        """The seed of a regime: its pending point nearest the paper's preset (known to solve cold)."""
        anchor = self.anchor[reg[0]]
        cands = [g for g in self.pending if self.regime[g] == reg]
        return min(cands, key=lambda g: (_dist(self.x[g], anchor), g))

    def start(self, gid: str) -> None:
        self.pending.discard(gid)
        self.running.add(gid)

    def finish(self, gid: str, solved: bool) -> None:
        self.running.discard(gid)
        self.pending.discard(gid)
        self.done.add(gid)
        if solved:
            self.solved.add(gid)

    def requeue(self, gid: str) -> None:
        self.running.discard(gid)
        self.pending.add(gid)


def continuation_order(points: list[GridPoint]) -> list[tuple[GridPoint, GridPoint | None]]:
    """The one-worker order (assuming every gait solves): (point, warm-start neighbour or None)."""
    pl = Planner(points)
    out = []
    while pl.pending:
        gid, nb = pl.next()
        pl.start(gid)
        pl.finish(gid, True)
        out.append((pl.points[gid], pl.points[nb] if nb else None))
    return out


# ------------------------------------------------------------------ the worker
def _cold_repeats_a_warm_start(spec: GaitSpec, neighbours: list[tuple[str, Any]]) -> bool:
    """Whether the cold solve of ``spec`` would repeat a warm start already tried: its
    stepping stone is one of ``neighbours``, solved from its own default guess, so the cold
    solve would solve that gait again, identically, and warm-start from it as the attempt
    did, with less time (a stairs-up seed from the level gait at its speed)."""
    stone = stepping_stone(spec)
    if stone is None:
        return False
    want = json.loads(stone.to_json())
    for _, nb in neighbours:
        s = _attr(nb, "spec")
        s = json.loads(s.to_json()) if isinstance(s, GaitSpec) else s
        if s == want and _attr(nb, "warm_start") in ("default", "", None):
            return True
    return False


def solve_task(spec_dict: dict, gait_id: str, neighbours: list[tuple[str, Any]],
               rate_hz: float = 100.0, pid_dir: str | None = None, time_limit_s: float | None = None,
               predict: bool = True) -> dict:
    """Solve one grid point (runs in a worker): warm from each of ``neighbours`` ((gait id,
    solved record), nearest first) until one solves, then cold if none did.  Each attempt
    gets ``time_limit_s`` of solver time (stopped inside the worker); a point whose every
    attempt ran out is returned as a ``timeout`` record.  Returns a picklable dict
    (result, samples, figures)."""
    if pid_dir:
        try:
            Path(pid_dir, f"{gait_id}.pid").write_text(str(os.getpid()))
        except OSError:
            pass
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.transcription import SolveTimeLimit

    spec = GaitSpec.from_dict(spec_dict)
    t0 = time.perf_counter()
    attempts = []
    result = samples = None
    def attempt(label: str, run):
        """One solve, recorded in ``attempts``; (result, samples), or (None, None) if it raised
        (a bad warm start or a time-out must not lose the point)."""
        ta = time.perf_counter()
        try:
            res, smp = run()
        except Exception as e:
            timeout = isinstance(e, SolveTimeLimit)
            attempts.append({"warm_start": label, "status": "timeout" if timeout else "failed",
                             "time_s": time.perf_counter() - ta, "reason": str(e) if timeout else f"{type(e).__name__}: {e}"})
            return None, None
        attempts.append({"warm_start": label, "status": res.status, "time_s": res.solver.get("time_s"),
                         "reason": res.reason})
        return res, smp

    def warm(neighbour_id: str, neighbour: Any):
        from gaitlib.generator.guess import guess_from_result
        from gaitlib.generator.robot import default_robot
        from gaitlib.generator.transcription import Dircon

        program = Dircon(spec, default_robot())
        guess = guess_from_result(program, neighbour, predict=predict)
        return solve_gait(spec, guess=guess, warm_start=neighbour_id, rate_hz=rate_hz, program=program,
                          time_limit_s=time_limit_s)

    for nb_id, nb in neighbours:
        res, smp = attempt(nb_id, lambda i=nb_id, r=nb: warm(i, r))
        if res is not None and (result is None or res.status == "solved"):
            result, samples = res, smp  # the first warm result, unless a later one solves
        if result is not None and result.status == "solved":
            break
    if (result is None or result.status != "solved") and not _cold_repeats_a_warm_start(spec, neighbours):
        cold, cold_samples = attempt("default", lambda: solve_gait(spec, rate_hz=rate_hz, time_limit_s=time_limit_s))
        if cold is not None:
            result, samples = cold, cold_samples
        elif result is None:  # no attempt left a result: a record of each attempt's story
            wall = time.perf_counter() - t0
            status = "timeout" if all(a["status"] == "timeout" for a in attempts) else "failed"
            reason = "; ".join(f"{a['warm_start']}: {a['status']} ({a['reason']})" for a in attempts)
            return {"gait_id": gait_id, "samples": None, "result": {
                "spec": spec, "status": status, "reason": reason, "warm_start": attempts[0]["warm_start"],
                "solver": {"time_s": wall, "wall_s": wall, "attempts": attempts}}}
        # else: keep the first warm attempt's unsolved result (its reason says why), with every attempt
    result.solver["attempts"] = attempts
    if result.status == "solved" and samples is not None:
        # The closed-loop figures (issue 3) go into the library with the gait.
        try:
            from gaitlib.generator.simulate import simulate_result

            simulate_result(result, samples)
        except Exception as e:  # a simulation error must not lose the solved gait
            result.simulation = {"success": False, "failure_reason": f"simulation error: {type(e).__name__}: {e}"}
    result.solver["wall_s"] = time.perf_counter() - t0
    return {"gait_id": gait_id, "result": result, "samples": samples}


# ------------------------------------------------------------------ executors
class PoolExecutor:
    """A local process pool (spawn); a worker over its time limit is killed and the pool rebuilt."""

    kind = "pool"

    def __init__(self, workers: int):
        import multiprocessing as mp

        self.workers = workers
        self._ctx = mp.get_context("spawn")
        self._pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=self._ctx)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def wait_any(self, futures, timeout: float):
        done, _ = cf.wait(list(futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return done

    @staticmethod
    def outcome(fut):
        """("ok", value) | ("lost", message): the worker died (requeue) | ("error", message)."""
        try:
            return "ok", fut.result()
        except cf.process.BrokenProcessPool as e:
            return "lost", f"worker process died: {e}"
        except Exception as e:
            return "error", f"{type(e).__name__}: {e}"

    def kill(self, fut, pid: int | None) -> None:
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        fut.cancel()

    def recover(self) -> None:
        """After a kill the pool is broken: make a fresh one."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx)

    def close(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)


class DaskExecutor:
    """Dask distributed: an existing scheduler (address) or a LocalCluster ("local")."""

    kind = "dask"

    def __init__(self, scheduler: str, workers: int):
        from dask.distributed import Client, LocalCluster

        self._cluster = None
        root = str(Path(__file__).resolve().parent.parent)
        os.environ["PYTHONPATH"] = root + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else "")
        if scheduler == "local":
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self.client = Client(self._cluster)
        else:
            self.client = Client(scheduler)
        self.workers = max(1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values()))

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_any(self, futures, timeout: float):
        from dask.distributed import wait
        from distributed.utils import TimeoutError as DTimeout

        futures = list(futures)
        try:
            done, _ = wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except (DTimeout, TimeoutError):
            return set()
        return set(done)

    @staticmethod
    def outcome(fut):
        try:
            return "ok", fut.result()
        except Exception as e:
            name = type(e).__name__
            return ("lost" if name == "KilledWorker" else "error"), f"{name}: {e}"

    def kill(self, fut, pid: int | None) -> None:
        fut.cancel()  # a running task cannot be stopped: its worker finishes it and the result is dropped

    def recover(self) -> None:
        pass

    def close(self, wait: bool = True) -> None:
        # ``wait`` has no meaning here: a task running on a worker finishes there, unused
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(workers: int = 1, scheduler: str | None = None):
    return DaskExecutor(scheduler, workers) if scheduler else PoolExecutor(workers)


# ------------------------------------------------------------------ the build
def _worker_pid(piddir: Path, gid: str) -> int | None:
    """The pid of the worker solving ``gid`` (written by ``solve_task``), if it has started."""
    try:
        return int((piddir / f"{gid}.pid").read_text())
    except (OSError, ValueError):  # not started yet, or the file is being written
        return None


def partial_path(out: str | os.PathLike) -> Path:
    """Where an interrupted build writes the library of the gaits it finished: ``LIB.partial.h5``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.partial{out.suffix or '.h5'}")


def _sigterm_interrupts():
    """During a build, SIGTERM (a stopped job, a scheduler's time limit) is a Ctrl-C: the build
    stops dispatching and writes what it has.  Returns the handler to restore (None: none set)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, handler)


def _restore_sigterm(old) -> None:
    if old is not None:
        signal.signal(signal.SIGTERM, old)


def parts_dir(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.parent / f"{out.name}.parts"


# Per attempt, on top of time_limit_s: the check and the simulation after a solve, one late
# QP, worker start-up.  The environment variable lets a test exercise the kill path.
def _wall_margin() -> float:
    text = os.environ.get("GAITLIB_WALL_MARGIN_S", "60")
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise SweepError(f"GAITLIB_WALL_MARGIN_S = {text!r}: expected seconds >= 0")
    return value


def _wall_limit(p: GridPoint, neighbours: list[str], margin: float) -> float:
    """The driver's safety net for one task: ``time_limit_s`` per attempt (each warm start,
    then cold) is enforced inside the worker; a task still running past this (``margin``
    more per attempt) is killed."""
    return (len(neighbours) + 1) * (p.time_limit_s + margin)


def _failure_record(p: GridPoint, status: str, reason: str, warm: str, wall: float) -> dict:
    return {"spec": p.spec, "status": status, "reason": reason, "warm_start": warm,
            "solver": {"time_s": wall, "wall_s": wall}}


@dataclass
class BuildReport:
    out: Path
    total: int
    solved: int
    failed: int
    resumed: int
    solved_now: int
    wall_s: float
    families: dict[str, dict[str, Any]]
    interrupted: bool = False  # stopped by Ctrl-C / SIGTERM: ``out`` is the partial library

    @property
    def unfinished(self) -> int:
        return self.total - self.solved - self.failed

    def table(self) -> str:
        head = f"{'family':<8} {'gaits':>5} {'solved':>6} {'failed':>6} {'median s':>8} {'warm':>5} {'cold':>5} " \
               f"{'warm med s':>10} {'cold med s':>10}"
        rows = [head, "-" * len(head)]
        f = lambda x: "-" if x is None else f"{x:.2f}"
        for fam, r in self.families.items():
            rows.append(f"{fam:<8} {r['total']:>5} {r['solved']:>6} {r['failed']:>6} {f(r['median_solve_s']):>8} "
                        f"{r['warm']:>5} {r['cold']:>5} {f(r['median_warm_s']):>10} {f(r['median_cold_s']):>10}")
        rows.append(f"{self.solved}/{self.total} solved, {self.failed} not solved; {self.resumed} from checkpoints; "
                    f"{self.wall_s:.1f} s wall")
        if self.interrupted:
            rows.append(f"interrupted: {self.unfinished} gaits not finished; the same command resumes the build")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        return {"out": str(self.out), "total": self.total, "solved": self.solved, "failed": self.failed,
                "resumed": self.resumed, "solved_now": self.solved_now, "wall_s": self.wall_s,
                "families": self.families, "interrupted": self.interrupted, "unfinished": self.unfinished}


def _summarize(points: list[GridPoint], records: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    med = lambda xs: statistics.median(xs) if xs else None
    for fam in dict.fromkeys(p.family for p in points):
        ids = [p.gait_id for p in points if p.family == fam]
        recs = [records[i] for i in ids if i in records]
        st = [_attr(r, "status") for r in recs]
        solved = [r for r in recs if _attr(r, "status") == "solved"]
        t = lambda r: (_attr(r, "solver") or {}).get("time_s")
        warm = [r for r in solved if _attr(r, "warm_start") not in ("default", "", None)]
        cold = [r for r in solved if _attr(r, "warm_start") in ("default", "", None)]
        out[fam] = {
            "total": len(ids), "solved": len(solved), "failed": len(recs) - len(solved),
            "missing": len(ids) - len(recs),
            "by_status": {s: st.count(s) for s in ("solved", "failed", "infeasible", "timeout")},
            "median_solve_s": med([t(r) for r in solved if t(r) is not None]),
            "warm": len(warm), "cold": len(cold),
            "median_warm_s": med([t(r) for r in warm if t(r) is not None]),
            "median_cold_s": med([t(r) for r in cold if t(r) is not None]),
        }
    return out


def _attr(r: Any, name: str) -> Any:
    return r.get(name) if isinstance(r, dict) else getattr(r, name, None)


def _load_parts(pdir: Path, points: dict[str, GridPoint]) -> dict[str, Any]:
    """Gaits already finished in ``pdir`` (library Gait objects), by id; stale temporaries removed."""
    from gaitlib.library.reader import Library, LibraryError

    out = {}
    for f in sorted(pdir.glob(".*.tmp.*")):
        f.unlink(missing_ok=True)
    for f in sorted(pdir.glob("*.h5")):
        gid = f.stem
        if gid not in points:
            continue
        try:
            with Library(f) as lib:
                out[gid] = lib.get(gid)
        except (LibraryError, OSError, KeyError):
            f.unlink(missing_ok=True)  # unreadable: solve it again
    return out


def reusable(sweep: Sweep, out: str | os.PathLike) -> str | None:
    """None if ``out`` is a valid library built from this very sweep for this robot, with a gait
    stored at every grid point; else why it cannot be reused (for ``gaitlib build --reuse``)."""
    from gaitlib.library.reader import Library, LibraryError
    from gaitlib.models import robot_config

    out = Path(out)
    if not out.is_file():
        return f"{out} does not exist"
    try:
        with Library(out) as lib:
            if lib.provenance.get("sweep") != sweep.text:
                return f"{out} was built from another sweep definition"
            if lib.provenance.get("robot_urdf_sha256") != robot_config()["urdf_sha256"]:
                return f"{out} was built for another robot model (URDF hash differs)"
            points = sweep.points()
            missing = [p.gait_id for p in points if p.gait_id not in lib]
            if missing:
                return f"{out} lacks {len(missing)} of the sweep's gaits (e.g. {missing[0]})"
            for p in points:  # as this version states them (new limits, changed defaults)
                if lib.get(p.gait_id, arrays=False).spec != json.loads(p.spec.to_json()):
                    return f"{out} holds {p.gait_id} solved under another spec (an older gaitlib's defaults?)"
    except LibraryError as e:
        return str(e)
    return None


def build(
    sweep: Sweep, out: str | os.PathLike, *, workers: int = 1, scheduler: str | None = None,
    resume: bool = False, progress: bool = True, rate_hz: float = 100.0, log=None,
) -> BuildReport:
    """Solve ``sweep`` into the library ``out`` (see the module docstring)."""
    from gaitlib.generator.pipeline import gait_provenance
    from gaitlib.library.writer import LibraryWriter, write_single_gait_file

    log = log or (lambda msg: print(msg, file=sys.stderr))
    t_start = time.perf_counter()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    margin = _wall_margin()  # a bad GAITLIB_WALL_MARGIN_S fails here, before any work
    points = sweep.points()
    by_id = {p.gait_id: p for p in points}
    pdir = parts_dir(out)
    manifest = pdir / "sweep.json"
    if pdir.exists() and manifest.exists():
        old = json.loads(manifest.read_text()).get("hash")
        if old != sweep.hash:
            raise SweepError(f"{pdir} holds checkpoints of another sweep (hash {old}, this one {sweep.hash}); "
                             "delete it or choose another --out")
        log(f"resuming from {pdir}")
    elif resume:
        log(f"--resume: no checkpoints in {pdir}, starting afresh")
    pdir.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        tmp = pdir / ".sweep.json.tmp"
        tmp.write_text(json.dumps({"hash": sweep.hash, "name": sweep.name, "n": len(points)}))
        os.replace(tmp, manifest)
    piddir = pdir / ".running"
    piddir.mkdir(exist_ok=True)
    prov = gait_provenance(sweep.text)

    records: dict[str, Any] = _load_parts(pdir, by_id)
    resumed = len(records)
    planner = Planner(points)
    for gid, r in records.items():
        planner.finish(gid, _attr(r, "status") == "solved")
    solved_now = 0

    def persist(p: GridPoint, record: Any, samples: Any) -> None:
        try:
            write_single_gait_file(pdir / f"{p.gait_id}.h5", record, samples, prov, gait_id=p.gait_id,
                                   family=p.family, grid=p.grid_dict())
        except ValueError as e:  # a record the writer refuses is stored as failed, with why
            record = _failure_record(p, "failed", f"could not store the result: {e}", _attr(record, "warm_start")
                                     or "default", (_attr(record, "solver") or {}).get("time_s") or 0.0)
            write_single_gait_file(pdir / f"{p.gait_id}.h5", record, None, prov, gait_id=p.gait_id,
                                   family=p.family, grid=p.grid_dict())
        records[p.gait_id] = record

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(points), initial=resumed, unit="gait", dynamic_ncols=True, file=sys.stderr)

    def counts() -> None:
        if bar is not None:
            s = sum(1 for r in records.values() if _attr(r, "status") == "solved")
            bar.set_postfix(solved=s, failed=len(records) - s, running=len(planner.running))

    counts()
    ex = make_executor(workers, scheduler) if planner.pending else None
    inflight: dict[Any, tuple[str, list[str], float]] = {}  # future -> (gait id, warm starts, start)
    interrupted = False
    old_term = _sigterm_interrupts()
    try:
        while planner.pending or inflight:
            while len(inflight) < (ex.workers if ex else 0):
                nxt = planner.next()
                if nxt is None:
                    break
                gid, nb = nxt
                p = by_id[gid]
                (piddir / f"{gid}.pid").unlink(missing_ok=True)
                nbs = planner.neighbours(gid, WARM_STARTS) if nb else []  # nearest first: nbs[0] == nb
                fut = ex.submit(solve_task, p.spec.to_dict(), gid, [(g, records[g]) for g in nbs], rate_hz,
                                str(piddir), p.time_limit_s, p.warm_guess == "predict")
                planner.start(gid)
                inflight[fut] = (gid, nbs, time.monotonic())
            if not inflight:
                break
            now = time.monotonic()
            # each attempt (warm starts, then cold) gets the limit in the worker; this is the safety net
            deadline = min(st + _wall_limit(by_id[g], nbs, margin) for g, nbs, st in inflight.values())
            done = ex.wait_any(inflight, timeout=max(0.1, min(deadline - now, 5.0)))
            lost = False
            for fut in done:
                gid, nbs, st = inflight.pop(fut)
                (piddir / f"{gid}.pid").unlink(missing_ok=True)  # only a running gait's pid is needed
                p = by_id[gid]
                kind, val = ex.outcome(fut)
                if kind == "ok":
                    persist(p, val["result"], val["samples"])
                    solved = _attr(records[gid], "status") == "solved"  # as stored (the writer may refuse it)
                    solved_now += solved
                elif kind == "lost":
                    planner.requeue(gid)
                    lost = True
                    continue
                else:
                    persist(p, _failure_record(p, "failed", f"worker error: {val}", nbs[0] if nbs else "default",
                                               time.monotonic() - st), None)
                    solved = False
                planner.finish(gid, solved)
                if bar is not None:
                    bar.update(1)
                counts()
            now = time.monotonic()
            for fut, (gid, nbs, st) in list(inflight.items()):
                p = by_id[gid]
                limit = _wall_limit(p, nbs, margin)
                if now - st <= limit or fut.done():
                    continue
                ex.kill(fut, _worker_pid(piddir, gid))
                inflight.pop(fut)
                persist(p, _failure_record(p, "timeout", f"no result within the wall-clock limit of {limit:.0f} s "
                                           f"(time_limit_s = {p.time_limit_s:g} per attempt)", nbs[0] if nbs else "default",
                                           now - st), None)
                planner.finish(gid, False)
                if bar is not None:
                    bar.update(1)
                counts()
                lost = lost or ex.kind == "pool"
            if lost and ex.kind == "pool":
                # a killed worker breaks the pool: every other running gait is requeued on a fresh one
                for fut, (gid, _, _) in list(inflight.items()):
                    planner.requeue(gid)
                    inflight.pop(fut)
                ex.recover()
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (_sigterm_interrupts): keep what is finished
        interrupted = True
        for fut, (gid, _, _) in list(inflight.items()):  # the gaits in flight are dropped, not waited for
            ex.kill(fut, _worker_pid(piddir, gid))
        log(f"interrupted: {len(records)} of {len(points)} gaits finished, {len(inflight)} in flight dropped; "
            f"the same command resumes from {pdir}")
    finally:
        _restore_sigterm(old_term)
        if bar is not None:
            bar.close()
        if ex is not None:
            ex.close(wait=not interrupted)

    # assemble: the whole library beside ``out``, then replaced atomically; an interrupted
    # build writes what it has to ``partial_path(out)`` and leaves ``out`` as it was
    if interrupted:
        out = partial_path(out)
    with LibraryWriter(out, prov) as w:
        for fam in sweep.families:
            w.add_family(fam.family, fam.axes_dict())
        for p in points:
            f = pdir / f"{p.gait_id}.h5"
            if f.exists():
                w.add_from_file(f, [p.gait_id])
    if not interrupted and all(p.gait_id in records for p in points):
        import shutil

        shutil.rmtree(pdir, ignore_errors=True)  # the library holds every gait now
        partial_path(out).unlink(missing_ok=True)  # and every gait an interrupted run left there
    fams = _summarize(points, records)
    solved = sum(f["solved"] for f in fams.values())
    return BuildReport(out=out, total=len(points), solved=solved, failed=len(records) - solved, resumed=resumed,
                       solved_now=solved_now, wall_s=time.perf_counter() - t_start, families=fams,
                       interrupted=interrupted)
