"""Terrain as data: treads (flat top segments) with heights, and what the planner derives.

A terrain is periodic in x: tread ``i`` of a staircase spans ``[i*run - run/2, i*run + run/2]``
at height ``i*rise``; pile ``i`` spans ``[i*pitch - length/2, i*pitch + length/2]`` at height 0
with gaps down to ``-height`` between piles.  Mode ``m`` of a gait stands on tread ``m``.

From a terrain the planner takes (METHOD.md, Sec. 3.2):
  * the safe foothold interval of a tread, shrunk by half a foot (eq. 8);
  * the risers bounding a tread, each with its direction and heights, which define
    the slacked complementarity swing-foot constraints (eqs. 10-13);
and the checker takes the real height profile ``height_at(x)`` and the edge corners.

Nothing here has silent defaults: every terrain validates its fields on construction
and names the field and the valid range when one is wrong.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import asdict, dataclass
from typing import Literal, Union

INFINITE = 1.0e3  # half-width used for the flat "tread" (m)
LEVEL_TOL = 1e-9  # m: a staircase whose rise is below this is level ground


class TerrainError(ValueError):
    """A terrain description is invalid; the message names the field and the range."""


def _check(name: str, value: float, lo: float, hi: float, lo_open: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TerrainError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise TerrainError(f"{name} must be finite, got {value!r}")
    bad_lo = value <= lo if lo_open else value < lo
    if bad_lo or value > hi:
        lb = "(" if lo_open else "["
        raise TerrainError(f"{name} = {value:g} is outside the valid range {lb}{lo:g}, {hi:g}]")
    return value


@dataclass(frozen=True)
class Tread:
    """A flat supporting segment ``[x0, x1]`` at height ``z``."""

    x0: float
    x1: float
    z: float

    def safe_interval(self, foot_length: float) -> tuple[float, float]:
        """Where the foot centre may stand: the tread shrunk by half a foot each end (eq. 8)."""
        lo, hi = self.x0 + foot_length / 2, self.x1 - foot_length / 2
        if hi < lo:
            raise TerrainError(
                f"the tread [{self.x0:g}, {self.x1:g}] is {self.x1 - self.x0:g} m long, "
                f"shorter than the foot ({foot_length:g} m): no safe foothold"
            )
        return lo, hi


@dataclass(frozen=True)
class Riser:
    """A vertical edge at ``x`` between the tread behind (``z_behind``) and ahead (``z_ahead``).

    ``width_low`` is the length of the lower tread next to the edge (the room the
    slack of the complementarity constraint may use).
    """

    x: float
    z_behind: float
    z_ahead: float
    width_low: float

    @property
    def up(self) -> bool:
        return self.z_ahead > self.z_behind

    @property
    def z_top(self) -> float:
        return max(self.z_behind, self.z_ahead)


@dataclass(frozen=True)
class Flat:
    """Level ground at height 0."""

    kind: Literal["flat"] = "flat"

    def tread(self, i: int) -> Tread:
        return Tread(-INFINITE, INFINITE, 0.0)

    def period(self) -> tuple[float, float] | None:
        """(dx, dz) between tread i and i+1, or None when the footholds are free (flat)."""
        return None

    def risers_around(self, i: int) -> list[Riser]:
        return []

    def support(self, i: int) -> tuple[float, float]:
        """The level ground a foot on tread ``i`` stands on: here, all of it."""
        return (-INFINITE, INFINITE)

    def height_at(self, x: float) -> float:
        return 0.0

    def edges(self, x0: float, x1: float) -> list[tuple[float, float]]:
        return []

    def validate_foot(self, foot_length: float) -> None:
        return None

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Stairs:
    """A staircase: every tread ``run`` deep, each ``rise`` higher (negative: stairs down)."""

    rise: float
    run: float
    steps: int = 12
    kind: Literal["stairs"] = "stairs"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rise", _check("stairs.rise", self.rise, -0.15, 0.15))
        object.__setattr__(self, "run", _check("stairs.run", self.run, 0.1, 1.0))
        if not isinstance(self.steps, int) or isinstance(self.steps, bool) or not 3 <= self.steps <= 200:
            raise TerrainError(f"stairs.steps = {self.steps!r} must be an integer in [3, 200]")

    def tread(self, i: int) -> Tread:
        c = i * self.run
        return Tread(c - self.run / 2, c + self.run / 2, i * self.rise)

    def period(self) -> tuple[float, float]:
        return (self.run, self.rise)

    @property
    def level(self) -> bool:
        """Rise 0: the treads join into level ground, with no edge between them."""
        return abs(self.rise) < LEVEL_TOL

    def support(self, i: int) -> tuple[float, float]:
        """The level ground a foot on tread ``i`` stands on: the tread, or all treads when level."""
        if self.level:
            return (-INFINITE, INFINITE)
        t = self.tread(i)
        return (t.x0, t.x1)

    def risers_around(self, i: int) -> list[Riser]:
        if self.level:  # no riser: nothing for a swing foot to clear
            return []
        t = self.tread(i)
        zb, za = t.z - self.rise, t.z + self.rise
        return [
            Riser(t.x0, zb, t.z, self.run),
            Riser(t.x1, t.z, za, self.run),
        ]

    def height_at(self, x: float) -> float:
        i = math.floor((x + self.run / 2) / self.run)
        return i * self.rise

    def edges(self, x0: float, x1: float) -> list[tuple[float, float]]:
        """Corners (x, z_top) of the risers in [x0, x1]."""
        out = []
        if self.level:
            return out
        i0 = math.floor((x0 + self.run / 2) / self.run)
        i1 = math.ceil((x1 + self.run / 2) / self.run)
        for i in range(i0, i1 + 1):
            xe = i * self.run - self.run / 2
            if x0 <= xe <= x1:
                out.append((xe, max(i * self.rise, (i - 1) * self.rise)))
        return out

    def validate_foot(self, foot_length: float) -> None:
        if self.run <= foot_length:
            raise TerrainError(
                f"stairs.run = {self.run:g} m leaves no safe foothold for a {foot_length:g} m foot: "
                f"valid range is ({foot_length:g}, 1]"
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Piles:
    """Stepping piles: each ``length`` long, ``gap`` apart, tops at 0, ground at ``-height``."""

    length: float
    gap: float
    height: float = 0.3
    count: int = 12
    kind: Literal["piles"] = "piles"

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _check("piles.length", self.length, 0.05, 1.0))
        object.__setattr__(self, "gap", _check("piles.gap", self.gap, 0.0, 0.5))
        object.__setattr__(self, "height", _check("piles.height", self.height, 0.0, 2.0, lo_open=True))
        if not isinstance(self.count, int) or isinstance(self.count, bool) or not 3 <= self.count <= 200:
            raise TerrainError(f"piles.count = {self.count!r} must be an integer in [3, 200]")

    @property
    def pitch(self) -> float:
        return self.length + self.gap

    def tread(self, i: int) -> Tread:
        c = i * self.pitch
        return Tread(c - self.length / 2, c + self.length / 2, 0.0)

    def period(self) -> tuple[float, float]:
        return (self.pitch, 0.0)

    def risers_around(self, i: int) -> list[Riser]:
        # All pile tops are level: the swing constraint reduces to "stay above the tops"
        # (METHOD.md, equal heights), so no complementarity rows are needed.
        return []

    def support(self, i: int) -> tuple[float, float]:
        """The level ground a foot on pile ``i`` stands on: the pile (all piles if gap 0)."""
        if self.gap == 0.0:
            return (-INFINITE, INFINITE)
        t = self.tread(i)
        return (t.x0, t.x1)

    def height_at(self, x: float) -> float:
        i = round(x / self.pitch)
        return 0.0 if abs(x - i * self.pitch) <= self.length / 2 else -self.height

    def edges(self, x0: float, x1: float) -> list[tuple[float, float]]:
        out = []
        for i in range(math.floor(x0 / self.pitch) - 1, math.ceil(x1 / self.pitch) + 2):
            for xe in (i * self.pitch - self.length / 2, i * self.pitch + self.length / 2):
                if x0 <= xe <= x1:
                    out.append((xe, 0.0))
        return out

    def validate_foot(self, foot_length: float) -> None:
        if self.length <= foot_length:
            raise TerrainError(
                f"piles.length = {self.length:g} m leaves no safe foothold for a {foot_length:g} m foot: "
                f"valid range is ({foot_length:g}, 1]"
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Joined:
    """Two terrains joined at a tread: ``first`` for treads ``i < join``, then ``second``'s tread
    ``i - offset`` moved by (``dx``, ``dz``); the join is at ``x_join`` (the end of
    ``first``'s last tread, or the start of ``second``'s first one when ``first`` is flat).
    The terrain a transition walks on (flat, then stairs; stairs, then flat; ...); an edge
    at the join where the heights differ is a riser like any other."""

    first: Terrain
    second: Terrain
    join: int
    offset: int
    dx: float
    dz: float
    kind: Literal["joined"] = "joined"

    def __post_init__(self) -> None:
        for name in ("first", "second"):
            part = getattr(self, name)
            if isinstance(part, dict):
                object.__setattr__(self, name, terrain_from_dict(part))
            if isinstance(getattr(self, name), Joined):
                raise TerrainError(f"joined.{name} must be a flat, stairs or piles terrain, not a joined one")
        for name in ("join", "offset"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not -100 <= v <= 100:
                raise TerrainError(f"joined.{name} = {v!r} must be an integer in [-100, 100]")
        object.__setattr__(self, "dx", _check("joined.dx", self.dx, -INFINITE, INFINITE))
        object.__setattr__(self, "dz", _check("joined.dz", self.dz, -10.0, 10.0))

    @property
    def x_join(self) -> float:
        if isinstance(self.first, Flat):
            return self._second(self.join).x0
        return self.first.tread(self.join - 1).x1

    def _second(self, i: int) -> Tread:
        t = self.second.tread(i - self.offset)
        return Tread(t.x0 + self.dx, t.x1 + self.dx, t.z + self.dz)

    def tread(self, i: int) -> Tread:
        xj = self.x_join
        if i < self.join:
            t = self.first.tread(i)
            return Tread(t.x0, min(t.x1, xj), t.z)
        t = self._second(i)
        return Tread(max(t.x0, xj), t.x1, t.z)

    def period(self) -> tuple[float, float] | None:
        """None: the treads are not evenly spaced (each mode names its own)."""
        return None

    def risers_around(self, i: int) -> list[Riser]:
        """The edges at both ends of tread ``i`` where it meets a tread of another height (as
        ``Stairs.risers_around``; none across a pile's gap)."""
        t = self.tread(i)
        out = []
        for other, ahead in ((self.tread(i - 1), False), (self.tread(i + 1), True)):
            touch = abs((other.x0 if ahead else other.x1) - (t.x1 if ahead else t.x0)) < 1e-9
            if not touch or abs(other.z - t.z) < LEVEL_TOL:
                continue
            width = min(t.x1 - t.x0, other.x1 - other.x0)  # the room the slack may use: flat ground is not all room
            zb, za = (t.z, other.z) if ahead else (other.z, t.z)
            out.append(Riser(t.x1 if ahead else t.x0, zb, za, width))
        return sorted(out, key=lambda r: r.x)

    def support(self, i: int) -> tuple[float, float]:
        """The level ground a foot on tread ``i`` stands on."""
        part, j = (self.first, i) if i < self.join else (self.second, i - self.offset)
        s0, s1 = part.support(j)
        if i >= self.join:
            s0, s1 = s0 + self.dx, s1 + self.dx
        xj = self.x_join
        return (s0, min(s1, xj)) if i < self.join else (max(s0, xj), s1)

    def tread_index(self, x: float) -> int:
        """The tread under (or nearest to) ``x``."""
        lo = -2 if self.join > 0 else self.join - 2
        while lo > -1000 and self.tread(lo).x0 > x:  # a walk starts treads behind: A's strides before the transition
            lo -= 1
        best, d_best = lo, math.inf
        for i in range(lo, self.join + 60):
            t = self.tread(i)
            d = max(t.x0 - x, x - t.x1, 0.0)
            if d < d_best:
                best, d_best = i, d
        return best

    def height_at(self, x: float) -> float:
        if x < self.x_join:
            return self.first.height_at(x)
        return self.second.height_at(x - self.dx) + self.dz

    def edges(self, x0: float, x1: float) -> list[tuple[float, float]]:
        """Corners (x, z_top) in [x0, x1]: ``first``'s before the join, ``second``'s after, and
        the join's own when the heights there differ."""
        xj = self.x_join
        out = [e for e in self.first.edges(x0, min(x1, xj)) if e[0] < xj]
        out += [(x + self.dx, z + self.dz) for x, z in self.second.edges(x0 - self.dx, x1 - self.dx)
                if x + self.dx > xj + 1e-9]
        z_lo, z_hi = self.tread(self.join - 1).z, self.tread(self.join).z
        if x0 <= xj <= x1 and abs(z_hi - z_lo) > LEVEL_TOL:
            out.append((xj, max(z_lo, z_hi)))
        return sorted(out)

    def validate_foot(self, foot_length: float) -> None:
        self.first.validate_foot(foot_length)
        self.second.validate_foot(foot_length)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "first": self.first.to_dict(), "second": self.second.to_dict(),
                "join": self.join, "offset": self.offset, "dx": self.dx, "dz": self.dz}


