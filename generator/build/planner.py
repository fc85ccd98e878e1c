"""The continuation planner: which grid point a build solves next, and from which neighbours.

``continuation_order(points)`` is the order a one-worker build solves them in: each point
after the first of its family warm-starts from the nearest already-solved point
(normalized axis distance).  With a pool, the build dispatches the same way as a
wavefront: a point is dispatched once a neighbour is solved.  Its worker tries the
``WARM_STARTS`` nearest solved points of its regime in turn, then a cold solve.  A
regime's first point (its seed) starts cold or, with SNOPT, from the regime of its
stepping stone (``generator.spec.stepping_stone``: stairs up from level, stairs down
from up) when that has a solved point.
"""

from __future__ import annotations

import math

from gaitlib.generator.build.definition import GridPoint
from gaitlib.generator.families import family
from gaitlib.generator.spec import stepping_stone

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


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


class Dispatch:
    """What the build's dispatcher keeps per planner: the points ``pending`` and ``running``."""

    pending: set[str]
    running: set[str]

    def start(self, gid: str) -> None:
        self.pending.discard(gid)
        self.running.add(gid)

    def finish(self, gid: str, solved: bool) -> None:
        self.running.discard(gid)
        self.pending.discard(gid)

    def requeue(self, gid: str) -> None:
        self.running.discard(gid)
        self.pending.add(gid)


class Planner(Dispatch):
    """Chooses the next point and its warm start: nearest pending point to a solved one.

    ``next()`` picks the pending point nearest a solved one of its regime (family, and for
    stairs the direction: up, level, down; ``generator.families.Family.regime``), distances
    weighted so that speed steps come before terrain steps; a point whose nearest neighbour
    is still being solved waits for it.  A regime where nothing is solved or in flight
    starts at its seed (the point nearest the paper's case, the family's seed), warm from
    the regime it follows (that of its stepping stone, ``generator.spec.stepping_stone``,
    as a cold solve would) once that has a solved point, or cold if it has none to offer.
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
        # the paper's case (the family's seed) in the same coordinates: where a regime starts
        self.anchor = {f: _norm(ax, {n: family(f).seed.get(n, (v[0] + v[-1]) / 2) for n, v in ax.items()})
                       for f, ax in self.axes.items()}
        # Continuation stays within a regime: stairs up, level and down have different
        # swing-foot constraints, and a warm start across them was seen to cost minutes.
        self.regime = {p.gait_id: family(p.family).regime(p.grid_dict()) for p in points}
        # The regime each regime follows, and each point's stepping stone in its coordinates
        # (where a seed looks for a solved gait of that regime).
        self.follows: dict[tuple, tuple] = {}
        self.x_stone: dict[str, tuple[float, ...]] = {}
        for p in points:
            stone = stepping_stone(p.spec)
            if stone is not None:
                fam = family(p.family)
                grid = {**p.grid_dict(), **fam.grid_of(stone.terrain, stone.speed)}
                self.follows[self.regime[p.gait_id]] = fam.regime(grid)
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

    def finish(self, gid: str, solved: bool) -> None:
        super().finish(gid, solved)
        self.done.add(gid)
        if solved:
            self.solved.add(gid)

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
