"""The terrain families (flat, stairs, piles), each defined once, as data.

A family is what a sweep grids over and a library groups by: a terrain class, the terrain
axis the grid varies (stairs ``rise``, piles ``gap``; flat has none) and the terrain
parameter it holds fixed (stairs ``run``, pile ``length``), the speed axis, where
continuation starts (the seed: the paper's case), the duration bounds a grid point gets,
how its gait id is spelled and which continuation regime it belongs to.  The sweep, the
command line, the paper's experiments (``generator.spec.EXPERIMENTS``), the server and the
page read them from here.  A new family is one more ``Family`` in ``FAMILIES``.

Standard library only (and ``generator.terrain``, itself standard library only), so that
``library``-side and server code may read the registry without Drake or CasADi.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from gaitlib.generator.terrain import Flat, Piles, Stairs, Terrain


class FamilyError(ValueError):
    """An unknown family name; the message lists the valid ones."""


@dataclass(frozen=True)
class Axis:
    """A grid axis: its name (the grid key and terrain field), valid range, unit, seed value
    (where continuation starts), ``id_format`` (its value in gait ids) and ``option`` (the
    ``gaitlib`` command's option)."""

    name: str
    range: tuple[float, float]
    unit: str
    seed: float
    doc: str  # what it is, for help texts and the API
    option: str
    id_format: str = ".3f"
    note: str = ""  # a remark after the unit, e.g. "negative: down"

    def label(self) -> str:
        """``doc, unit (note)``: the option's help text."""
        return f"{self.doc}, {self.unit}" + (f" ({self.note})" if self.note else "")

    def to_dict(self) -> dict:
        return {"name": self.name, "range": list(self.range), "unit": self.unit, "seed": self.seed,
                "doc": self.doc, "option": self.option}


@dataclass(frozen=True)
class Param:
    """A terrain parameter a family holds fixed over its grid (one value per sweep family)."""

    name: str
    range: tuple[float, float]
    unit: str
    default: float
    doc: str
    option: str

    def label(self) -> str:
        return f"{self.doc}, {self.unit}"

    def to_dict(self) -> dict:
        return {"name": self.name, "range": list(self.range), "unit": self.unit, "default": self.default,
                "doc": self.doc, "option": self.option}


Grid = Mapping[str, float]
DurationRule = Callable[[float | None, Grid], "tuple[float, float] | None"]


@dataclass(frozen=True)
class Family:
    """One terrain family.  ``axis`` is the terrain axis (None: flat), ``fixed`` the fixed
    terrain parameter (None: flat); a grid point is ``{axis.name: ..., "speed": ...}`` in
    the order of ``axes``.  ``duration_rule(fixed, grid)`` gives the duration bounds of a
    point (None: ``GaitSpec``'s default), ``regime_rule(grid)`` the sub-regime continuation
    stays within (stairs: the sign of the rise), ``experiments`` the paper's cases of the
    family (experiment name -> terrain axis value, at the seed speed and the default
    fixed parameter; ``generator.spec.EXPERIMENTS``)."""

    name: str
    terrain: type
    axis: Axis | None
    fixed: Param | None
    speed: Axis
    speed_mode: str  # the speed constraint a sweep uses unless it says: "equal" or "min" (a lower bound)
    duration_rule: DurationRule
    regime_rule: Callable[[Grid], int]
    experiments: tuple[tuple[str, float | None], ...]

    @property
    def axes(self) -> tuple[Axis, ...]:
        """The grid axes in grid order: the terrain axis (if any), then speed."""
        return ((self.axis,) if self.axis is not None else ()) + (self.speed,)

    @property
    def seed(self) -> dict[str, float]:
        """The seed point (the paper's case), where continuation starts."""
        return {a.name: a.seed for a in self.axes}

    def axis_named(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise FamilyError(f"family {self.name!r} has no axis {name!r}; its axes: {[a.name for a in self.axes]}")

    def gait_id(self, grid: Grid, exact: tuple[str, ...] = ()) -> str:
        """``family-axisVALUE-...`` in the grid's order (rise signed: ``stairs-rise+0.030-speed0.500``);
        the axes named in ``exact`` (refined values) get as many decimals as their value needs, up to 9."""
        def spell(k: str, v: float) -> str:
            fmt = self.axis_named(k).id_format
            if k in exact:
                digits = int(fmt.rstrip("f").split(".")[1])
                while digits < 9 and abs(round(v, digits) - v) > 1e-12:
                    digits += 1
                fmt = fmt.split(".")[0] + f".{digits}f"
            return f"{k}{v:{fmt}}"

        return "-".join([self.name] + [spell(k, v) for k, v in grid.items()])

    def terrain_at(self, grid: Grid, fixed: float | None = None) -> Terrain:
        """The terrain of a grid point (``fixed``: the fixed parameter; None: its default)."""
        if self.axis is None:
            return self.terrain()
        value = self.fixed.default if fixed is None else fixed
        return self.terrain(**{self.axis.name: grid[self.axis.name], self.fixed.name: value})

    def grid_of(self, terrain: Terrain, speed: float) -> dict[str, float]:
        """The grid point of a terrain of this family at ``speed`` (inverse of ``terrain_at``)."""
        terrain_part = {self.axis.name: getattr(terrain, self.axis.name)} if self.axis is not None else {}
        return {**terrain_part, self.speed.name: speed}

    def duration(self, grid: Grid, fixed: float | None = None) -> tuple[float, float] | None:
        """Duration bounds (s) of a grid point; None: ``GaitSpec``'s default."""
        value = self.fixed.default if fixed is None and self.fixed is not None else fixed
        return self.duration_rule(value, grid)

    def regime(self, grid: Grid) -> tuple[str, int]:
        """Continuation stays within a regime: the family, and a sub-regime (stairs: up 1,
        level 0, down -1, which have different swing-foot constraints)."""
        return self.name, self.regime_rule(grid)

    def regime_label(self, grid: Grid) -> str:
        """The regime in words, for reports: the family's name, and where its regime follows the
        sign of its terrain axis (stairs) "up", "down" or "level" after it."""
        if self.regime_rule is _one_regime:
            return self.name
        return f"{self.name} " + {1: "up", -1: "down", 0: "level"}[self.regime_rule(grid)]

    def to_dict(self) -> dict:
        """Plain data (names, ranges, units) for the API and the page."""
        return {"name": self.name, "terrain": self.terrain.__name__, "speed_mode": self.speed_mode,
                "axes": [a.to_dict() for a in self.axes],
                "fixed": None if self.fixed is None else self.fixed.to_dict()}


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def _one_regime(grid: Grid) -> int:
    return 0


def _stairs_regime(grid: Grid) -> int:
    return _sign(grid["rise"])


def _default_duration(fixed: float | None, grid: Grid) -> None:
    return None


def _stairs_duration(run: float, grid: Grid) -> tuple[float, float]:
    """One step per tread: T = 2 run / speed; the paper's (0.6, 1.0) widened to hold it."""
    T = 2 * run / grid["speed"]
    return (max(0.2, min(0.6, 0.9 * T)), min(5.0, max(1.0, 1.1 * T)))


def _piles_duration(length: float, grid: Grid) -> tuple[float, float]:
    """As the paper's case (speed is a lower bound there)."""
    return (0.6, 1.2)


SPEED = Axis("speed", (0.05, 2.0), "m/s", 0.5, "forward speed", "--speed")

FLAT = Family(
    name="flat", terrain=Flat, axis=None, fixed=None, speed=SPEED, speed_mode="equal",
    duration_rule=_default_duration, regime_rule=_one_regime, experiments=(("flat", None),))
STAIRS = Family(
    name="stairs", terrain=Stairs,
    axis=Axis("rise", (-0.15, 0.15), "m", 0.03, "stairs rise", "--rise", id_format="+.3f", note="negative: down"),
    fixed=Param("run", (0.1, 1.0), "m", 0.22, "stairs tread depth", "--run"),
    speed=SPEED, speed_mode="equal", duration_rule=_stairs_duration, regime_rule=_stairs_regime,
    experiments=(("stairs", 0.03), ("stairs_down", -0.03)))
PILES = Family(
    name="piles", terrain=Piles,
    axis=Axis("gap", (0.0, 0.5), "m", 0.11, "gap between piles", "--gap"),
    fixed=Param("length", (0.1, 1.0), "m", 0.25, "pile length", "--pile-length"),
    speed=SPEED, speed_mode="min", duration_rule=_piles_duration, regime_rule=_one_regime,
    experiments=(("piles", 0.11),))
FAMILIES: dict[str, Family] = {f.name: f for f in (FLAT, STAIRS, PILES)}


def names() -> list[str]:
    """The family names, in registry order."""
    return list(FAMILIES)


def family(name: str) -> Family:
    """The family called ``name``; a ``FamilyError`` listing the valid names otherwise."""
    try:
        return FAMILIES[name]
    except (KeyError, TypeError):
        raise FamilyError(f"unknown family {name!r}; valid: {sorted(FAMILIES)}") from None


def family_of(terrain: Terrain) -> Family:
    """The family whose terrain class ``terrain`` is an instance of."""
    for f in FAMILIES.values():
        if isinstance(terrain, f.terrain):
            return f
    raise FamilyError(f"no family has terrain {type(terrain).__name__}; "
                      f"valid: {[f.terrain.__name__ for f in FAMILIES.values()]}")


def terrain_classes() -> tuple[type, ...]:
    """Every family's terrain class (``isinstance(t, terrain_classes())``)."""
    return tuple(f.terrain for f in FAMILIES.values())


def terrain_axes() -> dict[str, Axis]:
    """Every terrain axis by name (``rise``, ``gap``): the query parameters besides speed."""
    return {f.axis.name: f.axis for f in FAMILIES.values() if f.axis is not None}


def axis_units() -> dict[str, str]:
    """Unit of every grid axis by name (``{"rise": "m", "gap": "m", "speed": "m/s"}``)."""
    return {a.name: a.unit for f in FAMILIES.values() for a in f.axes}