@dataclass(frozen=True)
class Chain:
    """Terrains one after another along x, each moved: part ``k`` (flat, stairs, piles or joined) moved
    by ``shifts[k]`` holds for ``bounds[k] <= x < bounds[k + 1]``.  The terrain a route walks on
    (``library.route``: each piece's terrain, from the foothold its first stance stands on).  Built
    over that span only: ``treads`` are the parts' treads there, clipped to their part, moved, and
    merged where two touch at one height (the tread a seam's stance foot stands on, described by both
    pieces, is one tread); tread ``i`` is ``treads[i]`` (the first and last reach 5 m further)."""

    parts: tuple[Terrain, ...]
    shifts: tuple[tuple[float, float], ...]
    bounds: tuple[float, ...]
    kind: Literal["chain"] = "chain"

    def __post_init__(self) -> None:
        parts = tuple(terrain_from_dict(p) if isinstance(p, dict) else p for p in self.parts)
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "shifts", tuple((float(dx), float(dz)) for dx, dz in self.shifts))
        object.__setattr__(self, "bounds", tuple(float(b) for b in self.bounds))
        if not parts or len(self.shifts) != len(parts) or len(self.bounds) != len(parts) + 1:
            raise TerrainError(f"chain: {len(parts)} parts need as many shifts and one bound more "
                               f"(got {len(self.shifts)} shifts, {len(self.bounds)} bounds)")
        if any(b1 < b0 for b0, b1 in zip(self.bounds, self.bounds[1:])):
            raise TerrainError(f"chain.bounds must be non-decreasing, got {list(self.bounds)}")
        object.__setattr__(self, "treads", self._build())

    def _build(self) -> tuple[Tread, ...]:
        out: list[Tread] = []
        for part, (dx, dz), a, b in zip(self.parts, self.shifts, self.bounds, self.bounds[1:]):
            lo, hi = nearest_tread(part, a - dx), nearest_tread(part, b - dx)
            for i in range(lo - 1, hi + 2):
                t = part.tread(i)
                x0, x1 = max(t.x0 + dx, a), min(t.x1 + dx, b)
                if x1 > x0:
                    out.append(Tread(x0, x1, t.z + dz))
        out = sorted(set(out), key=lambda t: (t.x0, t.x1))  # a flat part gives its one tread for every index
        merged = [out[0]]
        for t in out[1:]:
            last = merged[-1]
            if abs(t.x0 - last.x1) < 1e-9 and abs(t.z - last.z) < LEVEL_TOL:
                merged[-1] = Tread(last.x0, t.x1, last.z)
            else:
                merged.append(t)
        merged[0] = Tread(merged[0].x0 - 5.0, merged[0].x1, merged[0].z)
        merged[-1] = Tread(merged[-1].x0, merged[-1].x1 + 5.0, merged[-1].z)
        return tuple(merged)

    def tread(self, i: int) -> Tread:
        return self.treads[min(max(i, 0), len(self.treads) - 1)]

    def period(self) -> tuple[float, float] | None:
        return None

    def support(self, i: int) -> tuple[float, float]:
        t = self.tread(i)
        return (t.x0, t.x1)

    def risers_around(self, i: int) -> list[Riser]:
        raise TerrainError("a chain (a route's terrain) is walked, not planned on: it has no swing-foot rows")

    def tread_index(self, x: float) -> int:
        """The tread under (or nearest to) ``x``."""
        return min(range(len(self.treads)), key=lambda i: max(self.treads[i].x0 - x, x - self.treads[i].x1, 0.0))

    def _part(self, x: float) -> int:
        return min(max(bisect.bisect_right(self.bounds, x) - 1, 0), len(self.parts) - 1)

    def height_at(self, x: float) -> float:
        t = self.treads[self.tread_index(x)]
        if t.x0 <= x <= t.x1:
            return t.z
        k = self._part(x)  # between treads (a gap between piles): the part's own ground
        return self.parts[k].height_at(x - self.shifts[k][0]) + self.shifts[k][1]

    def edges(self, x0: float, x1: float) -> list[tuple[float, float]]:
        """Corners (x, z_top) in [x0, x1]: where two treads meet at different heights, and both ends of a gap."""
        out = []
        for a, b in zip(self.treads, self.treads[1:]):
            if b.x0 - a.x1 < 1e-9:
                out += [(a.x1, max(a.z, b.z))] if abs(a.z - b.z) > LEVEL_TOL else []
            else:
                out += [(a.x1, a.z), (b.x0, b.z)]
        return [e for e in out if x0 <= e[0] <= x1]

    def validate_foot(self, foot_length: float) -> None:
        for p in self.parts:
            p.validate_foot(foot_length)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "parts": [p.to_dict() for p in self.parts], "shifts": [list(s) for s in self.shifts],
                "bounds": list(self.bounds)}


