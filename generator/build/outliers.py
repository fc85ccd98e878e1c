"""Cost outliers: a gait stuck in a costlier local optimum than its neighbours, re-solved from them.

Continuation carries each gait's optimum from the neighbour it warm-started from, and the
program is not convex: now and then a gait lands in a costlier local optimum than the gaits
around it (on the s16 nightly's fast stairs down, ``stairs-rise-0.080-speed0.750`` cost 0.958
where its neighbours cost 0.31-0.42; warm from either of them it solves at 0.371 and walks).
Such a gait is a bad answer at its grid point and spoils every blend it takes part in: its
neighbours are on another branch, so a blend between them is no gait (the cells around it
fail their certificates).

After the grid is solved (and after each refinement round), every solved gait whose cost lies
more than ``tolerance`` above the line through its two neighbours along some axis (both solved,
in its continuation regime, ``generator.families.Family.regime``) is solved again, warm from
those neighbours, cheaper first (``generator.build.task.solve_task``, with the walk and the
walk retry as any grid point).  The new solve replaces the stored gait only when it solved,
walked and costs at least ``IMPROVEMENT`` less; its ``solver["replaced"]`` then records what it
replaced.  A gait that solved but fell (after the walk retry) is likewise solved again, warm
from its neighbours that walked (up to two, cheaper first); the new solve replaces it when it
walked, whatever its cost.  A replacement is on a cheaper branch than its neighbours were, and a
blend between branches is no gait: so in the next round each neighbour of a gait replaced (in its
regime, along every axis) is solved again warm from it, and replaced in turn when that is cheaper;
the cheaper branch spreads until no neighbour gains (measured on the e71f507 nightly: without the
spread, the replacements made 2 cells pass and 2 fail).  A gait is tried at most once from each
warm start; rounds go on while they replace anything, up to ``ROUNDS``.

State, in the build's checkpoint folder: ``outliers.json`` (every gait tried: its cost, the
new cost, whether it was kept), written after each result (atomic, fsynced), so a killed build
resumes without trying a gait twice; a replacement is the gait's own checkpoint, rewritten.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitlib.generator.build.checkpoints import write_synced
from gaitlib.generator.build.definition import GridPoint, Sweep, SweepError
from gaitlib.generator.build.planner import Dispatch
from gaitlib.generator.build.records import Record, is_solved
from gaitlib.generator.families import family
from gaitlib.library.gait import walk_of

OUTLIERS_FILE = "outliers.json"
IMPROVEMENT = 0.01  # a re-solve is kept when it costs at least this fraction less
ROUNDS = 8  # at most this many rounds of re-solves per solved grid


def cost_of(r: Record | None) -> float | None:
    """The objective a solved record states (None: not solved, or no finite cost)."""
    if r is None or not is_solved(r):
        return None
    c = (r.solver or {}).get("cost")
    return float(c) if isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) else None


@dataclass(frozen=True)
class Outlier:
    """A gait to solve again, warm from ``neighbours`` (cheaper first): its cost lies ``excess`` (a
    fraction) above the line through its two neighbours along ``axis``; or it fell (``fell``: then
    ``neighbours`` are its neighbours that walked, and ``line`` is None); or its neighbour
    ``neighbours[0]`` was just replaced by a cheaper gait (``spread``: that neighbour's old and new
    cost; ``line`` None)."""

    gait_id: str
    neighbours: tuple[str, ...]
    axis: str
    cost: float
    line: float | None
    fell: str = ""  # why it fell
    spread: tuple[float, float] | None = None

    @property
    def excess(self) -> float:
        if self.spread is not None:
            return 0.0
        return math.inf if self.line is None else self.cost / self.line - 1.0

    def why(self) -> str:
        if self.spread is not None:
            a, b = self.spread
            return (f"its {self.axis} neighbour {self.neighbours[0]} was replaced by a cheaper gait (cost {a:.4g} -> "
                    f"{b:.4g}); solved again from it")
        if self.line is None:
            return f"it fell ({self.fell}); solved again from its neighbours that walked, {', '.join(self.neighbours)}"
        return (f"cost {self.cost:.4g}, {100 * self.excess:.0f} % above the line through its {self.axis} "
                f"neighbours {self.neighbours[0]} and {self.neighbours[1]} ({self.line:.4g})")


def find(sweep: Sweep, points: list[GridPoint], records: Mapping[str, Record], tolerance: float,
         tried: Mapping[str, Mapping[str, Any]] | set[str] | frozenset = frozenset(),
         replaced: Mapping[str, tuple[float, float]] | None = None) -> list[Outlier]:
    """The solved gaits of ``points`` to solve again: those that fell and have a neighbour that
    walked, then those whose cost lies more than ``tolerance`` above the line through their two
    neighbours along some axis (the axis where it lies furthest above), worst first, then the
    neighbours of the gaits just ``replaced`` ({gait_id: (old cost, new cost)}), warm from them.
    ``tried``: the gaits tried before (``OutlierState.tried``: each with the warm starts ``from``
    it was tried from); they are not found again as outliers, nor from a warm start they were
    tried from."""
    by_index = {(p.family, p.index): p for p in points}
    by_id = {p.gait_id: p for p in points}
    out = _spread(by_index, by_id, records, tried, replaced or {})
    spreading = {o.gait_id for o in out}
    for p in points:
        r = records.get(p.gait_id)
        c = cost_of(r)
        if p.gait_id in tried or p.gait_id in spreading or c is None or c <= 0.0:
            continue
        fam = family(p.family)
        regime = fam.regime(p.grid_dict())
        lines: list[Outlier] = []
        walked: list[tuple[float, str]] = []
        for k, (name, _) in enumerate(p.grid):
            around = []
            for step in (-1, 1):
                idx = list(p.index)
                idx[k] += step
                q = by_index.get((p.family, tuple(idx)))
                rq = None if q is None or fam.regime(q.grid_dict()) != regime else records.get(q.gait_id)
                cq = cost_of(rq)
                if cq is not None:
                    around.append((q, cq))
                    if walk_of(rq.simulation)[0] is True:
                        walked.append((cq, q.gait_id))
            if len(around) < 2:
                continue
            (lo, c_lo), (hi, c_hi) = around
            x, x_lo, x_hi = p.grid[k][1], lo.grid[k][1], hi.grid[k][1]
            line = c_lo + (c_hi - c_lo) * (x - x_lo) / (x_hi - x_lo)
            if line > 0.0 and c / line - 1.0 > tolerance:
                nbs = tuple(g.gait_id for g, _ in sorted(around, key=lambda a: (a[1], a[0].gait_id)))
                lines.append(Outlier(p.gait_id, nbs, name, c, line))
        fell, why = walk_of(r.simulation)
        if fell is False and walked:
            out.append(Outlier(p.gait_id, tuple(g for _, g in sorted(walked)[:2]), "", c, None, why))
        elif lines:
            out.append(max(lines, key=lambda o: o.excess))
    return sorted(out, key=lambda o: (-o.excess, o.gait_id))


def _tried_from(tried: Mapping[str, Any] | set[str] | frozenset, gid: str) -> set[str]:
    t = tried.get(gid) if isinstance(tried, Mapping) else None
    return set(t.get("from", ())) if isinstance(t, Mapping) else set()


def _spread(by_index: dict, by_id: dict, records: Mapping[str, Record], tried: Any,
            replaced: Mapping[str, tuple[float, float]]) -> list[Outlier]:
    """The regime neighbours of each gait in ``replaced`` to solve again warm from it (one candidate
    per neighbour: from its cheapest replaced neighbour); not the replaced gaits themselves."""
    best: dict[str, Outlier] = {}
    for sid, costs in sorted(replaced.items()):
        s = by_id.get(sid)
        if s is None or walk_of(getattr(records.get(sid), "simulation", None))[0] is not True:
            continue
        fam = family(s.family)
        regime = fam.regime(s.grid_dict())
        for k, (name, _) in enumerate(s.grid):
            for step in (-1, 1):
                idx = list(s.index)
                idx[k] += step
                q = by_index.get((s.family, tuple(idx)))
                if q is None or q.gait_id in replaced or fam.regime(q.grid_dict()) != regime:
                    continue
                c = cost_of(records.get(q.gait_id))
                if c is None or sid in _tried_from(tried, q.gait_id):
                    continue
                cand = Outlier(q.gait_id, (sid,), name, c, None, spread=tuple(costs))
                if q.gait_id not in best or costs[1] < best[q.gait_id].spread[1]:
                    best[q.gait_id] = cand
    return list(best.values())


def better(old: Record, new: Record) -> tuple[bool, str]:
    """Whether ``new`` replaces ``old``: it solved and walked, and ``old`` fell or ``new`` costs at
    least ``IMPROVEMENT`` less; and why not, when it does not."""
    c_old, c_new = cost_of(old), cost_of(new)
    if c_new is None:
        return False, f"the re-solve is {new.status}" + (f": {new.reason}" if new.reason else "")
    if walk_of(new.simulation)[0] is not True:
        return False, f"the re-solve (cost {c_new:.4g}) did not walk: {walk_of(new.simulation)[1] or 'not simulated'}"
    if walk_of(old.simulation)[0] is False:
        return True, ""
    if c_old is not None and c_new > (1.0 - IMPROVEMENT) * c_old:
        return False, f"the re-solve costs {c_new:.4g}, not less than {c_old:.4g}"
    return True, ""


@dataclass
class OutlierState:
    """Every gait re-solved so far, by id: ``cost`` (before its first re-solve), ``new_cost`` (its
    last re-solve's), ``from`` (every warm start it was re-solved from), ``why``, ``kept`` (it was
    replaced), and when it was: ``replaced_in`` (the round), ``before`` and ``kept_cost``; and the
    rounds run."""

    tried: dict[str, dict[str, Any]] = field(default_factory=dict)
    rounds: int = 0

    @classmethod
    def load(cls, pdir: Path) -> OutlierState:
        f = pdir / OUTLIERS_FILE
        if not f.exists():
            return cls()
        try:
            d = json.loads(f.read_text(encoding="utf-8"))
            return cls(tried={str(k): dict(v) for k, v in d["tried"].items()}, rounds=int(d["rounds"]))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise SweepError(f"{pdir} holds an unreadable outlier state ({e}); delete {pdir} to start afresh") \
                from None

    def save(self, pdir: Path) -> None:
        write_synced(pdir / OUTLIERS_FILE, json.dumps({"tried": self.tried, "rounds": self.rounds}, sort_keys=True))

    def record(self, gid: str, o: Outlier, new_cost: float | None, kept: bool, why: str) -> None:
        """The re-solve of ``o`` in this round: its cost ``new_cost``, replaced (``kept``) or not, why."""
        t = self.tried.setdefault(gid, {"cost": o.cost, "from": [], "kept": False})
        t["from"] = sorted(set(t["from"]) | set(o.neighbours))
        t["new_cost"], t["why"] = new_cost, why
        if kept:
            t.update(kept=True, replaced_in=self.rounds, before=o.cost, kept_cost=new_cost)

    def last_replaced(self) -> dict[str, tuple[float, float]]:
        """{gait_id: (cost before, cost after)} of the gaits replaced in the last round run."""
        return {g: (t["before"], t["kept_cost"]) for g, t in self.tried.items()
                if t.get("kept") and t.get("replaced_in") == self.rounds}

    def summary(self) -> dict[str, Any]:
        """For the build report: gaits tried, replaced, and each replacement's costs."""
        kept = {g: t for g, t in self.tried.items() if t.get("kept")}
        return {"rounds": self.rounds, "tried": len(self.tried), "replaced": len(kept),
                "replacements": {g: {"cost": t["cost"], "new_cost": t["kept_cost"], "from": t["from"]}
                                 for g, t in sorted(kept.items())}}


class FixedPlanner(Dispatch):
    """The planner interface ``generator.build.run`` dispatches from, over a fixed list of outliers:
    each is dispatched once, warm from its two neighbours in turn."""

    def __init__(self, outliers: list[Outlier]) -> None:
        self.by_id = {o.gait_id: o for o in outliers}
        self.order = [o.gait_id for o in outliers]
        self.pending = set(self.order)
        self.running: set[str] = set()

    def next(self) -> tuple[str, str] | None:
        for gid in self.order:
            if gid in self.pending:
                return gid, self.by_id[gid].neighbours[0]
        return None

    def neighbours(self, gid: str, n: int) -> list[str]:
        return list(self.by_id[gid].neighbours[:n])