def nearest_tread(part: Terrain, x: float) -> int:
    """The index of ``part``'s tread nearest ``x`` (its own frame)."""
    if isinstance(part, Joined):
        return part.tread_index(x)
    p = part.period()
    return 0 if p is None else math.floor(x / p[0] + 0.5)


Terrain = Union[Flat, Stairs, Piles, Joined, Chain]
KINDS = {"flat": Flat, "stairs": Stairs, "piles": Piles, "joined": Joined, "chain": Chain}


def terrain_from_dict(d: dict) -> Terrain:
    """Build a terrain from its dict (as stored with every gait); names bad fields."""
    if not isinstance(d, dict):
        raise TerrainError(f"terrain must be a table/dict, got {type(d).__name__}")
    d = dict(d)
    kind = d.pop("kind", None)
    if kind not in KINDS:
        raise TerrainError(f"terrain.kind = {kind!r} is not one of {sorted(KINDS)}")
    cls = KINDS[kind]
    fields = set(cls.__dataclass_fields__) - {"kind"}
    unknown = set(d) - fields
    if unknown:
        raise TerrainError(f"unknown terrain field(s) {sorted(unknown)} for {kind}; valid: {sorted(fields)}")
    try:
        return cls(**d)
    except TypeError as e:
        raise TerrainError(f"terrain {kind}: {e}") from None
